//! `servod identify --simulate` as a user runs it: a rig unlike the prior
//! identified end to end, the fitted file loaded back by `--rig`, `--json`,
//! `--plot`, bad numbers named, and no file from a failed fit.

mod common;

use common::{fails_with, json, servod, stdout_of};
use firmware_model::rig_file::FIG11_TOML;

/// The Fig. 11 rig with twice the mass and 0.7 of the supply pressure.
fn heavier_and_weaker(dir: &std::path::Path) -> std::path::PathBuf {
    let path = dir.join("true.toml");
    let text = FIG11_TOML
        .replace("load_mass_kg = 10.0", "load_mass_kg = 20.0")
        .replace(
            "supply_pressure_pa = 1.96133e6",
            "supply_pressure_pa = 1.372931e6",
        );
    assert_ne!(text, FIG11_TOML);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn a_rig_unlike_the_prior_is_identified_and_its_file_loads_back() {
    let dir = tempfile::tempdir().unwrap();
    let truth = heavier_and_weaker(dir.path());
    let out = dir.path().join("fitted.toml");
    let plot = dir.path().join("fig12.svg");
    let (t, o, p) = (
        truth.to_str().unwrap(),
        out.to_str().unwrap(),
        plot.to_str().unwrap(),
    );
    let text = stdout_of(&["identify", "--simulate", t, "--out", o, "--plot", p]);
    for needle in [
        "V = K_q sqrt(p_s - F_l/A_a)/A_a (Eq. 2)",
        "K_v (Eq. 33)",
        "written: hydraulics.orifice_width_m",
        "written: hydraulics.load_mass_kg",
        "kept at the prior's values: hydraulics.discharge_coefficient",
        "frequency response (Fig. 12)",
        "steps (Eq. 15",
        "residuals: rms",
    ] {
        assert!(text.contains(needle), "missing {needle}: {text}");
    }
    // The fitted file is a rig file: `check-config --rig` takes it, and
    // the schedule's K_v and T_v it gives (Eq. 49 at the default dither)
    // are the true rig's within 5 %.
    let fitted = json(&["check-config", "--rig", o, "--json"]);
    let truth_cc = json(&["check-config", "--rig", t, "--json"]);
    let prior_cc = json(&["check-config", "--json"]);
    for key in ["kv_per_s", "tv_s"] {
        let (f, tr, pr) = (
            fitted[key].as_f64().unwrap(),
            truth_cc[key].as_f64().unwrap(),
            prior_cc[key].as_f64().unwrap(),
        );
        assert!((f / tr - 1.0).abs() < 0.05, "{key}: fitted {f}, true {tr}");
        assert!(
            (pr / tr - 1.0).abs() > 0.1,
            "{key}: the prior is already {pr}"
        );
    }
    // The figure: well-formed SVG with the measured points as circles.
    let svg = std::fs::read_to_string(&plot).unwrap();
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let circles = doc
        .descendants()
        .filter(|n| n.has_tag_name("circle"))
        .count();
    // Four points in each panel, and the two legend swatches.
    assert_eq!(circles, 2 * 4 + 2, "{circles} circles");
    assert!(svg.contains("fitted rig (exact analysis)"));
}

#[test]
fn json_reports_the_fit_the_points_and_the_steps() {
    let dir = tempfile::tempdir().unwrap();
    let truth = heavier_and_weaker(dir.path());
    let out = dir.path().join("fitted.toml");
    let (t, o) = (truth.to_str().unwrap(), out.to_str().unwrap());
    let r = json(&[
        "identify",
        "--simulate",
        t,
        "--out",
        o,
        "--json",
        "--m-omega",
        "1,3",
        "--step-openings",
        "0.5",
    ]);
    // The schedule's model at the configured dither (Eq. 49) is what
    // check-config computes from the fitted file.
    let fitted_cc = json(&["check-config", "--rig", o, "--json"]);
    let d = &r["schedule_eq49"];
    assert_eq!(d["kv_per_s"], fitted_cc["kv_per_s"]);
    assert_eq!(d["tv_s"], fitted_cc["tv_s"]);
    let kv = &r["equivalent_eq33"]["kv_per_s"];
    assert!(kv["sigma"].as_f64().unwrap() > 0.0);
    assert!(kv["value"].as_f64().unwrap() < kv["prior"].as_f64().unwrap());
    let points = r["frequency_points"].as_array().unwrap();
    assert_eq!(points.len(), 2);
    for p in points {
        let (m, f) = (
            p["measured_gain_per_s"].as_f64().unwrap(),
            p["fitted_gain_per_s"].as_f64().unwrap(),
        );
        assert!((m / f - 1.0).abs() < 0.02, "{p}");
        let sigma = p["measured_gain_sigma_per_s"].as_f64().unwrap();
        assert!(sigma > 0.0 && (m - f).abs() < 3.0 * sigma, "{p}");
        assert!(p["test"].as_str().unwrap().contains("(Fig. 12)"));
        // Fig. 12's normalized gain: below the massless 1/sqrt(2).
        let q1 = p["measured_q1"].as_f64().unwrap();
        assert!(q1 > 0.2 && q1 < std::f64::consts::FRAC_1_SQRT_2, "{p}");
        assert!((q1 / p["fitted_q1"].as_f64().unwrap() - 1.0).abs() < 0.02);
    }
    assert_eq!(r["steps"].as_array().unwrap().len(), 1);
    assert_eq!(r["written_keys"][1][0], "hydraulics.load_mass_kg");
    assert!(r["residuals"]["rms_m"].as_f64().unwrap() < 2e-6);
    assert!(out.exists());
    // On wall-clock nodes behind a timed bus the command's delay is
    // modelled: the same rig, as closely.
    let wall = json(&[
        "identify",
        "--simulate",
        t,
        "--out",
        o,
        "--json",
        "--m-omega",
        "1,3",
        "--step-openings",
        "0.5",
        "--simulated-clock",
        "wall",
    ]);
    let (a, b) = (
        wall["equivalent_eq33"]["kv_per_s"]["value"]
            .as_f64()
            .unwrap(),
        kv["value"].as_f64().unwrap(),
    );
    assert!((a / b - 1.0).abs() < 1e-3, "{a} vs {b}");
    assert!(wall["residuals"]["rms_m"].as_f64().unwrap() < 3e-6);
}

#[test]
fn bad_numbers_are_named_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let truth = heavier_and_weaker(dir.path());
    let out = dir.path().join("fitted.toml");
    let (t, o) = (truth.to_str().unwrap(), out.to_str().unwrap());
    let base = ["identify", "--simulate", t, "--out", o];
    let with = |extra: &[&'static str]| -> Vec<&str> {
        base.iter().copied().chain(extra.iter().copied()).collect()
    };
    fails_with(
        &with(&["--m-omega", "1,-2"]),
        "-2 must be a finite number > 0",
    );
    fails_with(&with(&["--step-openings", "1.5"]), "1.5 is above 1");
    fails_with(
        &with(&["--position-limit-m", "nan"]),
        "nan must be a finite number > 0",
    );
    fails_with(
        &with(&["--max-current-a", "0.5"]),
        "--max-current-a 0.5 is above control.current_limit_a = 0.02",
    );
    // A test that the position limit cannot hold is refused before
    // anything moves, naming the test and the figure.
    fails_with(
        &with(&["--m-omega", "0.05"]),
        "test `frequency response at m_omega = 0.05 (Fig. 12)` would move the piston",
    );
    fails_with(&with(&["--plot", "fig.png"]), "servod writes SVG");
    fails_with(&with(&["--plot", "-"]), "the report goes to stdout");
    // --out over an input.
    fails_with(
        &["identify", "--simulate", t, "--out", t],
        "is the same file as --simulate",
    );
    assert!(!out.exists());
}

