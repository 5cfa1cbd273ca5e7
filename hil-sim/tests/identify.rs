//! `servod identify`'s core on the in-process plant through the codec
//! (hil-sim's `identify`): rigs that differ from the prior are identified,
//! their equivalent transfer function (Eq. 33) within 5 %, the measured
//! Fig. 12 points within 2 % of the true rig's analysis, and with sensor
//! noise within the uncertainty the fit reports.

use std::time::Instant;

use firmware_model::analysis::transfer_function;
use firmware_model::analysis::trapezoid::Trapezoid;
use firmware_model::control::config::ControlConfig;
use firmware_model::control::schedule;
use firmware_model::protocol::{ControlWord, Message, ValveCommand};
use firmware_model::rig_file::RigFile;
use hil_sim::fault_config::{FaultConfig, SilentNodes};
use hil_sim::identify::bus::{run, PairBus, RunError};
use hil_sim::identify::fit::{FitError, FitSettings};
use hil_sim::identify::fundamental::predicted_point;
use hil_sim::identify::plan::{Plan, PlanError, Settings};
use hil_sim::identify::session::{Session, SessionError};
use hil_sim::identify::{analyse, AnalysisError, Identification};
use hil_sim::pair::Sender;

fn settings() -> Settings {
    Settings {
        m_omegas: vec![0.7, 2.0],
        step_openings: vec![0.3, 1.0],
        ..Settings::default()
    }
}

fn identify(truth: &RigFile, faults: FaultConfig, prior: &RigFile) -> Identification {
    let started = Instant::now();
    let settings = settings();
    let plan = Plan::new(prior, &settings).unwrap();
    let mut bus = PairBus::new(truth, faults, settings.period_s).unwrap();
    let records = run(&mut bus, Session::new(plan, prior), |_| {}).unwrap();
    let id = fit_with_defaults(prior, &records, settings.period_s);
    eprintln!(
        "identified in {:.2} s ({} iterations, {:.2} s simulated)",
        started.elapsed().as_secs_f64(),
        id.fit.iterations,
        bus.sim_time_s()
    );
    id
}

/// The records analysed with the default fit settings.
fn fit_with_defaults(
    prior: &RigFile,
    records: &[hil_sim::identify::session::TestRecord],
    period_s: f64,
) -> Identification {
    analyse(prior, records, period_s, &FitSettings::default(), |_, _| {}).unwrap()
}

/// Eq. 33 written out here: T_v = m/(3 tau-per-second), K_v = V/sqrt(2).
fn eq33(file: &RigFile) -> transfer_function::FirstOrder {
    let y0 = file.hydraulics.spool_stroke_m / Trapezoid::optimal().height_ratio;
    let r = &file.hydraulics;
    let kq = r.orifice_coefficient();
    let a = r.piston_area_m2;
    let v = kq * r.effective_pressure_pa().sqrt() / a;
    let m = kq * kq * y0 * r.load_mass_kg / (a * a * a);
    let t = transfer_function::FirstOrder {
        gain_per_s: v / std::f64::consts::SQRT_2,
        time_constant_s: m / (3.0 * v),
    };
    let lib = hil_sim::identify::eq33(file);
    assert!((lib.gain_per_s / t.gain_per_s - 1.0).abs() < 1e-12);
    assert!((lib.time_constant_s / t.time_constant_s - 1.0).abs() < 1e-12);
    t
}

