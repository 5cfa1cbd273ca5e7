//! `servod run` as a user types it, on any machine: bad input is refused
//! before the CAN socket opens, naming the value, and a machine without
//! SocketCAN (or without the interface) is told what to do. The interface
//! is one that does not exist, so no test touches a real bus.

mod common;

use std::path::Path;

use common::servod;

/// An interface name no machine has.
const ABSENT: &str = "servod-absent";

/// What servod says once it has got as far as the socket.
const AT_THE_SOCKET: [&str; 2] = ["SocketCAN", "no CAN interface named"];

fn run(args: &[&str]) -> (Option<i32>, String) {
    let mut cmd = servod();
    cmd.arg("run");
    if !args.contains(&"--iface") {
        cmd.args(["--iface", ABSENT]);
    }
    let out = cmd.args(args).output().expect("servod runs");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    (out.status.code(), stderr)
}

/// `servod run ARGS` fails with exit code `code`, every needle on stderr,
/// before it opens the socket.
fn refused(args: &[&str], code: i32, needles: &[&str]) {
    let (status, stderr) = run(args);
    assert_eq!(status, Some(code), "{args:?}: {stderr}");
    for needle in needles {
        assert!(
            stderr.contains(needle),
            "{args:?}: no {needle:?} in {stderr}"
        );
    }
    for socket in AT_THE_SOCKET {
        assert!(
            !stderr.contains(socket),
            "{args:?} reached the socket: {stderr}"
        );
    }
}

/// `servod run ARGS` is accepted: it gets as far as the socket.
fn reaches_the_socket(args: &[&str]) -> String {
    let (status, stderr) = run(args);
    assert_eq!(status, Some(1), "{args:?}: {stderr}");
    assert!(
        AT_THE_SOCKET.iter().any(|s| stderr.contains(s)),
        "{args:?} stopped before the socket: {stderr}"
    );
    stderr
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    format!("csv:{}", path.display())
}

/// Whether this kernel makes AF_CAN sockets.
fn kernel_has_can() -> bool {
    socket2::Socket::new(
        socket2::Domain::from(libc::AF_CAN),
        socket2::Type::RAW,
        Some(socket2::Protocol::from(libc::CAN_RAW)),
    )
    .is_ok()
}

#[test]
fn a_missing_socketcan_or_interface_is_named_with_what_to_do() {
    let stderr = reaches_the_socket(&["--duration-s", "1"]);
    if kernel_has_can() {
        assert!(
            stderr.contains(&format!("no CAN interface named {ABSENT}"))
                && stderr.contains("type vcan"),
            "{stderr}"
        );
    } else {
        for needle in ["no SocketCAN", "EAFNOSUPPORT", "modprobe", "tests/vm"] {
            assert!(stderr.contains(needle), "no {needle:?} in {stderr}");
        }
        assert!(!stderr.contains("ip link set"), "{stderr}");
    }
}

#[test]
fn duration_must_be_finite_and_positive() {
    for bad in ["NaN", "-1", "0", "inf"] {
        refused(
            &[&format!("--duration-s={bad}")],
            2,
            &["--duration-s", bad, "finite number > 0"],
        );
    }
}

#[test]
fn interface_names_linux_cannot_have_are_refused() {
    refused(&["--iface", ""], 1, &["--iface", "empty"]);
    refused(
        &["--iface", "a-sixteen-chars0"],
        1,
        &["a-sixteen-chars0", "at most 15", "IFNAMSIZ"],
    );
}

#[test]
fn references_beyond_the_rig_are_refused_naming_the_value() {
    let cases: [(&str, &[&str]); 8] = [
        (
            "step:5",
            &["step:5", "= 5", "control.position_limit_m = 0.045"],
        ),
        (
            "ramp:1e300",
            &["ramp:1e300", "1e300", "faster than the rig"],
        ),
        (
            "sine:0.002:1e6",
            &["sine:0.002:1e6", "1e6", "Nyquist", "500 Hz"],
        ),
        ("step:0.005@-1", &["step:0.005@-1", "start time (s) = -1"]),
        ("sine:0.002:0", &["sine:0.002:0", "frequency (Hz) = 0"]),
        ("sine:0.002:NaN", &["sine:0.002:NaN", "not finite"]),
        (
            "trapezoid:0.002:0.001:0.0002",
            &["period (s) = 0.001", "two loop cycles"],
        ),
        (
            "step:0.03+step:0.03@1",
            &["reaches 0.06 m", "control.position_limit_m"],
        ),
    ];
    for (reference, needles) in cases {
        refused(&["--reference", reference], 1, needles);
    }
}

