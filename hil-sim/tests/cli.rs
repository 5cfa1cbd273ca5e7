//! The binary as a user runs it: help, argument errors, the experiment's
//! JSON, the benchmark, and a clear error where there is no CAN.

use assert_cmd::Command;

fn hil_sim() -> Command {
    let mut cmd = Command::cargo_bin("hil-sim").unwrap();
    cmd.env("RUST_LOG", "warn");
    cmd
}

fn stdout_of(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn help_explains_the_options() {
    let help = stdout_of(hil_sim().arg("--help"));
    for needle in [
        "--iface",
        "--clock",
        "--sync-period-us",
        "--command-timeout-ms",
        "--valve-node",
        "--sensor-node",
        "--record",
        "--drop-fraction",
        "--silent-after-s",
        "--silent-nodes",
        "--error-frame-at-s",
        "experiment",
        "bench",
    ] {
        assert!(help.contains(needle), "--help lacks {needle}:\n{help}");
    }
    let help = stdout_of(hil_sim().args(["experiment", "frequency-response", "--help"]));
    for needle in ["--m-omega", "--fidelity", "--drive", "--json", "--rig"] {
        assert!(help.contains(needle), "{needle}:\n{help}");
    }
}

#[test]
fn iface_is_required_and_bad_values_are_named() {
    let out = hil_sim().output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--iface"));
    let out = hil_sim()
        .args(["--iface", "vcan0", "--valve-node", "200"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("200"));
    let out = hil_sim()
        .args(["--iface", "vcan0", "--drop-fraction", "1.5"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("'1.5' for '--drop-fraction <F>': must be a fraction, 0..=1"),
        "{err}"
    );
    let out = hil_sim()
        .args(["--iface", "vcan0", "--valve-node", "0x20"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("share node id"));
}

#[test]
fn opening_an_interface_that_is_no_can_interface_fails_cleanly() {
    // `lo` exists everywhere and is no CAN interface: without kernel CAN
    // socket(AF_CAN) fails, with it bind() does. Either way: exit 1, one
    // message, no panic.
    let out = hil_sim()
        .args(["--iface", "lo", "--duration-s", "0.1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("opening CAN interface `lo`"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn experiment_prints_json_and_a_table() {
    let text = stdout_of(hil_sim().args([
        "experiment",
        "frequency-response",
        "--m-omega",
        "0.3,3,20",
        "--json",
        "--quiet",
    ]));
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["fidelity"], "paper");
    assert_eq!(v["drive"], "override");
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 3);
    for (p, m) in points.iter().zip([0.3, 3.0, 20.0]) {
        assert_eq!(p["m_omega"].as_f64(), Some(m));
        let measured = p["measured_gain"].as_f64().unwrap();
        let analytic = p["analytic_gain"].as_f64().unwrap();
        assert!((measured / analytic - 1.0).abs() < 0.01, "{p}");
    }
    let out = hil_sim()
        .args([
            "experiment",
            "frequency-response",
            "--m-omega",
            "1",
            "--fidelity",
            "compressible",
            "--drive",
            "current",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let table = String::from_utf8(out.stdout).unwrap();
    assert!(
        table.contains("fidelity compressible, spool drive current"),
        "{table}"
    );
    let progress = String::from_utf8(out.stderr).unwrap();
    assert!(progress.contains("[1/1] m_omega = 1"), "{progress}");
    let out = hil_sim()
        .args(["experiment", "frequency-response", "--m-omega", "0,1"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

/// Runs `hil-sim ARGS`, expects exit `code` and every needle on stderr, no
/// panic, and no number written out in hundreds of digits.
fn fails_with(args: &[&str], code: i32, needles: &[&str]) {
    let out = hil_sim().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "{args:?}: {err}");
    for needle in needles {
        assert!(err.contains(needle), "{args:?}: no {needle:?} in {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    assert!(!err.contains("0000000000"), "{err}");
}

/// A flag's error names the flag and the value as the user typed it (not
/// the rig-file key it overrides, nor the value converted to seconds), and
/// a negative value gets the range, not "unexpected argument".
#[test]
fn flag_errors_name_the_flag_and_the_value_as_typed() {
    let delay = ["--iface", "vcan0", "--delay-ms=-5"];
    fails_with(&delay, 2, &["'-5' for '--delay-ms <MS>'", "must be >= 0"]);
    let out = hil_sim().args(delay).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !err.contains("faults.delay_s") && !err.contains("0.005"),
        "{err}"
    );
    for id in ["300", "-1", "0x80"] {
        fails_with(
            &["--iface", "vcan0", "--valve-node", id],
            2,
            &[&format!("'{id}' for '--valve-node <N>'"), "1..=127"],
        );
    }
    fails_with(
        &["--iface", "vcan0", "--sensor-node", "-1"],
        2,
        &["'-1' for '--sensor-node <N>'", "1..=127"],
    );
    fails_with(
        &["--iface", "vcan0", "--sync-period-us", "-1"],
        2,
        &["'-1' for '--sync-period-us <US>'", "1..=1000000"],
    );
    fails_with(
        &["--iface", "vcan0", "--command-timeout-ms", "-5"],
        2,
        &["'-5' for '--command-timeout-ms <MS>'", "must be > 0"],
    );
    fails_with(
        &["--iface", "vcan0", "--heartbeat-ms", "70000"],
        2,
        &["'70000' for '--heartbeat-ms <MS>'", "1..=65535"],
    );
    fails_with(
        &["--iface", "lo", "--duration-s", "1e300"],
        2,
        &["'1e300' for '--duration-s <S>'", "at most 1e9"],
    );
    fails_with(
        &["--iface", "vcan0", "--silent-after-s", "-1"],
        2,
        &["'-1' for '--silent-after-s <S>'", "must be >= 0"],
    );
    fails_with(
        &["experiment", "frequency-response", "--m-omega", "-1,2"],
        2,
        &["'-1' for '--m-omega <M_OMEGA>'", "must be > 0"],
    );
    fails_with(
        &["experiment", "frequency-response", "--measure-periods", "0"],
        2,
        &["'0' for '--measure-periods", "1..=100000"],
    );
    fails_with(
        &["--iface", "vcan0", "--fault-seed", "-1"],
        2,
        &["'-1' for '--fault-seed <N>'", "a whole number in 0..="],
    );
    fails_with(
        &["bench", "--sim-seconds", "-1"],
        2,
        &["'-1' for '--sim-seconds <S>'", "must be > 0"],
    );
}

/// `--node-reset NODE@S`: the flag, the value as typed and what is wrong.
#[test]
fn node_reset_errors_name_the_flag_and_the_value() {
    fails_with(
        &["--iface", "vcan0", "--node-reset", "pump@1"],
        2,
        &[
            "'pump@1' for '--node-reset <NODE@S>'",
            "none of sensor, valve, all",
        ],
    );
    fails_with(
        &["--iface", "vcan0", "--node-reset", "valve@soon"],
        2,
        &["'valve@soon' for '--node-reset <NODE@S>'", "seconds >= 0"],
    );
    fails_with(
        &["--iface", "vcan0", "--node-reset", "valve"],
        2,
        &["expected NODE@S"],
    );
}

/// `--record` never overwrites the rig file it was given.
#[test]
fn the_record_is_never_the_rig_file() {
    let dir = tempfile::tempdir().unwrap();
    let rig = dir.path().join("rig.toml");
    std::fs::write(&rig, firmware_model::rig_file::FIG11_TOML).unwrap();
    let before = std::fs::read(&rig).unwrap();
    let same = dir.path().join(".").join("rig.toml");
    fails_with(
        &[
            "--iface",
            "lo",
            "--rig",
            rig.to_str().unwrap(),
            "--record",
            same.to_str().unwrap(),
        ],
        1,
        &["is the same file as --rig"],
    );
    assert_eq!(std::fs::read(&rig).unwrap(), before);
}

/// Runs that would take years stop at once and say the limit; progress
/// drawing stays off stderr when it is not a terminal.
#[test]
fn endless_runs_are_refused_with_the_limit() {
    for m_omega in ["1e300", "1e-300"] {
        fails_with(
            &["experiment", "frequency-response", "--m-omega", m_omega],
            1,
            &[
                &format!("measuring m_omega = {m_omega}"),
                "the limit is 1e9 steps a point",
            ],
        );
    }
    fails_with(
        &["bench", "--sim-seconds", "1e300"],
        1,
        &["--sim-seconds 1e300", "the limit is 1e8"],
    );
    fails_with(
        &["bench", "--sim-seconds", "200", "--sync-period-us", "1"],
        1,
        &[
            "2.0e8 SYNC cycles",
            "the limit is 1e8 (100 s at this period)",
        ],
    );
    let out = hil_sim()
        .args(["bench", "--sim-seconds", "0.01"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains('\r') && !err.contains('\x1b'), "{err:?}");
}

#[test]
fn bench_prints_both_fidelities() {
    let text = stdout_of(hil_sim().args(["bench", "--sim-seconds", "0.02", "--json"]));
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let rows = v.as_array().unwrap();
    assert_eq!(rows.len(), 4);
    assert_eq!(rows[0]["fidelity"], "paper");
    assert_eq!(rows[2]["fidelity"], "compressible");
    for r in rows {
        assert!(r["node_sim_s_per_wall_s"].as_f64().unwrap() > 0.0);
        assert!(r["plant_us_per_cycle"].as_f64().unwrap() > 0.0);
        assert_eq!(r["cycles"].as_u64(), Some(20));
        assert_eq!(r["repeats"].as_u64(), Some(5));
    }
}

#[test]
fn bench_repeats_and_prints_the_spread() {
    let text = stdout_of(hil_sim().args(["bench", "--sim-seconds", "0.01", "--repeat", "2"]));
    assert!(text.contains("least time of 2 runs of each case"), "{text}");
    assert!(
        text.contains("slowest case / fastest case, per cycle:"),
        "{text}"
    );
    fails_with(
        &["bench", "--repeat", "0"],
        2,
        &[
            "'0' for '--repeat <N>'",
            "must be a whole number in 1..=100",
        ],
    );
}

#[test]
fn faults_in_the_rig_file_are_read() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rig.toml");
    std::fs::write(
        &path,
        "[hydraulics]\norifice_width_m = 2.0e-3\ndischarge_coefficient = 0.61\n\
         oil_density_kg_m3 = 870.0\npiston_area_m2 = 1.374e-4\nsupply_pressure_pa = 1.96133e6\n\
         friction_n = 58.8399\nload_mass_kg = 10.0\nspool_stroke_m = 0.6e-3\n\n\
         [faults]\nsilent_nodes = \"everything\"\n",
    )
    .unwrap();
    let out = hil_sim()
        .args(["--iface", "vcan0", "--rig"])
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("everything") && err.contains("rig.toml"),
        "{err}"
    );
}