/// Checks K_v, T_v within `tolerance` and the points within 2 % of the true
/// rig's analysis; returns the relative errors of K_v and T_v.
fn check(name: &str, truth: &RigFile, id: &Identification, tolerance: f64) -> (f64, f64) {
    let (t, f) = (eq33(truth), eq33(&id.fit.rig));
    let ek = f.gain_per_s / t.gain_per_s - 1.0;
    let et = f.time_constant_s / t.time_constant_s - 1.0;
    eprintln!(
        "{name}: K_v {:.4} vs {:.4} ({ek:+.2e}), T_v {:.5} vs {:.5} ({et:+.2e}), rms {:.2e} m",
        f.gain_per_s, t.gain_per_s, f.time_constant_s, t.time_constant_s, id.fit.residual_rms_m
    );
    assert!(
        ek.abs() < tolerance && et.abs() < tolerance,
        "{name}: {ek} {et}"
    );
    let e = id.equivalent;
    assert!((e.kv_per_s.value / f.gain_per_s - 1.0).abs() < 1e-12);
    assert!((e.tv_s.value / f.time_constant_s - 1.0).abs() < 1e-12);
    // Eq. 49 at servod's default dither: the schedule's model.
    let schedule = |file: &RigFile| {
        schedule::compute(
            &file.hydraulics,
            &file.pilot,
            &ControlConfig::DEFAULT,
            None,
            &transfer_function::alpha_beta,
        )
    };
    let (ts, fs) = (schedule(truth), schedule(&id.fit.rig));
    let (eka, etb) = (fs.kv_per_s / ts.kv_per_s - 1.0, fs.tv_s / ts.tv_s - 1.0);
    eprintln!("  Eq. 49: K_v alpha {eka:+.2e}, T_v beta {etb:+.2e}");
    assert!(
        eka.abs() < tolerance && etb.abs() < tolerance,
        "{name}: Eq. 49 {eka} {etb}"
    );
    for p in &id.points {
        let omega = 2.0 * std::f64::consts::PI * p.measured.frequency_hz;
        let true_point = predicted_point(truth, omega, truth).unwrap();
        let eg = p.measured.gain_per_s / true_point.gain_per_s - 1.0;
        let ep = p.measured.phase_rad - true_point.phase_rad;
        eprintln!(
            "  {:.2} Hz: gain {:.3} vs {:.3} 1/s ({eg:+.2e}), phase {:.4} vs {:.4} rad",
            p.measured.frequency_hz,
            p.measured.gain_per_s,
            true_point.gain_per_s,
            p.measured.phase_rad,
            true_point.phase_rad
        );
        assert!(eg.abs() < 0.02, "{name}: gain {eg}");
        assert!(ep.abs() < 0.02, "{name}: phase {ep}");
        // Within three of the sigmas it reports (noise and sampling).
        let zg = (p.measured.gain_per_s - true_point.gain_per_s) / p.gain_sigma_per_s;
        let zp = (p.measured.phase_rad - true_point.phase_rad) / p.phase_sigma_rad;
        eprintln!(
            "    sigma {:.3e} 1/s, {:.2e} rad: z {zg:+.2}, {zp:+.2}",
            p.gain_sigma_per_s, p.phase_sigma_rad
        );
        assert!(zg.abs() < 3.0 && zp.abs() < 3.0, "{name}: z {zg} {zp}");
    }
    (ek, et)
}

#[test]
fn the_prior_itself_is_found_again() {
    let truth = RigFile::FIG11;
    let id = identify(&truth, FaultConfig::NONE, &RigFile::FIG11);
    check("fig11", &truth, &id, 0.01);
}

fn scaled(f: impl Fn(&mut RigFile)) -> RigFile {
    let mut file = RigFile::FIG11;
    f(&mut file);
    file.validate().unwrap();
    file
}

#[test]
fn rigs_unlike_the_prior_are_identified_within_5_percent() {
    let cases: [(&str, RigFile); 5] = [
        ("mass x2", scaled(|f| f.hydraulics.load_mass_kg *= 2.0)),
        ("friction x0.5", scaled(|f| f.hydraulics.friction_n *= 0.5)),
        (
            "orifice width x1.5",
            scaled(|f| f.hydraulics.orifice_width_m *= 1.5),
        ),
        (
            "supply x0.7",
            scaled(|f| f.hydraulics.supply_pressure_pa *= 0.7),
        ),
        (
            "mass x2, width x1.5, supply x0.7, friction x0.5",
            scaled(|f| {
                f.hydraulics.load_mass_kg *= 2.0;
                f.hydraulics.orifice_width_m *= 1.5;
                f.hydraulics.supply_pressure_pa *= 0.7;
                f.hydraulics.friction_n *= 0.5;
            }),
        ),
    ];
    for (name, truth) in &cases {
        let id = identify(truth, FaultConfig::NONE, &RigFile::FIG11);
        check(name, truth, &id, 0.05);
        // The prior's own prediction is far off: the test can fail.
        let prior_error = eq33(&RigFile::FIG11).time_constant_s / eq33(truth).time_constant_s - 1.0;
        let prior_gain = eq33(&RigFile::FIG11).gain_per_s / eq33(truth).gain_per_s - 1.0;
        assert!(prior_error.abs().max(prior_gain.abs()) > 0.05, "{name}");
    }
}

