//! The paper's experiment (Fig. 12) on the simulated rig: measured and
//! analytic gains agree within 1 % for fidelity `paper`, by either drive;
//! the current pulse train makes ramps of the time the slew limit predicts;
//! the `compressible` fidelity's difference is printed.

use firmware_model::plant::{Fidelity, PilotConfig};
use firmware_model::rig_file::RigFile;
use hil_sim::experiment::{measure_point, pulse_train_trace, Drive, ExperimentConfig};

const M_OMEGAS: [f64; 10] = [0.1, 0.2, 0.3, 0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0];

#[test]
fn paper_fidelity_reproduces_the_analytic_gain_within_1_percent() {
    for drive in [Drive::Override, Drive::Current] {
        let config = ExperimentConfig {
            drive,
            ..ExperimentConfig::default()
        };
        for m_omega in M_OMEGAS {
            let p = measure_point(&RigFile::FIG11, m_omega, &config).unwrap();
            eprintln!(
                "{drive:?} m Omega = {m_omega:>5}: measured {:.6}, analytic {:.6}, rel. diff \
                 {:+.2e}; phase {:.3} vs {:.3} deg",
                p.measured_gain,
                p.analytic_gain,
                p.relative_difference(),
                p.measured_phase_rad.to_degrees(),
                p.analytic_phase_rad.to_degrees()
            );
            assert!(p.relative_difference().abs() < 0.01, "{p:?}");
            // In fact far closer, and the phase agrees too.
            assert!(p.relative_difference().abs() < 1e-4, "{p:?}");
            assert!(
                (p.measured_phase_rad - p.analytic_phase_rad).abs() < 1e-3,
                "{p:?}"
            );
            // The excursion was centred and stayed within the stroke.
            assert!(p.max_excursion_m < p.piston_stroke_m, "{p:?}");
        }
    }
}

#[test]
fn compressible_fidelity_differs_at_high_m_omega() {
    let mut file = RigFile::FIG11;
    file.plant.fidelity = Fidelity::Compressible;
    let config = ExperimentConfig::default();
    let mut points = Vec::new();
    for m_omega in [0.1, 1.0, 3.0, 10.0, 20.0] {
        let p = measure_point(&file, m_omega, &config).unwrap();
        eprintln!(
            "compressible m Omega = {m_omega:>5} ({:.1} Hz): measured {:.5}, analytic {:.5}, \
             rel. diff {:+.3}; phase {:.1} vs {:.1} deg",
            p.frequency_hz,
            p.measured_gain,
            p.analytic_gain,
            p.relative_difference(),
            p.measured_phase_rad.to_degrees(),
            p.analytic_phase_rad.to_degrees()
        );
        points.push(p);
    }
    // Far below the oil-column resonance (~106 Hz) the stiff oil gives the
    // paper's gain, less the leakage; at and above it the gain falls and the
    // phase lags far more.
    assert!(points[0].relative_difference().abs() < 0.01);
    assert!(points[3].relative_difference() < -0.1);
    assert!(points[4].relative_difference() < -0.1);
    assert!(points[4].measured_phase_rad < points[4].analytic_phase_rad - 0.5);
}

#[test]
fn pulse_train_ramps_take_the_time_the_slew_limit_predicts() {
    let file = RigFile::FIG11;
    let y_m = file.hydraulics.spool_stroke_m;
    for m_omega in [0.3, 3.0, 20.0] {
        let (pulses, trace) = pulse_train_trace(&file, m_omega, 2, 4000).unwrap();
        // The slew limit of the pilot at the pressure the experiment set.
        let pilot = PilotConfig {
            supply_pressure_pa: pulses.pilot_supply_pressure_pa,
            ..file.pilot
        };
        let slew = pilot.slew_limit_m_s();
        assert!((slew / pulses.slew_limit_m_s - 1.0).abs() < 1e-12);
        // Crossing times of a level on a falling or rising side, by linear
        // interpolation (the sides are straight).
        let crossings = |level: f64| -> Vec<f64> {
            trace
                .windows(2)
                .filter_map(|w| {
                    let (t0, y0) = (w[0].time_s, w[0].spool_m);
                    let (t1, y1) = (w[1].time_s, w[1].spool_m);
                    ((y0 - level) * (y1 - level) < 0.0)
                        .then(|| t0 + (level - y0) / (y1 - y0) * (t1 - t0))
                })
                .collect()
        };
        let up = crossings(0.5 * y_m);
        let down = crossings(-0.5 * y_m);
        assert_eq!((up.len(), down.len()), (4, 4), "{m_omega}");
        // +y_m/2 falling (up[1]) to −y_m/2 falling (down[0]): y_m at the
        // slew limit; the whole reversal, −y_m to +y_m, twice that.
        let half_stroke_time = down[0] - up[1];
        let predicted = y_m / slew;
        eprintln!(
            "m Omega = {m_omega}: pilot pressure {:.4e} Pa, slew {:.4} m/s, reversal ramp \
             {:.6} ms (predicted 2 y_m / v = {:.6} ms), {:.2} deg of the period",
            pulses.pilot_supply_pressure_pa,
            slew,
            2.0 * half_stroke_time * 1e3,
            2.0 * predicted * 1e3,
            (2.0 * half_stroke_time * pulses.omega_rad_s).to_degrees()
        );
        assert!((half_stroke_time / predicted - 1.0).abs() < 1e-9);
        // That ramp is the optimal trapezoid's: 2 θ_s of the period.
        let ramp_angle = half_stroke_time * pulses.omega_rad_s;
        assert!((ramp_angle / pulses.ramp_angle_rad - 1.0).abs() < 1e-9);
        // And the spool rests on the stoppers in between.
        let at_stop = trace.iter().filter(|p| p.spool_m.abs() == y_m).count();
        assert!(at_stop > trace.len() / 4);
    }
}
