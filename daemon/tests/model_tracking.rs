//! `[model_tracking]` in `servod run --loopback`: the online estimate of
//! K_v, T_v reaches the summary, the record's columns and `servod ctl
//! status`; with `reschedule` a drifted estimate becomes the schedule.
//! The rig is Fig. 11's with 40 kg, on which the estimate is 17 % above
//! Eq. 49's K_v in the Pair (hil-sim/tests/tracking.rs): a drift of 5 %
//! is seen.

mod common;

use std::path::Path;

use common::tolerant_config;
use serde_json::Value;

const RIG_40_KG: &str = "[hydraulics]\norifice_width_m = 2.0e-3\ndischarge_coefficient = 0.61\n\
oil_density_kg_m3 = 870.0\npiston_area_m2 = 1.374e-4\nsupply_pressure_pa = 1.96133e6\n\
friction_n = 58.8399\nload_mass_kg = 40.0\nspool_stroke_m = 0.6e-3\n";

/// A 0.1 mm sine at 1 Hz plus 20 µm at 7 Hz: inside the dither's linear range.
const REFERENCE: &str = "sine:0.0001:1+sine:0.00002:7";

/// Runs 4 s with `[model_tracking]` = `tracking`; (summary, stderr, record).
fn run(dir: &Path, tracking: &str) -> (Value, String, String) {
    let config = tolerant_config(dir);
    let mut text = std::fs::read_to_string(&config).unwrap();
    text.push_str(&format!("[model_tracking]\n{tracking}"));
    std::fs::write(&config, text).unwrap();
    let rig = dir.join("rig.toml");
    std::fs::write(&rig, RIG_40_KG).unwrap();
    let (summary, record) = (dir.join("summary.json"), dir.join("run.csv"));
    let out = common::servod()
        .args([
            "run",
            "--loopback",
            "--reference",
            REFERENCE,
            "--duration-s",
            "4",
        ])
        .arg("--config")
        .arg(&config)
        .arg("--rig")
        .arg(&rig)
        .arg("--summary-json")
        .arg(&summary)
        .arg("--record")
        .arg(&record)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s: Value = serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    (
        s,
        String::from_utf8_lossy(&out.stderr).into_owned(),
        std::fs::read_to_string(&record).unwrap(),
    )
}

/// The plumbing, not the accuracy (that is hil-sim/tests/tracking.rs, on
/// simulated time): on a loaded machine the loopback's feedback comes late
/// or not at all in many cycles, and each gap restarts the estimate's
/// filter. Measured here, quiet: K_v 32.8 ± 1.6 1/s from 1092 samples,
/// as in the Pair.
#[test]
fn the_estimate_reaches_the_summary_and_the_record() {
    let dir = tempfile::tempdir().unwrap();
    let (s, log, record) = run(
        dir.path(),
        "drift_fraction = 10.0
",
    );
    let m = &s["model"];
    let (kv, schedule_kv) = (
        m["kv_per_s"].as_f64().unwrap(),
        s["kv_per_s"].as_f64().unwrap(),
    );
    let samples = m["samples"].as_u64().unwrap();
    assert!(samples >= 50, "{m}");
    // Settling until model_tracking.min_samples (default 1000).
    assert_eq!(m["settling"], samples < 1000, "{m}");
    assert!(kv.is_finite() && kv > 0.0, "{m}");
    // No drift at 1000 %: the schedule stays.
    assert_eq!(m["drifted"], false, "{m} vs {schedule_kv}");
    assert!(!log.contains("new gain schedule: model estimate"), "{log}");
    let header = record.lines().next().unwrap();
    assert!(
        header.ends_with(",model_kv_per_s,model_kv_std_per_s,model_tv_s"),
        "{header}"
    );
    // The last row's estimate is the summary's.
    let last = record.lines().last().unwrap();
    let kv_column: f64 = last.split(',').nth(14).unwrap().parse().unwrap();
    assert!((kv_column / kv - 1.0).abs() < 1e-4, "{last} vs {kv}");
}

#[test]
fn a_drifted_estimate_becomes_the_schedule_with_reschedule() {
    let dir = tempfile::tempdir().unwrap();
    let (s, log, _) = run(
        dir.path(),
        "drift_fraction = 0.05\nmin_samples = 500\nreschedule = true\n",
    );
    assert!(log.contains("model drift: the estimate K_v"), "{log}");
    assert!(log.contains("new gain schedule: model estimate"), "{log}");
    // The summary's schedule is the last one: retuned for an estimate.
    let rig: firmware_model::RigFile = toml::from_str(RIG_40_KG).unwrap();
    let config = firmware_model::control::config::ControlConfig::DEFAULT;
    let coefficients =
        |m: f64, r: f64| firmware_model::analysis::transfer_function::alpha_beta(m, r);
    let analysis = firmware_model::control::schedule::compute(
        &rig.hydraulics,
        &rig.pilot,
        &config,
        None,
        &coefficients,
    );
    let kv = s["kv_per_s"].as_f64().unwrap();
    assert!(
        (kv / analysis.kv_per_s - 1.0).abs() > 0.05,
        "{kv} vs {}",
        analysis.kv_per_s
    );
}
