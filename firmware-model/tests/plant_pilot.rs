//! The torque motor + pilot stage through the whole plant: rectangular
//! current pulses give the trapezoidal spool motion of Sec. 6 / Figs. 4, 6
//! with the ramp time the slew limit predicts; the slew limit scales with
//! √(pilot supply pressure); disabling centres the spool; and the piston
//! then follows the exact solutions composed over the trapezoid.

use core::f64::consts::SQRT_2;

use firmware_model::analysis::normalize::Normalization;
use firmware_model::plant::{Fidelity, Hydraulics, Inputs, PilotStage, Plant, SensorConfig};
use firmware_model::rig::Rig;
use firmware_model::rig_file::RigFile;

fn plant_with(pilot_pressure_pa: Option<f64>) -> Plant {
    let mut file = RigFile::FIG11;
    file.sensors = SensorConfig::IDEAL;
    if let Some(p) = pilot_pressure_pa {
        file.pilot.supply_pressure_pa = p;
    }
    Plant::try_from(&file).unwrap()
}

/// Drives `current(t)` in 1 µs steps for `n` µs and returns the spool trace
/// (one sample per µs, after each step).
fn spool_trace(plant: &mut Plant, n: usize, current: impl Fn(usize) -> (f64, bool)) -> Vec<f64> {
    (0..n)
        .map(|k| {
            let (i, enabled) = current(k);
            let inputs = Inputs {
                current_a: i,
                enabled,
                spool_override_m: None,
            };
            plant.step(1.0e-6, &inputs).spool_m
        })
        .collect()
}

/// Times (µs, fractional, by linear interpolation) at which the trace
/// first reaches `level` at or after sample `start`.
fn crossing_us(trace: &[f64], start: usize, level: f64) -> f64 {
    let mut prev = if start == 0 { 0.0 } else { trace[start - 1] };
    for (k, &y) in trace.iter().enumerate().skip(start) {
        // Within 1e-15 m: the slewing spool sums 1.2 µm steps in floating
        // point and may stop a rounding error short until the next step.
        let reached = if level > 0.0 {
            y >= level - 1e-15
        } else {
            y <= level + 1e-15
        };
        if reached {
            // Sample k is the state at (k+1) µs.
            let frac = (level - prev) / (y - prev);
            return k as f64 + frac;
        }
        prev = y;
    }
    panic!("never reached {level}");
}

#[test]
fn pulse_train_gives_trapezoid_with_predicted_ramp_time() {
    let rig = Rig::FIG11;
    let stroke = rig.spool_stroke_m;
    let mut plant = plant_with(None);
    let v_max = plant.pilot().slew_limit_m_s();
    let rated = RigFile::FIG11.pilot.rated_current_a;
    // ±2x rated current, 4 ms period (250 Hz), starting positive.
    let period = 4000;
    let amplitude = 2.0 * rated;
    let current = |k: usize| {
        let i = if (k % period) < period / 2 {
            amplitude
        } else {
            -amplitude
        };
        (i, true)
    };
    let trace = spool_trace(&mut plant, 3 * period, current);
    // From centre: stroke / v_max = 0.5 ms; each reversal 2 stroke / v_max.
    let first = crossing_us(&trace, 0, stroke);
    let predicted_first = stroke / v_max * 1e6;
    assert!(
        (first - predicted_first).abs() < 1e-6,
        "{first} vs {predicted_first}"
    );
    for edge in 1..6 {
        let start = edge * period / 2;
        let level = if edge % 2 == 1 { -stroke } else { stroke };
        let t = crossing_us(&trace, start, level) - start as f64;
        let predicted = 2.0 * stroke / v_max * 1e6;
        assert!(
            (t - predicted).abs() < 1e-6,
            "edge {edge}: {t} vs {predicted}"
        );
        // The side of the trapezoid is straight: constant slope ± v_max.
        let s = start + 100;
        let slope = (trace[s + 1] - trace[s]) / 1e-6;
        assert!((slope.abs() / v_max - 1.0).abs() < 1e-9, "{slope}");
        // ... and flat at the stopper until the next edge.
        let plateau = &trace[start + t as usize + 2..start + period / 2];
        assert!(plateau.iter().all(|&y| y == level), "edge {edge}");
    }
    eprintln!(
        "pulse train: ramp centre->stopper {first:.6} us (predicted {predicted_first:.6}), \
         reversal {:.6} us (predicted {:.6})",
        crossing_us(&trace, period / 2, -stroke) - (period / 2) as f64,
        2.0 * stroke / v_max * 1e6
    );
}

