//! Closed-loop behaviour of the controller against the real valve and
//! sensor nodes (a `Pair`: in process, deterministic): step responses
//! against what the schedule predicts.

mod common_loop;

use common_loop::{measured_step, schedule_for};
use firmware_model::analysis::transfer_function::alpha_beta;
use firmware_model::control::config::ControlConfig;
use firmware_model::control::model::StepMetrics;
use firmware_model::rig_file::RigFile;

struct StepResult {
    measured: StepMetrics,
    predicted: StepMetrics,
}

/// Runs a step of `step_m` at t = 0.1 s of active time without dither and
/// measures it.
fn step_response(rig: RigFile, config: ControlConfig, step_m: f64, duration_s: f64) -> StepResult {
    step_response_with(rig, config, step_m, duration_s)
}

fn no_dither() -> ControlConfig {
    let mut c = ControlConfig::DEFAULT;
    c.dither.amplitude_a = 0.0;
    c
}

fn report(label: &str, r: &StepResult) {
    println!(
        "{label}: t63 measured {:.2} ms predicted {:.2} ms; 1 % settling measured {:.1} ms predicted {:.1} ms; overshoot {:.2} % (model {:.2} %)",
        r.measured.t63_s().unwrap_or(f64::NAN) * 1e3,
        r.predicted.t63_s().unwrap_or(f64::NAN) * 1e3,
        r.measured.settling_s().unwrap_or(f64::NAN) * 1e3,
        r.predicted.settling_s().unwrap_or(f64::NAN) * 1e3,
        r.measured.overshoot() * 100.0,
        r.predicted.overshoot() * 100.0,
    );
}

#[test]
fn five_mm_step_without_dither_settles_as_predicted() {
    let config = no_dither();
    let r = step_response(RigFile::FIG11, config, 0.005, 0.5);
    report("5 mm, no dither", &r);
    let settle = r.measured.settling_s().expect("settled within 1 %");
    let predicted = r.predicted.settling_s().expect("model settles");
    assert!(
        settle <= 1.25 * predicted,
        "settled in {settle} s, predicted {predicted} s"
    );
    let zeta = config.damping_ratio;
    let allowed = (-std::f64::consts::PI * zeta / (1.0 - zeta * zeta).sqrt()).exp();
    assert!(
        r.measured.overshoot() <= allowed,
        "overshoot {}",
        r.measured.overshoot()
    );
}

fn step_response_with(
    rig: RigFile,
    config: ControlConfig,
    step_m: f64,
    duration_s: f64,
) -> StepResult {
    let schedule = schedule_for(&rig, &config, &alpha_beta);
    let (measured, predicted) = measured_step(&rig, config, schedule, step_m, duration_s);
    StepResult {
        measured,
        predicted,
    }
}

/// With dither the valve is linearized near the origin (Eq. 49) but its
/// static map steepens towards Eq. 33's K_v, and its lag towards Eq. 15's,
/// for offsets beyond the dither's height; the scheduled model includes
/// both. The measured closed-loop time constant (63 % time) of 1 mm and
/// 5 mm steps, and of a 1 mm step with four times the load mass, matches the
/// model's within 10 %; so does the loop without dither.
#[test]
fn dither_steps_match_the_scheduled_model_within_10_percent() {
    let config = ControlConfig::DEFAULT;
    for (label, mass, step) in [
        ("1 mm", 10.0, 0.001),
        ("5 mm", 10.0, 0.005),
        ("1 mm, 40 kg", 40.0, 0.001),
    ] {
        let mut rig = RigFile::FIG11;
        rig.hydraulics.load_mass_kg = mass;
        let with = step_response_with(rig.clone(), config, step, 0.5);
        report(&format!("{label}, dither"), &with);
        let without = step_response(rig, no_dither(), step, 0.5);
        report(&format!("{label}, no dither"), &without);
        for (what, r) in [("dither", &with), ("no dither", &without)] {
            let (m, p) = (r.measured.t63_s().unwrap(), r.predicted.t63_s().unwrap());
            assert!(
                (m / p - 1.0).abs() <= 0.10,
                "{label}, {what}: t63 measured {m} s, model {p} s"
            );
        }
    }
}