#[test]
fn with_sensor_noise_the_error_is_within_the_reported_uncertainty() {
    let truth = scaled(|f| {
        f.hydraulics.load_mass_kg *= 2.0;
        f.hydraulics.supply_pressure_pa *= 0.7;
    });
    let v_true = truth.hydraulics.tau_per_second();
    let c_true = hil_sim::identify::fit::mass_time_s_per_m(&truth);
    let mut largest: f64 = 0.0;
    for seed in [1, 2, 3] {
        let faults = FaultConfig {
            seed,
            position_noise_std_m: 5e-6,
            ..FaultConfig::NONE
        };
        let id = identify(&truth, faults, &RigFile::FIG11);
        let (v, c) = (id.fit.velocity_scale_per_s, id.fit.mass_time_s_per_m);
        let zv = (v.value - v_true) / v.sigma;
        let zc = (c.value - c_true) / c.sigma;
        eprintln!(
            "seed {seed}: V {:.3} +- {:.3} (true {v_true:.3}, z {zv:+.2}), c {:.4} +- {:.4} \
             (true {c_true:.4}, z {zc:+.2}), rms {:.2e} m",
            v.value, v.sigma, c.value, c.sigma, id.fit.residual_rms_m
        );
        // The noise is what the residuals show (5 µm on top of the sensor's).
        assert!((id.fit.residual_rms_m / 5.03e-6 - 1.0).abs() < 0.1);
        // Informative, and honest: within three reported sigmas.
        assert!(v.sigma / v.value < 0.01 && c.sigma / c.value < 0.01);
        assert!(zv.abs() < 3.0 && zc.abs() < 3.0, "seed {seed}: z {zv} {zc}");
        largest = largest.max(zv.abs()).max(zc.abs());
        check("noisy", &truth, &id, 0.05);
    }
    // The sigmas are not inflated far beyond the errors either.
    assert!(largest > 0.05, "largest |z| = {largest}");
}

/// The last valve_command the session put on the bus.
fn last_command(bus: &PairBus) -> ValveCommand {
    bus.pair()
        .messages_from(Sender::Tool)
        .into_iter()
        .rev()
        .find_map(|(_, m)| match m {
            Message::ValveCommand(c) => Some(c),
            _ => None,
        })
        .unwrap()
}

#[test]
fn a_test_that_leaves_the_position_limit_aborts_to_the_safe_state() {
    let prior = RigFile::FIG11;
    let mut s = settings();
    let plan = Plan::new(&prior, &s).unwrap();
    let widest = plan
        .tests
        .iter()
        .map(|t| t.predicted_excursion_m)
        .fold(0.0, f64::max);
    s.position_limit_m = 0.7 * widest;
    let plan = Plan::new(&prior, &s).unwrap();
    let truth = scaled(|f| f.hydraulics.orifice_width_m *= 3.0);
    let mut bus = PairBus::new(&truth, FaultConfig::NONE, s.period_s).unwrap();
    let err = run(&mut bus, Session::new(plan, &prior), |_| {}).unwrap_err();
    let RunError::Session(SessionError::PositionLimit { during, .. }) = &err else {
        panic!("{err}");
    };
    assert!(during.contains("m_omega = 0.7 (Fig. 12)"), "{err}");
    assert!(err.to_string().contains("safe state"), "{err}");
    let c = last_command(&bus);
    assert_eq!(
        (c.control_word, c.current_setpoint_a),
        (ControlWord::HOLD, 0.0)
    );

    // A plan that could not fit is refused before anything moves.
    s.position_limit_m = 0.3 * widest;
    let err = Plan::new(&prior, &s).unwrap_err();
    assert!(matches!(err, PlanError::Excursion { .. }), "{err}");
    assert!(err.to_string().contains("m_omega = 0.7 (Fig. 12)"), "{err}");
}