#[test]
fn slew_limit_scales_with_root_of_pilot_pressure() {
    let stroke = Rig::FIG11.spool_stroke_m;
    let reference = RigFile::FIG11.pilot.reference_pressure_pa;
    let rated = RigFile::FIG11.pilot.rated_current_a;
    let mut ramp_us = Vec::new();
    for factor in [0.25, 1.0, 4.0] {
        let mut plant = plant_with(Some(factor * reference));
        // 4x rated so the slow pilot too stays slew-limited to the stopper.
        let trace = spool_trace(&mut plant, 3000, |_| (4.0 * rated, true));
        ramp_us.push(crossing_us(&trace, 0, stroke));
    }
    // 0.5 ms at the reference pressure, ×2 at a quarter, ×½ at four times.
    assert!((ramp_us[1] - 500.0).abs() < 1e-6, "{ramp_us:?}");
    assert!((ramp_us[0] - 1000.0).abs() < 1e-6, "{ramp_us:?}");
    assert!((ramp_us[2] - 250.0).abs() < 1e-6, "{ramp_us:?}");
}

#[test]
fn small_current_is_a_first_order_lag_with_the_rated_gain() {
    let mut plant = plant_with(None);
    let config = RigFile::FIG11.pilot;
    let current = 0.3 * config.rated_current_a;
    let target = plant.pilot().gain_m_per_a() * current;
    assert!((target - 0.3 * Rig::FIG11.spool_stroke_m).abs() < 1e-15);
    let trace = spool_trace(&mut plant, 3000, |_| (current, true));
    for (k, y) in trace.iter().enumerate() {
        let t = (k + 1) as f64 * 1e-6;
        let exact = target * (1.0 - (-t / config.time_constant_s).exp());
        assert!((y - exact).abs() < 1e-15, "{k}: {y} vs {exact}");
    }
}

#[test]
fn disabling_returns_the_spool_to_centre_and_stops_the_piston() {
    let mut plant = plant_with(None);
    let rated = RigFile::FIG11.pilot.rated_current_a;
    let on = plant.step(10.0e-3, &Inputs::current(2.0 * rated));
    assert_eq!(on.spool_m, Rig::FIG11.spool_stroke_m);
    assert!(on.piston_velocity_m_s > 0.1);
    // The current is still there but the control word says disabled.
    let off = Inputs {
        current_a: 2.0 * rated,
        enabled: false,
        spool_override_m: None,
    };
    let out = plant.step(10.0e-3, &off);
    assert!(out.spool_m.abs() < 1e-12, "{}", out.spool_m);
    assert!(
        out.piston_velocity_m_s.abs() < 1e-9,
        "{}",
        out.piston_velocity_m_s
    );
    let held = plant.step(10.0e-3, &Inputs::DISABLED);
    assert!((held.piston_position_m - out.piston_position_m).abs() < 1e-9);
}

#[test]
fn piston_follows_exact_solution_under_current_pulse() {
    // A 2x rated pulse from rest: the spool ramps at v_max to the stopper
    // (Eq. 16 from rest), then holds (Eqs. 8-9 from q_B).
    let rig = Rig::FIG11;
    let stroke = rig.spool_stroke_m;
    let mut plant = plant_with(None);
    let v_max = plant.pilot().slew_limit_m_s();
    let t_ramp = stroke / v_max;
    let n = Normalization::new(&rig, stroke);
    let m = n.m();
    let nu = n.nu_from_spool_speed(v_max);
    let phi = (1.0 + 8.0 / (m * nu * m * nu)).sqrt();
    let ramp_q = |tau: f64| nu * tau * (m * nu / 4.0) * (phi - 1.0);
    let q_b = ramp_q(n.tau_from_time(t_ramp));
    let c2 = m / SQRT_2 * (SQRT_2 * q_b).atanh();
    let rated = RigFile::FIG11.pilot.rated_current_a;
    let mut worst: f64 = 0.0;
    let dt = 2.5e-5; // t_ramp is 20 of these: the kink falls on a sample
    for k in 1..=400 {
        let out = plant.step(dt, &Inputs::current(2.0 * rated));
        let t = k as f64 * dt;
        let q = if t <= t_ramp + 1e-12 {
            ramp_q(n.tau_from_time(t))
        } else {
            let tau = n.tau_from_time(t - t_ramp);
            (SQRT_2 * (tau + c2) / m).tanh() / SQRT_2
        };
        let exact = n.velocity_from_q(q);
        worst = worst.max((out.piston_velocity_m_s - exact).abs() / exact);
    }
    eprintln!("current pulse -> trapezoid -> piston: max rel. velocity error {worst:.3e}");
    assert!(worst < 1e-4, "{worst}");
}

