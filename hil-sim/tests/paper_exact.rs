//! With fidelity `paper`, the piston velocity the nodes simulate matches
//! firmware-model's exact solutions (`segment::Segment`,
//! `response::Propagator`) to 1e-10 relative (the plant's pieces are the
//! closed forms: measured 1e-14 to 5e-12), for step, ramp and trapezoidal
//! spool inputs: driven through the node (SYNCs and
//! valve_commands in process, the pilot making the spool motion) and
//! through the experiment path (the current pulse train of Sec. 6).

use std::time::Duration;

use firmware_model::analysis::normalize::Normalization;
use firmware_model::analysis::response::{Breakpoint, Propagator, Sampler};
use firmware_model::analysis::segment::{Line, Segment};
use firmware_model::analysis::trapezoid::Trapezoid;
use firmware_model::plant::SensorConfig;
use firmware_model::protocol::{ControlWord, SyncCounter};
use firmware_model::rig_file::RigFile;
use hil_sim::experiment::{period_breakpoints_rad, pulse_train_trace};
use hil_sim::fault_config::FaultConfig;
use hil_sim::node::{Clock, NodeConfig};
use hil_sim::pair::Pair;

const PERIOD: Duration = Duration::from_millis(1);

fn file_with_slew(slew_m_s: f64) -> RigFile {
    let mut f = RigFile::FIG11;
    f.sensors = SensorConfig::IDEAL;
    let ratio = slew_m_s / f.pilot.max_spool_speed_m_s;
    f.pilot.supply_pressure_pa = f.pilot.reference_pressure_pa * ratio * ratio;
    f
}

/// The Fig. 11 rig with its pilot slewing at `slew_m_s`, in the pair:
/// (spool stroke y_m, load ratio, rated current, normalization, pair).
fn slewing(slew_m_s: f64) -> (f64, f64, f64, Normalization, Pair) {
    let file = file_with_slew(slew_m_s);
    let rig = file.hydraulics;
    let n = Normalization::new(&rig, rig.spool_stroke_m);
    let h = harness(&file);
    (
        rig.spool_stroke_m,
        rig.load_ratio(),
        file.pilot.rated_current_a,
        n,
        h,
    )
}

fn harness(file: &RigFile) -> Pair {
    let config = NodeConfig {
        clock: Clock::Sync { period_s: 1e-3 },
        ..NodeConfig::default()
    };
    Pair::open_loop_rig(config, file, FaultConfig::NONE).unwrap()
}

/// Relative error, with samples where |η| < `eta_floor` left out (where the
/// valve closes the exact q goes to 0 and a relative error means nothing).
struct Worst {
    rel: f64,
    compared: usize,
}

impl Worst {
    fn new() -> Self {
        Worst {
            rel: 0.0,
            compared: 0,
        }
    }
    fn add(&mut self, simulated: f64, exact: f64) {
        assert!(exact != 0.0, "exact velocity 0: pick another sample");
        self.rel = self.rel.max((simulated - exact).abs() / exact.abs());
        self.compared += 1;
    }
}

#[test]
fn step_through_the_node_matches_segment() {
    let (y_m, load_ratio, rated, n, mut h) = slewing(1.2);
    // The command goes first (it applies from t = 0), then the spool is put
    // at the stopper: a true step, which the pilot then holds.
    h.inject_command(SyncCounter::FIRST, ControlWord::ACTIVE, 2.0 * rated);
    h.nodes.plant_mut().set_spool_m(y_m);
    let cycles = 40;
    for _ in 0..cycles {
        h.open_loop_cycle(Some((ControlWord::ACTIVE, 2.0 * rated)), PERIOD);
    }
    let tau_end = n.tau_from_time(cycles as f64 * 1e-3);
    let line = Line {
        eta0: 1.0,
        nu: 0.0,
        duration: tau_end,
    };
    let exact = Segment::solve(n.m(), load_ratio, line, 0.0).unwrap();
    let mut worst = Worst::new();
    for s in &h.samples {
        assert_eq!(s.outputs.spool_m, y_m);
        let q = exact.q(n.tau_from_time(s.time_s));
        worst.add(s.outputs.piston_velocity_m_s, n.velocity_from_q(q));
    }
    eprintln!(
        "step through the node: {} SYNCs, max rel. velocity error {:.3e}",
        worst.compared, worst.rel
    );
    assert_eq!(worst.compared, cycles);
    assert!(worst.rel <= 1e-10, "{}", worst.rel);
}