#[test]
fn a_failed_fit_writes_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let truth = heavier_and_weaker(dir.path());
    let out = dir.path().join("fitted.toml");
    let (t, o) = (truth.to_str().unwrap(), out.to_str().unwrap());
    let failure = servod()
        .args([
            "identify",
            "--simulate",
            t,
            "--out",
            o,
            "--max-iterations",
            "1",
        ])
        .assert()
        .failure()
        .get_output()
        .clone();
    let stderr = String::from_utf8_lossy(&failure.stderr);
    assert!(
        stderr.contains("no rig file written")
            && stderr.contains("did not converge in 1 iterations"),
        "{stderr}"
    );
    assert!(!out.exists());
    // A sensor that falls silent: the test is named, the valve made safe.
    let silent = dir.path().join("silent.toml");
    std::fs::write(
        &silent,
        format!("{FIG11_TOML}\n[faults]\nsilent_after_s = 0.5\nsilent_nodes = \"sensor\"\n"),
    )
    .unwrap();
    fails_with(
        &[
            "identify",
            "--simulate",
            silent.to_str().unwrap(),
            "--out",
            o,
        ],
        "no actuator_position from the sensor for 3 cycles",
    );
    assert!(!out.exists());
}

#[test]
fn with_a_known_static_load_the_friction_is_fitted_too() {
    let dir = tempfile::tempdir().unwrap();
    let loaded = format!("{FIG11_TOML}static_load_n = 60.0\n");
    let prior = dir.path().join("prior.toml");
    std::fs::write(&prior, &loaded).unwrap();
    let truth = dir.path().join("true.toml");
    std::fs::write(
        &truth,
        loaded.replace("friction_n = 58.8399", "friction_n = 29.41995"),
    )
    .unwrap();
    let out = dir.path().join("fitted.toml");
    let (p, t, o) = (
        prior.to_str().unwrap(),
        truth.to_str().unwrap(),
        out.to_str().unwrap(),
    );
    // The drift against the load is predicted: at m_omega = 0.5 it would
    // leave the limit, and the plan says so.
    fails_with(
        &["identify", "--simulate", t, "--rig", p, "--out", o],
        "test `frequency response at m_omega = 0.5 (Fig. 12)` would move the piston",
    );
    let r = json(&[
        "identify",
        "--simulate",
        t,
        "--rig",
        p,
        "--out",
        o,
        "--json",
        "--m-omega",
        "1,2",
    ]);
    let friction = r["fitted"]["friction_n"]["value"].as_f64().unwrap();
    assert!((friction / 29.41995 - 1.0).abs() < 0.01, "{friction}");
    assert_eq!(r["written_keys"][2][0], "hydraulics.friction_n");
    let kept: Vec<&str> = r["kept_from_prior"]
        .as_array()
        .unwrap()
        .iter()
        .map(|k| k.as_str().unwrap())
        .collect();
    assert!(!kept.contains(&"hydraulics.friction_n"), "{kept:?}");
    // The file says so and loads back with the fitted friction.
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(text.contains("with the static load, F_l ="), "{text}");
    let file: firmware_model::rig_file::RigFile = toml::from_str(&text).unwrap();
    file.validate().unwrap();
    assert_eq!(file.hydraulics.friction_n, friction);
    assert_eq!(file.hydraulics.static_load_n, 60.0);
}

#[test]
fn iface_and_simulate_exclude_each_other_and_a_missing_interface_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let truth = heavier_and_weaker(dir.path());
    let out = dir.path().join("fitted.toml");
    let (t, o) = (truth.to_str().unwrap(), out.to_str().unwrap());
    fails_with(
        &["identify", "--simulate", t, "--iface", "vcan0", "--out", o],
        "cannot be used with",
    );
    fails_with(&["identify", "--out", o], "--simulate");
    // No such interface here (and on this machine perhaps no CAN at all):
    // refused before any test, nothing written.
    let stderr = common::stderr_of_failure(&["identify", "--iface", "nosuchcan0", "--out", o]);
    assert!(
        stderr.contains("nosuchcan0") || stderr.contains("CAN"),
        "{stderr}"
    );
    assert!(!out.exists());
}