#[test]
fn references_within_the_rig_reach_the_socket() {
    for reference in [
        "hold",
        "step:0.005@0.5+sine:0.002:2@2",
        // Steps that return: the sum never leaves 40 mm.
        "step:0.04+step:-0.04@1",
        "sine:0.002:499",
        "ramp:0.01@1",
    ] {
        reaches_the_socket(&["--reference", reference]);
    }
}

#[test]
fn csv_trajectories_are_checked_before_the_socket() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let spool = write(d, "spool.csv", "time_s,spool_m\n0,0\n0.01,0.0001\n");
    refused(
        &["--reference", &spool],
        1,
        &["time_s,spool_m", "time_s,position_m"],
    );
    let beyond = write(d, "beyond.csv", "0,0\n1,0.5\n");
    refused(
        &["--reference", &beyond],
        1,
        &["line 2", "position_m = 0.5", "control.position_limit_m"],
    );
    let before = write(d, "before.csv", "-1,0\n1,0.001\n");
    refused(&["--reference", &before], 1, &["line 1", "time_s = -1"]);
    let backwards = write(d, "backwards.csv", "0,0\n2,0.001\n1,0\n");
    refused(
        &["--reference", &backwards],
        1,
        &["line 3", "does not increase"],
    );
    let columns = write(d, "columns.csv", "0,0,1\n");
    refused(&["--reference", &columns], 1, &["line 1", "2 columns"]);
    let headed = write(d, "headed.csv", "time_s,position_m\n0,0\n0.5,0.002\n1,0\n");
    reaches_the_socket(&["--reference", &headed]);
}

/// The largest resident set of any child this process has waited for, KiB.
fn children_max_rss_kib() -> i64 {
    // SAFETY: a zeroed rusage is a valid value for getrusage to fill.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: RUSAGE_CHILDREN with a valid, writable rusage.
    let rc = unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage) };
    assert_eq!(rc, 0);
    usage.ru_maxrss
}

#[test]
fn a_long_csv_trajectory_stays_small_in_memory() {
    // Two rows spanning 10^5 s (10^8 cycles at 1 kHz) and one spanning
    // 10^300 s: resampled at the loop rate they were 1.5 GB and an
    // allocator abort.
    let dir = tempfile::tempdir().unwrap();
    for end in ["1e5", "1e300"] {
        let long = write(dir.path(), "long.csv", &format!("0,0\n{end},0.001\n"));
        reaches_the_socket(&["--reference", &long]);
    }
    let rss_kib = children_max_rss_kib();
    assert!(
        rss_kib < 200 * 1024,
        "a child of this test had {rss_kib} KiB resident"
    );
}

#[test]
fn outputs_never_overwrite_the_inputs_or_each_other() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let config = d.join("servod.toml");
    std::fs::write(&config, "").unwrap();
    let config = config.to_str().unwrap();
    refused(
        &["--config", config, "--record", config],
        1,
        &["--record", "same file as --config"],
    );
    let trajectory = write(d, "t.csv", "0,0\n1,0.001\n");
    refused(
        &[
            "--reference",
            &trajectory,
            "--summary-json",
            &trajectory[4..],
        ],
        1,
        &["--summary-json", "same file as --reference"],
    );
    let out = d.join("out.csv");
    let out = out.to_str().unwrap();
    refused(
        &["--record", out, "--summary-json", out],
        1,
        &["same file as --record"],
    );
    refused(
        &["--summary-json", "/no/such/dir/summary.json"],
        1,
        &["--summary-json", "directory does not exist"],
    );
    assert_eq!(std::fs::read_to_string(config).unwrap(), "");
}