#[test]
fn ramp_through_the_node_matches_propagator() {
    // The pilot slews the full stroke in 20 ms: a ramp from rest (Eq. 16),
    // then a plateau (Eqs. 8-9).
    let t_ramp_s = 0.020;
    let (y_m, load_ratio, rated, n, mut h) =
        slewing(RigFile::FIG11.hydraulics.spool_stroke_m / t_ramp_s);
    h.inject_command(SyncCounter::FIRST, ControlWord::ACTIVE, 2.0 * rated);
    let cycles = 60;
    for _ in 0..cycles {
        h.open_loop_cycle(Some((ControlWord::ACTIVE, 2.0 * rated)), PERIOD);
    }
    let breakpoints = [
        Breakpoint { tau: 0.0, eta: 0.0 },
        Breakpoint {
            tau: n.tau_from_time(t_ramp_s),
            eta: 1.0,
        },
        Breakpoint {
            tau: n.tau_from_time((cycles + 1) as f64 * 1e-3),
            eta: 1.0,
        },
    ];
    let mut exact = Sampler::new(Propagator::new(&breakpoints, n.m(), load_ratio, 0.0).unwrap());
    let (mut ramp, mut plateau) = (Worst::new(), Worst::new());
    for s in &h.samples {
        let (q, _) = exact.sample(n.tau_from_time(s.time_s)).unwrap().unwrap();
        let worst = if s.time_s <= t_ramp_s + 1e-12 {
            let expected_spool = y_m * s.time_s / t_ramp_s;
            assert!((s.outputs.spool_m - expected_spool).abs() < 1e-12 * y_m.max(1.0));
            &mut ramp
        } else {
            &mut plateau
        };
        worst.add(s.outputs.piston_velocity_m_s, n.velocity_from_q(q));
    }
    eprintln!(
        "ramp through the node: max rel. velocity error on the ramp {:.3e} ({} SYNCs), \
         plateau {:.3e} ({} SYNCs)",
        ramp.rel, ramp.compared, plateau.rel, plateau.compared
    );
    assert_eq!(ramp.compared + plateau.compared, cycles);
    assert!(ramp.rel <= 1e-10 && plateau.rel <= 1e-10);
}

#[test]
fn trapezoid_through_the_node_matches_propagator() {
    // ±2 × rated current reversing every 15 ms, the pilot slewing the
    // stroke in 5 ms: a trapezoid through zero, both directions.
    let t_side_s = 0.005;
    let (y_m, load_ratio, rated, n, mut h) =
        slewing(RigFile::FIG11.hydraulics.spool_stroke_m / t_side_s);
    let current = |k: usize| if (k / 15).is_multiple_of(2) { 2.0 } else { -2.0 } * rated;
    h.inject_command(SyncCounter::FIRST, ControlWord::ACTIVE, current(0));
    let cycles = 75;
    for k in 0..cycles {
        // The command after SYNC k+1 holds over (k+1, k+2] ms.
        h.open_loop_cycle(Some((ControlWord::ACTIVE, current(k + 1))), PERIOD);
    }
    // Spool: 0 → y_m in 5 ms, held to 15 ms, → −y_m by 25 ms, held to 30,
    // → y_m by 40, held to 45, → −y_m by 55, held to 60, → y_m by 70, ….
    let ms = |t: f64| n.tau_from_time(t * 1e-3);
    let mut breakpoints = vec![Breakpoint { tau: 0.0, eta: 0.0 }];
    let mut t = 5.0;
    let mut eta = 1.0;
    breakpoints.push(Breakpoint { tau: ms(t), eta });
    while t < cycles as f64 {
        let switch = ((t / 15.0).floor() + 1.0) * 15.0;
        breakpoints.push(Breakpoint {
            tau: ms(switch),
            eta,
        });
        // The zero crossing as a breakpoint of its own: Propagator's own
        // split there can leave η₀ = −7e-16 and reject the next piece.
        breakpoints.push(Breakpoint {
            tau: ms(switch + 5.0),
            eta: 0.0,
        });
        eta = -eta;
        t = switch + 10.0;
        breakpoints.push(Breakpoint { tau: ms(t), eta });
    }
    let mut exact = Sampler::new(Propagator::new(&breakpoints, n.m(), load_ratio, 0.0).unwrap());
    let mut worst = Worst::new();
    let mut skipped = 0;
    for s in &h.samples {
        let (q, _) = exact
            .sample(n.tau_from_time(s.time_s))
            .unwrap()
            .unwrap_or_else(|e| panic!("at {} s: {e}; {breakpoints:?}", s.time_s));
        if (s.outputs.spool_m / y_m).abs() < 0.01 {
            skipped += 1;
            continue;
        }
        worst.add(s.outputs.piston_velocity_m_s, n.velocity_from_q(q));
    }
    eprintln!(
        "trapezoid through the node: max rel. velocity error {:.3e} over {} SYNCs \
         ({skipped} at |eta| < 0.01 left out)",
        worst.rel, worst.compared
    );
    assert!(worst.compared >= 70);
    assert!(worst.rel <= 1e-10, "{}", worst.rel);
}

