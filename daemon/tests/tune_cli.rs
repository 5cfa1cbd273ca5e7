//! `servod tune dither` as a user runs it.

mod common;

use common::{fails_with, json, servod, stdout_of};

#[test]
fn the_default_rig_at_1_khz_gets_0_75_ma_at_500_hz() {
    let out = stdout_of(&["tune", "dither"]);
    assert!(
        out.contains("Chosen: [control.dither] amplitude_a = 0.00075, frequency_hz = 500"),
        "{out}"
    );
    for needle in [
        "m Omega < 3",
        "ripple > 1.00e-5 m",
        "<- chosen",
        "scheduled gain, A/m",
    ] {
        assert!(out.contains(needle), "missing {needle}: {out}");
    }
    let loose = stdout_of(&["tune", "dither", "--ripple-bound-m", "1e-3"]);
    assert!(
        loose.contains("loop too fast: K/omega = 0.334 > 0.25"),
        "{loose}"
    );
    let report = json(&["tune", "dither", "--json"]);
    let candidates = report["candidates"].as_array().unwrap();
    assert_eq!(candidates.len(), 16 * 16);
    let chosen = &candidates[report["choice"].as_u64().unwrap() as usize];
    assert_eq!(chosen["pass"], true);
    assert_eq!(chosen["frequency_hz"], 500.0);
    let m_omega = chosen["m_omega"].as_f64().unwrap();
    assert!((m_omega - 3.508).abs() < 1e-3, "{m_omega}");
    let ripple = chosen["ripple_m"].as_f64().unwrap();
    // Every passing candidate ripples at least as much.
    for c in candidates.iter().filter(|c| c["pass"] == true) {
        assert!(c["ripple_m"].as_f64().unwrap() >= ripple);
    }
    assert!(report["schedule"]["gain_a_per_m"].as_f64().unwrap() > 0.0);
}

#[test]
fn the_written_config_passes_check_config_with_the_chosen_dither() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.toml");
    std::fs::write(
        &input,
        "# mine\n[control]\ndamping_ratio = 0.9\n\n[control.dither]\namplitude_a = 0.002\nfrequency_hz = 125.0\n",
    )
    .unwrap();
    let out = dir.path().join("tuned.toml");
    let (i, o) = (input.to_str().unwrap(), out.to_str().unwrap());
    let report = json(&[
        "tune",
        "dither",
        "--config",
        i,
        "--json",
        "--write-config",
        o,
    ]);
    assert_eq!(report["written"], o);
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.contains("damping_ratio = 0.9"), "{text}");
    assert!(text.contains("[control.dither]"), "{text}");
    // The input's comments and layout stay; only the tuned keys change.
    assert!(text.contains("# mine\n[control]\n"), "{text}");
    assert!(!text.contains("frequency_hz = 125.0"), "{text}");
    let checked = json(&["check-config", "--config", o, "--json"]);
    let chosen = &report["candidates"][report["choice"].as_u64().unwrap() as usize];
    assert_eq!(checked["dither_m_omega"], chosen["m_omega"]);
    assert_eq!(checked["gain_a_per_m"], report["schedule"]["gain_a_per_m"]);
    // The input is never overwritten.
    fails_with(
        &["tune", "dither", "--config", i, "--write-config", i],
        "is the input --config",
    );
    assert!(std::fs::read_to_string(&input)
        .unwrap()
        .contains("frequency_hz = 125.0"));
}

#[test]
fn bad_values_are_refused_naming_them() {
    for (args, needle) in [
        (
            &["--ripple-bound-m", "-1"][..],
            "-1 must be a finite number > 0",
        ),
        (&["--loop-hz", "0"][..], "0 must be a finite number > 0"),
        (&["--loop-hz", "30000"][..], "30000 is above 20000 Hz"),
        (
            &["--offset-a", "nan"][..],
            "nan must be a finite number >= 0",
        ),
        (&["--amplitudes-a", "1e-3,x"][..], "'x' is not a number"),
    ] {
        let mut all = vec!["tune", "dither"];
        all.extend_from_slice(args);
        let out = servod().args(&all).assert().code(2).get_output().clone();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(needle), "{all:?}: {stderr}");
    }
    fails_with(
        &["tune", "dither", "--ripple-bound-m", "1e-9"],
        "no dither meets every constraint at 1000 Hz",
    );
}