#[test]
fn a_silent_sensor_aborts_naming_the_test() {
    let prior = RigFile::FIG11;
    let s = settings();
    let faults = FaultConfig {
        silent_after_s: Some(0.6),
        silent_nodes: SilentNodes::Sensor,
        ..FaultConfig::NONE
    };
    let mut bus = PairBus::new(&prior, faults, s.period_s).unwrap();
    let plan = Plan::new(&prior, &s).unwrap();
    let err = run(&mut bus, Session::new(plan, &prior), |_| {}).unwrap_err();
    assert!(
        matches!(err, RunError::Session(SessionError::SensorSilent { .. })),
        "{err}"
    );
    assert!(err.to_string().contains("test `") || err.to_string().contains("hold"));
    let c = last_command(&bus);
    assert_eq!(
        (c.control_word, c.current_setpoint_a),
        (ControlWord::HOLD, 0.0)
    );
}

#[test]
fn a_fit_that_cannot_converge_says_so() {
    let prior = RigFile::FIG11;
    let truth = scaled(|f| f.hydraulics.load_mass_kg *= 2.0);
    let s = settings();
    let plan = Plan::new(&prior, &s).unwrap();
    let mut bus = PairBus::new(&truth, FaultConfig::NONE, s.period_s).unwrap();
    let records = run(&mut bus, Session::new(plan, &prior), |_| {}).unwrap();
    let one = FitSettings {
        max_iterations: 1,
        ..FitSettings::default()
    };
    let err = analyse(&prior, &records, s.period_s, &one, |_, _| {}).unwrap_err();
    assert!(
        matches!(
            err,
            AnalysisError::Fit(FitError::NotConverged { iterations: 1, .. })
        ),
        "{err}"
    );
}

#[test]
fn the_63_percent_time_grows_with_the_opening_and_tests_swing_about_mid() {
    let prior = RigFile::FIG11;
    let s = Settings {
        m_omegas: vec![1.0],
        step_openings: vec![0.2, 0.5, 1.0],
        mid_m: 0.004,
        ..Settings::default()
    };
    let plan = Plan::new(&prior, &s).unwrap();
    let mut bus = PairBus::new(&prior, FaultConfig::NONE, s.period_s).unwrap();
    let records = run(&mut bus, Session::new(plan, &prior), |_| {}).unwrap();
    // After the last test the hold brought the piston back to mid-stroke.
    let end = bus.pair().last_sample().unwrap().outputs.piston_position_m;
    assert!((end - s.mid_m).abs() < 2e-5, "ended at {end}");
    let id = fit_with_defaults(&prior, &records, s.period_s);
    let t63: Vec<f64> = id.steps.iter().map(|s| s.measured.t63_s).collect();
    assert_eq!(t63.len(), 3);
    assert!(t63[0] < t63[1] && t63[1] < t63[2], "{t63:?}");
    // Eq. 15: T = 0.527 c y; the pilot's lag adds a little at small y.
    for (st, opening) in id.steps.iter().zip([0.2, 0.5, 1.0]) {
        let eq15 =
            transfer_function::step(&prior.hydraulics, opening * prior.hydraulics.spool_stroke_m)
                .time_constant_s;
        let ratio = st.measured.t63_s / eq15;
        assert!(
            (0.95..1.15).contains(&ratio),
            "{opening}: {} vs {eq15}",
            st.measured.t63_s
        );
        eprintln!(
            "{opening}: t63 {} measured, {} fitted model, Eq. 15 {eq15}",
            st.measured.t63_s, st.fitted.t63_s
        );
        // Sampled at 1 ms with the sensor's 1 um steps: a few % at 1.6 ms.
        assert!((st.fitted.t63_s / st.measured.t63_s - 1.0).abs() < 0.05);
    }
    for r in &records {
        let lo = r.positions_m.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = r
            .positions_m
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let centre = 0.5 * (lo + hi);
        assert!(
            (centre - s.mid_m).abs() < 0.1 * (hi - lo) + 1e-5,
            "{}: {lo}..{hi} about {}",
            r.test.name(),
            s.mid_m
        );
    }
}