#[test]
fn pulse_train_of_the_experiment_matches_propagator() {
    // The experiment's physical drive at mΩ = 1 and mΩ = 10: the current
    // pulse train through the pilot gives the optimal trapezoid, and the
    // piston follows the exact solution over two periods.
    let mut file = RigFile::FIG11;
    file.sensors = SensorConfig::IDEAL;
    let rig = file.hydraulics;
    let trapezoid = Trapezoid::optimal();
    let y0 = rig.spool_stroke_m / trapezoid.height_ratio;
    let n = Normalization::new(&rig, y0);
    for m_omega in [1.0, 10.0] {
        let periods = 2;
        let (pulses, trace) = pulse_train_trace(&file, m_omega, periods, 600).unwrap();
        let omega = pulses.omega_rad_s;
        let theta_to_tau = |theta: f64| n.tau_from_time(theta / omega);
        let mut breakpoints = Vec::new();
        for p in 0..periods {
            let base = f64::from(p) * std::f64::consts::TAU;
            for (i, &theta) in period_breakpoints_rad(trapezoid.ramp_angle_rad)
                .iter()
                .enumerate()
            {
                if p > 0 && i == 0 {
                    continue;
                }
                breakpoints.push(Breakpoint {
                    tau: theta_to_tau(base + theta),
                    eta: trapezoid.value(theta),
                });
            }
        }
        // Past the end, so that the last sample lies inside.
        let end = f64::from(periods) * std::f64::consts::TAU + trapezoid.ramp_angle_rad;
        breakpoints.push(Breakpoint {
            tau: theta_to_tau(end),
            eta: trapezoid.height_ratio,
        });
        let mut exact =
            Sampler::new(Propagator::new(&breakpoints, n.m(), rig.load_ratio(), 0.0).unwrap());
        let mut worst = Worst::new();
        let mut worst_spool: f64 = 0.0;
        for point in &trace {
            let (t, spool, v) = (point.time_s, point.spool_m, point.piston_velocity_m_s);
            let theta = t * omega;
            let eta = trapezoid.value(theta);
            worst_spool = worst_spool.max((spool - y0 * eta).abs() / rig.spool_stroke_m);
            let (q, _) = exact.sample(n.tau_from_time(t)).unwrap().unwrap();
            if eta.abs() < 0.01 || t == 0.0 {
                continue;
            }
            worst.add(v, n.velocity_from_q(q));
        }
        eprintln!(
            "pulse train at m Omega = {m_omega}: spool within {worst_spool:.1e} of the \
             trapezoid (per stroke), max rel. velocity error {:.3e} over {} samples",
            worst.rel, worst.compared
        );
        assert!(worst_spool < 1e-9, "{worst_spool}");
        assert!(worst.rel <= 1e-10, "{}", worst.rel);
    }
}
