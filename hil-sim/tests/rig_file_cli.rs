//! The rig file as a user writes it, through `hil-sim`: a bad value is
//! reported once, naming the section and the key as written, and the error
//! frame kind is spelt `bus-off` (or `bus_off`) in the rig file and on the
//! command line alike. Everything here fails or is checked before a CAN
//! socket is opened, so no CAN interface is needed.

use assert_cmd::Command;
use firmware_model::rig_file::FIG11_TOML;

/// An interface that does not exist: the run stops at the socket, after
/// the rig file and the fault options were read.
const NO_IFACE: &str = "hilsimnone0";

/// Runs `hil-sim --iface NO_IFACE ARGS [--rig <file with text>]` with info
/// logs; returns (exit code, stderr).
fn run(args: &[&str], rig: Option<&str>) -> (Option<i32>, String) {
    let dir = tempfile::tempdir().unwrap();
    let mut cmd = Command::cargo_bin("hil-sim").unwrap();
    cmd.env("RUST_LOG", "info")
        .args(["--iface", NO_IFACE])
        .args(args);
    if let Some(text) = rig {
        let path = dir.path().join("rig.toml");
        std::fs::write(&path, text).unwrap();
        cmd.arg("--rig").arg(&path);
    }
    let out = cmd.output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "{stderr}");
    (out.status.code(), stderr)
}

#[test]
fn an_invalid_hydraulics_field_is_reported_once() {
    let text = FIG11_TOML.replace("discharge_coefficient = 0.61", "discharge_coefficient = 2");
    let (code, stderr) = run(&[], Some(&text));
    assert_eq!(code, Some(1));
    let message = "rig file key `hydraulics.discharge_coefficient` must be in (0, 1], got 2";
    assert_eq!(stderr.matches(message).count(), 1, "{stderr}");
    assert_eq!(stderr.matches("must be").count(), 1, "{stderr}");
    assert!(stderr.contains("rig.toml"), "{stderr}");
}

#[test]
fn an_invalid_fault_key_is_named_as_written_once() {
    let text = format!("{FIG11_TOML}\n[faults]\ncorrupt_fraction = 2.0\n");
    let (code, stderr) = run(&[], Some(&text));
    assert_eq!(code, Some(1));
    let message = "rig file key `faults.corrupt_fraction` must be a fraction in [0, 1], got 2";
    assert_eq!(stderr.matches(message).count(), 1, "{stderr}");
    assert_eq!(stderr.matches("must be").count(), 1, "{stderr}");
}

#[test]
fn a_feedback_delay_beyond_an_hour_is_refused_with_its_range() {
    // 1e300 s once overflowed the simulator's clock (a panic) at the
    // first delayed frame; the bound is the command line's `--delay-ms`.
    let text = format!("{FIG11_TOML}\n[faults]\ndelay_s = 1e300\n");
    let (code, stderr) = run(&[], Some(&text));
    assert_eq!(code, Some(1));
    let message = "rig file key `faults.delay_s` must be in [0, 3600], got 1e300";
    assert_eq!(stderr.matches(message).count(), 1, "{stderr}");
    let text = format!("{FIG11_TOML}\n[faults]\ndelay_s = 3600\n");
    let (_, stderr) = run(&[], Some(&text));
    assert!(!stderr.contains("faults.delay_s"), "{stderr}");
}

/// The fault configuration hil-sim logged before it tried the socket.
fn configured_kind(stderr: &str) -> &str {
    let line = stderr
        .lines()
        .find(|l| l.contains("fault injection configured"))
        .unwrap_or_else(|| panic!("no fault configuration logged: {stderr}"));
    if line.contains("error_frame_kind: BusOff") {
        "bus-off"
    } else if line.contains("error_frame_kind: ErrorPassive") {
        "error-passive"
    } else {
        panic!("no error frame kind in {line}")
    }
}

#[test]
fn error_frame_kind_takes_both_spellings_in_the_rig_file() {
    for (spelling, kind) in [
        ("bus-off", "bus-off"),
        ("bus_off", "bus-off"),
        ("error-passive", "error-passive"),
        ("error_passive", "error-passive"),
    ] {
        let text = format!(
            "{FIG11_TOML}\n[faults]\nerror_frame_at_s = 1.0\nerror_frame_kind = \"{spelling}\"\n"
        );
        let (_, stderr) = run(&[], Some(&text));
        assert!(!stderr.contains("rig file"), "{spelling}: {stderr}");
        assert_eq!(configured_kind(&stderr), kind, "{spelling}");
    }
    let text = format!("{FIG11_TOML}\n[faults]\nerror_frame_kind = \"busoff\"\n");
    let (code, stderr) = run(&[], Some(&text));
    assert_eq!(code, Some(1));
    assert!(
        stderr.contains("busoff") && stderr.contains("rig.toml"),
        "{stderr}"
    );
}

#[test]
fn error_frame_kind_takes_both_spellings_on_the_command_line() {
    for (spelling, kind) in [
        ("bus-off", "bus-off"),
        ("bus_off", "bus-off"),
        ("error-passive", "error-passive"),
        ("error_passive", "error-passive"),
    ] {
        let (_, stderr) = run(
            &["--error-frame-at-s", "1", "--error-frame-kind", spelling],
            None,
        );
        assert_eq!(configured_kind(&stderr), kind, "{spelling}: {stderr}");
    }
}

#[test]
fn node_resets_come_from_the_rig_file_and_the_command_line() {
    let text = format!("{FIG11_TOML}\n[[faults.node_resets]]\nnode = \"valve\"\nat_s = 3.0\n");
    let (_, stderr) = run(&["--node-reset", "all@4.5"], Some(&text));
    let line = stderr
        .lines()
        .find(|l| l.contains("fault injection configured"))
        .unwrap_or_else(|| panic!("{stderr}"));
    assert!(
        line.contains(
            "node_resets: [NodeReset { node: Valve, at_s: 3.0 }, \
             NodeReset { node: All, at_s: 4.5 }]"
        ),
        "{line}"
    );
    let text = format!("{FIG11_TOML}\n[[faults.node_resets]]\nnode = \"valve\"\nat_s = -1.0\n");
    let (code, stderr) = run(&[], Some(&text));
    assert_eq!(code, Some(1));
    assert_eq!(
        stderr.matches("`faults.node_resets.at_s`").count(),
        1,
        "{stderr}"
    );
    let text = format!("{FIG11_TOML}\n[[faults.node_resets]]\nnode = \"pump\"\nat_s = 1.0\n");
    let (code, stderr) = run(&[], Some(&text));
    assert_eq!(code, Some(1));
    assert!(
        stderr.contains("pump") && stderr.contains("rig.toml"),
        "{stderr}"
    );
}