#[test]
fn a_known_static_load_makes_the_friction_identifiable() {
    // A load of 60 N against positive motion (lambda = 0.29 on Fig. 11),
    // known on the rig (a weight on a vertical cylinder): Eqs. 43-45.
    let prior = scaled(|f| f.hydraulics.static_load_n = 60.0);
    let truth = scaled(|f| {
        f.hydraulics.static_load_n = 60.0;
        f.hydraulics.friction_n *= 0.5;
        f.hydraulics.load_mass_kg *= 2.0;
    });
    let id = identify(&truth, FaultConfig::NONE, &prior);
    check("static load", &truth, &id, 0.05);
    let friction = id.fit.friction_n.expect("fitted with a static load");
    let delta = id.fit.effective_pressure_pa.unwrap();
    eprintln!(
        "friction {:.3} +- {:.3} N (true {:.3}, prior {:.3}), delta {:.4e} +- {:.2e} Pa (true {:.4e})",
        friction.value,
        friction.sigma,
        truth.hydraulics.friction_n,
        prior.hydraulics.friction_n,
        delta.value,
        delta.sigma,
        truth.hydraulics.effective_pressure_pa()
    );
    assert!((friction.value / truth.hydraulics.friction_n - 1.0).abs() < 0.05);
    assert!(
        (id.fit.rig.hydraulics.load_mass_kg / truth.hydraulics.load_mass_kg - 1.0).abs() < 0.05
    );
    assert!(
        (id.fit.rig.hydraulics.orifice_width_m / truth.hydraulics.orifice_width_m - 1.0).abs()
            < 0.05
    );
    // Steps both ways: the one against the load is the slower.
    let v: Vec<f64> = id
        .steps
        .iter()
        .map(|s| s.measured.steady_velocity_m_s)
        .collect();
    assert_eq!(v.len(), 4);
    assert!(v[0] > 0.0 && v[1] < 0.0 && v[0] < -v[1], "{v:?}");
    // Without the load the friction is not fitted.
    let plain = identify(&RigFile::FIG11, FaultConfig::NONE, &RigFile::FIG11);
    assert!(plain.fit.friction_n.is_none());
}

#[test]
fn dropped_feedback_frames_are_skipped_not_fatal() {
    let truth = scaled(|f| f.hydraulics.load_mass_kg *= 2.0);
    let faults = FaultConfig {
        seed: 7,
        drop_fraction: 0.02,
        ..FaultConfig::NONE
    };
    let s = settings();
    let plan = Plan::new(&RigFile::FIG11, &s).unwrap();
    let mut bus = PairBus::new(&truth, faults, s.period_s).unwrap();
    let records = run(&mut bus, Session::new(plan, &RigFile::FIG11), |_| {}).unwrap();
    let missing: usize = records
        .iter()
        .map(|r| r.positions_m.iter().filter(|x| x.is_nan()).count())
        .sum();
    assert!(missing > 5, "{missing} samples missing");
    let id = fit_with_defaults(&RigFile::FIG11, &records, s.period_s);
    check("2 % of frames dropped", &truth, &id, 0.05);
    let total: usize = records.iter().map(|r| r.positions_m.len()).sum();
    assert_eq!(id.fit.samples, total - missing);
}

#[test]
fn wall_clock_nodes_on_a_timed_bus_with_the_command_delay_modelled() {
    // As on a rig: the command acts when it arrives, about 0.6 ms after the
    // SYNC (the receive window, then its wire time).
    let truth = scaled(|f| f.hydraulics.load_mass_kg *= 2.0);
    let s = settings();
    let plan = Plan::new(&RigFile::FIG11, &s).unwrap();
    let mut bus = PairBus::wall_clock(&truth, FaultConfig::NONE, s.period_s, 0.6).unwrap();
    let records = run(&mut bus, Session::new(plan, &RigFile::FIG11), |_| {}).unwrap();
    let delays: Vec<f64> = records
        .iter()
        .flat_map(|r| r.command_delays_s.clone())
        .collect();
    let mean = delays.iter().sum::<f64>() / delays.len() as f64;
    eprintln!("command delay {:.1} us on average", mean * 1e6);
    assert!((5e-4..7e-4).contains(&mean), "{mean}");
    let id = fit_with_defaults(&RigFile::FIG11, &records, s.period_s);
    check("wall clock", &truth, &id, 0.05);
    // Ignoring the delay fits worse.
    let blind: Vec<_> = records
        .iter()
        .cloned()
        .map(|mut r| {
            r.command_delays_s.clear();
            r
        })
        .collect();
    let worse = fit_with_defaults(&RigFile::FIG11, &blind, s.period_s);
    eprintln!(
        "rms {:.2e} m with the delay, {:.2e} m without",
        id.fit.residual_rms_m, worse.fit.residual_rms_m
    );
    assert!(worse.fit.residual_rms_m > 3.0 * id.fit.residual_rms_m);
}
