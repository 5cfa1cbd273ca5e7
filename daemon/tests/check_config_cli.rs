//! `servod check-config` as a user runs it.

use assert_cmd::Command;

fn check(text: &str) -> (bool, String, String) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("servod.toml");
    std::fs::write(&path, text).unwrap();
    let out = Command::cargo_bin("servod")
        .unwrap()
        .args(["check-config", "--config", path.to_str().unwrap()])
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

#[test]
fn the_example_passes_and_prints_derived_values() {
    let (ok, stdout, stderr) = check(include_str!("../../servod.example.toml"));
    assert!(ok, "{stderr}");
    for needle in [
        "K_v, 1/s",
        "dither m Omega",
        "scheduled gain, A/m",
        "worst-cycle bus load",
    ] {
        assert!(stdout.contains(needle), "missing {needle}: {stdout}");
    }
}

#[test]
fn malformed_unknown_and_out_of_range_are_rejected_naming_the_key() {
    let (ok, _, err) = check("[control\nloop_hz = 1000\n");
    assert!(!ok && err.contains("servod.toml"), "{err}");
    let (ok, _, err) = check("[control]\nloop_hz = 1000\ndamping = 0.7\n");
    assert!(!ok && err.contains("damping"), "{err}");
    let (ok, _, err) = check("[control]\ndamping_ratio = -0.7\n");
    assert!(
        !ok && err.contains("control.damping_ratio") && err.contains("-0.7"),
        "{err}"
    );
    let (ok, _, err) = check("[control]\nloop_hz = 4000\n");
    assert!(
        !ok && err.contains("control.loop_hz") && err.contains("bus"),
        "{err}"
    );
}

#[test]
fn settings_that_can_never_work_are_rejected_naming_the_key_and_value() {
    let cases: [(&str, &[&str]); 9] = [
        (
            "[realtime]\ncpu = 9999\n",
            &["realtime.cpu", "9999", "not a CPU of this machine"],
        ),
        ("[can]\niface = \"\"\n", &["can.iface", "empty"]),
        (
            "[can]\niface = \"can-servo-rig-01\"\n",
            &["can.iface", "can-servo-rig-01", "IFNAMSIZ"],
        ),
        (
            "[control]\noverrun_fault_count = 5000\n",
            &[
                "control.overrun_fault_count",
                "5000",
                "control.overrun_window_cycles",
                "1000",
            ],
        ),
        (
            "[can]\nbitrate_bps = 1e9\n",
            &["can.bitrate_bps", "1e9", "1000000"],
        ),
        ("[can]\nbitrate_bps = nan\n", &["can.bitrate_bps", "NaN"]),
        // Accepted before, with an infinite time constant and a
        // 150-digit damping ratio in the table.
        (
            "[control]\ndelay_cycles = 1e300\n",
            &["control.delay_cycles", "1e300", "at most 100"],
        ),
        (
            "[control]\nposition_limit_m = 0.2\n",
            &["control.position_limit_m", "0.2", "plant.piston_stroke_m"],
        ),
        (
            "[control]\ndelay_phase_budget_rad = 2\n",
            &["control.delay_phase_budget_rad", "= 2", "phase margin"],
        ),
    ];
    for (text, needles) in cases {
        let (ok, _, err) = check(text);
        assert!(!ok, "accepted {text:?}");
        for needle in needles {
            assert!(err.contains(needle), "{text:?}: no {needle:?} in {err}");
        }
    }
    // The edges of what does work.
    for text in [
        "[realtime]\ncpu = 0\n",
        "[can]\niface = \"can-servo-rig-1\"\n",
        "[control]\noverrun_fault_count = 1000\n",
    ] {
        let (ok, _, err) = check(text);
        assert!(ok, "{text:?}: {err}");
    }
}

#[test]
fn the_highest_loop_rate_shown_is_accepted_and_one_more_is_refused() {
    let (ok, stdout, err) = check("");
    assert!(ok, "{err}");
    let shown: f64 = stdout
        .lines()
        .find(|l| l.contains("highest loop rate under the load limit"))
        .and_then(|l| l.split_whitespace().last())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no highest loop rate in {stdout}"));
    // Without dither: any loop rate divides it.
    let at = |hz: f64| format!("[control]\nloop_hz = {hz}\n[control.dither]\namplitude_a = 0.0\n");
    let (ok, _, err) = check(&at(shown));
    assert!(ok, "loop_hz = {shown}, the rate shown, refused: {err}");
    let (ok, _, err) = check(&at(shown + 1.0));
    assert!(!ok && err.contains("control.loop_hz"), "{err}");
}