/// Runs `current(k)` (A, held over 1 ms cycle k) for `cycles` cycles through
/// the plant, and through a pilot and hydraulics of the same rig that take
/// every piece of the pilot's path one by one (what the plant did before it
/// handed over straight runs as one line). Returns the largest relative
/// differences of (position, velocity) against the scales given, and the
/// largest |position|.
fn against_piece_by_piece(
    fidelity: Fidelity,
    cycles: usize,
    current: impl Fn(usize) -> f64,
) -> (f64, f64, f64) {
    let mut file = RigFile::FIG11;
    file.sensors = SensorConfig::IDEAL;
    file.plant.fidelity = fidelity;
    let mut plant = Plant::try_from(&file).unwrap();
    let mut pilot = PilotStage::new(&file.hydraulics, &file.pilot);
    let mut hydraulics = Hydraulics::new(&file.hydraulics, &file.plant);
    let h = file.plant.internal_step_s;
    let steps = (1.0e-3 / h).round() as usize;
    let (mut dx, mut dv, mut x_max): (f64, f64, f64) = (0.0, 0.0, 0.0);
    for k in 0..cycles {
        let i = current(k);
        let out = plant.step(1.0e-3, &Inputs::current(i));
        for _ in 0..steps {
            for (duration, y0, y1, _) in pilot.advance(1.0e-3 / steps as f64, i, true).pieces() {
                hydraulics.step(duration, y0, y1);
            }
        }
        let s = hydraulics.state();
        assert_eq!(out.spool_m, pilot.spool_m(), "cycle {k}");
        dx = dx.max((out.piston_position_m - s.piston_position_m).abs());
        dv = dv.max((out.piston_velocity_m_s - s.piston_velocity_m_s).abs());
        x_max = x_max.max(s.piston_position_m.abs());
    }
    (dx, dv, x_max)
}

#[test]
fn straight_runs_as_one_line_give_the_piece_by_piece_trajectory() {
    let rated = RigFile::FIG11.pilot.rated_current_a;
    let stroke = RigFile::FIG11.plant.piston_stroke_m;
    // ±1.5 × rated at 20 Hz (slewing, resting on the stoppers, the
    // exponential approach), a square wave of ±2 × rated reversing every
    // 3 ms, and a constant 2 × rated that drives the piston into its end
    // stop (where the runs must be cut back to the steps).
    let sine = |k: usize| 1.5 * rated * (core::f64::consts::TAU * 20.0e-3 * k as f64).sin();
    let square = |k: usize| if (k / 3) % 2 == 0 { 2.0 } else { -2.0 } * rated;
    let constant = |_: usize| 2.0 * rated;
    for (name, cycles, drive) in [
        ("sine", 200, &sine as &dyn Fn(usize) -> f64),
        ("square", 60, &square),
        ("into the stop", 400, &constant),
    ] {
        let (dx, dv, x_max) = against_piece_by_piece(Fidelity::Paper, cycles, drive);
        eprintln!(
            "paper, {name}: |dx| <= {dx:.2e} m, |dv| <= {dv:.2e} m/s (|x| up to {x_max:.3e} m)"
        );
        // Round-off of the exact pieces: 1e-12 of the stroke and of the
        // speed scale (0.1 m/s).
        assert!(dx <= 1e-12 * stroke && dv <= 1e-13, "{name}: {dx:e} {dv:e}");
        if name == "into the stop" {
            assert_eq!(x_max, stroke, "the piston should reach its end stop");
        }
        // The compressible model takes every piece as it did: bit for bit.
        let (dx, dv, _) = against_piece_by_piece(Fidelity::Compressible, cycles, drive);
        assert!(dx == 0.0 && dv == 0.0, "compressible {name}: {dx:e} {dv:e}");
    }
}
