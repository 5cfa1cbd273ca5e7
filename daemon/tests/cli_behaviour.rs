//! How `servod` behaves as a command-line tool, whatever the subcommand: a
//! closed pipe, negative numbers as option values, colours, `--help`.

mod common;

use std::os::unix::process::ExitStatusExt;

use common::{fails_with, servod, stderr_of_failure};

/// `servod … | head -1`: the reader going away is not an error. The
/// process ends as `cat` does (SIGPIPE, or exit 0), silently: no panic
/// (exit 101), nothing on stderr.
#[test]
fn a_closed_stdout_ends_every_printing_command_quietly() {
    let commands: &[&[&str]] = &[
        &["analyze", "trapezoid"],
        &["analyze", "trapezoid", "--json"],
        &["analyze", "step"],
        &["analyze", "freq-response", "--m-omega", "0.1,1,10"],
        &["analyze", "dither", "--m-omega", "1"],
        &["analyze", "bus-load"],
        &["check-config"],
        &["check-config", "--json"],
        &["tune", "dither"],
        &["tune", "dither", "--json"],
        &["design", "--help"],
        &["--version"],
    ];
    for args in commands {
        let out = common::with_closed_stdout(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.is_empty(), "servod {args:?} said: {stderr}");
        let quiet = out.status.success() || out.status.signal() == Some(libc::SIGPIPE);
        assert!(quiet, "servod {args:?} ended with {:?}", out.status);
    }
}

/// `--hz -5` reaches the option's own range check instead of clap's
/// "unexpected argument '-5' found".
#[test]
fn negative_option_values_get_the_range_message() {
    fails_with(
        &["bench", "loop", "--hz", "-5"],
        "--hz and --seconds must be finite and > 0 (got -5",
    );
    fails_with(
        &["bench", "loop", "--seconds=-1"],
        "--hz and --seconds must be finite and > 0 (got 1000 and -1)",
    );
    fails_with(
        &["bench", "loop", "--priority", "-1"],
        "--priority = -1 is out of range",
    );
    fails_with(&["bench", "loop", "--cpu", "-1"], "'-1' for '--cpu <CPU>'");
}

/// `servod run 2>log`: a log file gets no ANSI escapes.
#[test]
fn logs_to_a_file_have_no_colour() {
    let out = servod()
        .env("RUST_LOG", "info")
        .args(["run", "--iface", "nosuch0", "--duration-s", "0.1"])
        .assert()
        .failure()
        .get_output()
        .clone();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("INFO"), "no log line to check: {stderr}");
    assert!(
        !stderr.contains('\x1b'),
        "escape codes in the log: {stderr:?}"
    );
}

/// The about line of `servod analyze --help` names every subcommand that
/// the help lists.
#[test]
fn analyze_help_names_every_subcommand() {
    let help = common::stdout_of(&["analyze", "--help"]);
    let about = help.split("\n\n").next().unwrap();
    let commands = help
        .split("Commands:\n")
        .nth(1)
        .expect("a Commands section")
        .split("\n\n")
        .next()
        .unwrap();
    let names: Vec<&str> = commands
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .filter(|n| *n != "help")
        .collect();
    assert_eq!(names.len(), 10, "{commands}");
    for name in names {
        assert!(about.contains(name), "about line lacks `{name}`: {about}");
    }
}

/// A node id beyond a byte in the config names CANopen's range, not
/// serde's "expected u8".
#[test]
fn a_node_id_in_the_config_gets_canopens_range() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("servod.toml");
    std::fs::write(&config, "[nodes]\nvalve = 300\n").unwrap();
    let stderr = stderr_of_failure(&["check-config", "--config", config.to_str().unwrap()]);
    assert!(
        stderr.contains("node id 300 is outside 1..=127"),
        "{stderr}"
    );
    assert!(!stderr.contains("expected u8"), "{stderr}");
}

/// `servod bench loop --cpu` names what a CPU number is, and this
/// machine's CPUs.
#[test]
fn bench_loop_cpu_gets_its_range() {
    fails_with(&["bench", "loop", "--cpu", "-1"], "CPUs are 0 or more");
    fails_with(
        &["bench", "loop", "--cpu", "4096"],
        "is not a CPU of this machine",
    );
}

/// `servod bench loop --alongside` is a way to run cyclictest: without
/// `--vs-cyclictest` it is refused, naming what it needs.
#[test]
fn bench_loop_alongside_needs_vs_cyclictest() {
    fails_with(&["bench", "loop", "--alongside"], "--vs-cyclictest");
}

/// `servod bench loop --sweep-phase`: the period is 1/--hz plus 3 µs (a
/// whole number of µs), the dither follows the rate, and the report says
/// so. Under the normal scheduler, so that it runs anywhere.
#[test]
fn bench_loop_sweep_phase_lengthens_the_period() {
    let report = common::json(&[
        "bench",
        "loop",
        "--hz",
        "500",
        "--seconds",
        "0.2",
        "--priority",
        "0",
        "--no-mlock",
        "--sweep-phase",
        "--json",
    ]);
    assert_eq!(report["sweep_phase"], true);
    let hz = report["hz"].as_f64().unwrap();
    assert!((1e6 / hz - 2003.0).abs() < 1e-9, "{hz}");
    // It ran: at 500 Hz the default 250 Hz dither has one cycle a half
    // period, which 499.25 Hz would not divide had it not followed. (How
    // many cycles ran depends on the machine's load: not checked.)
    assert!(report["cycles"].as_u64().unwrap() > 0);
}
