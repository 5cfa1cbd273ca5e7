//! `servod tune dither`'s predictions against the closed loop in a Pair.

mod common_loop;

use common_loop::{closed_loop, measured_step, schedule_for};
use firmware_model::analysis::transfer_function::alpha_beta;
use firmware_model::control::config::{ControlConfig, DitherConfig};
use firmware_model::control::cycle::Controller;
use firmware_model::control::cycle::ReferenceSource;
use firmware_model::control::dither_tuning::{self, Request};
use firmware_model::control::reference::Reference;
use firmware_model::control::supervisor::State;
use firmware_model::protocol::NodeIds;
use firmware_model::rig_file::RigFile;
use hil_sim::fault_config::FaultConfig;
use hil_sim::faults::FaultLayer;
use hil_sim::node::{Node, NodeConfig};
use hil_sim::pair::{BusTiming, Pair, PairConfig};
use std::time::Duration;

/// The true piston position at simulated time `t` (≥ pair.now, before the
/// next event): a copy of the nodes stepped there, the pair untouched.
fn position_at(pair: &Pair, t: Duration) -> f64 {
    let mut probe = pair.nodes.clone();
    let _ = probe.on_tick(t);
    let inputs = probe.state().valve.inputs();
    probe.plant_mut().step(0.0, &inputs).piston_position_m
}

/// Holds at 0 with `config`'s dither, lets `settle_s` of active time pass,
/// then measures the ripple amplitude of the true piston position, sampled
/// every 5 µs: half its peak-to-peak within each of `periods` dither
/// periods, averaged (the slow wander that the sensor's quantization and
/// noise cause through the loop is not the dither's ripple).
fn measured_ripple_m(rig: &RigFile, config: ControlConfig, settle_s: f64, periods: u32) -> f64 {
    ripple_on(rig, config, settle_s, periods, BusTiming::DEFAULT)
}

/// [`measured_ripple_m`] on the bus `bus`.
fn ripple_on(
    rig: &RigFile,
    config: ControlConfig,
    settle_s: f64,
    periods: u32,
    bus: BusTiming,
) -> f64 {
    let schedule = schedule_for(rig, &config, &alpha_beta);
    let mut pair = if bus == BusTiming::DEFAULT {
        closed_loop(
            rig,
            config,
            schedule,
            ReferenceSource::Program(Reference::HOLD),
        )
    } else {
        // common_loop's pair on another bus; on an FD bus in servod's FD
        // mode (valve_command_fd, valve_feedback_fd).
        let fd = matches!(bus, BusTiming::Fd { .. });
        let nodes = NodeIds::DEFAULT;
        let source = ReferenceSource::Program(Reference::HOLD);
        let controller = Controller::new(nodes, config, schedule, source).with_fd(fd);
        let node_config = NodeConfig {
            fd,
            ..NodeConfig::default()
        };
        let node = Node::new(node_config, rig, Duration::ZERO).expect("valid rig");
        let faults = FaultLayer::new(FaultConfig::NONE, nodes);
        let pair_config = PairConfig {
            bus,
            ..PairConfig::default()
        };
        Pair::new(controller, node, faults, pair_config)
    };
    pair.keep = false;
    let mut active = 0u64;
    while (active as f64) < settle_s * config.loop_hz {
        let c = pair.run_cycle().expect("the controller cycles");
        if c.output.state == State::Active {
            active += 1;
        } else {
            assert!(
                pair.now.as_secs_f64() < 1.0,
                "never active: {:?}, fault {:?}",
                c.output.state,
                pair.controller().fault()
            );
        }
    }
    // Peak-to-peak within each dither period, averaged: the oscillation
    // at the dither's frequency, not the slow wander of the held position.
    let period = Duration::from_secs_f64(1.0 / config.dither.frequency_hz);
    let dt = Duration::from_micros(5);
    let mut sum = 0.0;
    for _ in 0..periods {
        let end = pair.now + period;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let mut t = pair.now;
        while t < end {
            pair.drive_until(t);
            let x = position_at(&pair, t);
            lo = lo.min(x);
            hi = hi.max(x);
            t += dt;
        }
        pair.drive_until(end);
        sum += hi - lo;
    }
    0.5 * sum / f64::from(periods)
}

fn step_t63(rig: &RigFile, config: ControlConfig, step_m: f64) -> (f64, f64) {
    let schedule = schedule_for(rig, &config, &alpha_beta);
    let (m, p) = measured_step(rig, config, schedule, step_m, 0.5);
    (m.t63_s().unwrap_or(f64::NAN), p.t63_s().unwrap_or(f64::NAN))
}

/// `servod tune dither`'s choice for `rig` at `loop_hz` with a ripple
/// bound of 10 µm.
fn choose(rig: &RigFile, loop_hz: f64) -> dither_tuning::Candidate {
    let mut control = ControlConfig::DEFAULT;
    control.loop_hz = loop_hz;
    let request = Request::new(rig.hydraulics, rig.pilot, control, 10e-6, 0.0);
    let candidates: Vec<_> = dither_tuning::frequencies(loop_hz)
        .flat_map(|(_, frequency_hz)| {
            dither_tuning::default_amplitudes_a(&rig.pilot).map(move |amplitude_a| DitherConfig {
                amplitude_a,
                frequency_hz,
            })
        })
        .map(|d| dither_tuning::evaluate(&request, d, &alpha_beta))
        .collect();
    candidates[dither_tuning::select(&candidates).expect("a dither passes")]
}

/// The check: the chosen dither's closed-loop ripple on the
/// default rig at 1 kHz, holding after 0.4 s, measured on the true piston
/// position every 5 µs (peak-to-peak within each of 8 dither periods,
/// averaged), within 20 % of the prediction. And the step response with it as the schedule predicts.
#[test]
fn the_chosen_dither_ripples_as_predicted_at_1_khz() {
    let rig = RigFile::FIG11;
    let chosen = choose(&rig, 1000.0);
    let mut config = ControlConfig::DEFAULT;
    config.dither = chosen.dither;
    let measured = measured_ripple_m(&rig, config, 0.4, 8);
    let (t63_measured, t63_model) = step_t63(&rig, config, 0.001);
    println!(
        "chosen {} mA at {} Hz, mΩ {:.3}: ripple predicted {:.3} µm, measured {:.3} µm ({:+.1} %); \
         1 mm step t63 measured {:.2} ms, model {:.2} ms",
        chosen.dither.amplitude_a * 1e3,
        chosen.dither.frequency_hz,
        chosen.model.m_omega,
        chosen.ripple_m * 1e6,
        measured * 1e6,
        (measured / chosen.ripple_m - 1.0) * 100.0,
        t63_measured * 1e3,
        t63_model * 1e3,
    );
    assert!(
        (measured / chosen.ripple_m - 1.0).abs() <= 0.2,
        "ripple measured {measured} m, predicted {} m",
        chosen.ripple_m
    );
    assert!((t63_measured / t63_model - 1.0).abs() <= 0.1);
}

/// Every candidate that the thresholds let through (mΩ ≥ 3, K/ω ≤ 0.25)
/// among 0.75 … 4 mA at 500 and 250 Hz, not only the chosen one, ripples
/// within 20 % of its prediction in the closed loop at 1 kHz.
#[test]
fn every_candidate_the_thresholds_pass_ripples_as_predicted() {
    let rig = RigFile::FIG11;
    let request = Request::new(rig.hydraulics, rig.pilot, ControlConfig::DEFAULT, 1.0, 0.0);
    let mut checked = 0;
    for frequency_hz in [500.0, 250.0] {
        for amplitude_a in [0.75e-3, 1.5e-3, 3e-3, 4e-3] {
            let dither = DitherConfig {
                amplitude_a,
                frequency_hz,
            };
            let c = dither_tuning::evaluate(&request, dither, &alpha_beta);
            if c.verdict != dither_tuning::Verdict::Pass {
                continue;
            }
            let mut config = ControlConfig::DEFAULT;
            config.dither = dither;
            let measured = measured_ripple_m(&rig, config, 0.4, 8);
            println!(
                "{} mA at {frequency_hz} Hz, mΩ {:.3}: predicted {:.3} µm, measured {:.3} µm ({:+.1} %)",
                amplitude_a * 1e3,
                c.model.m_omega,
                c.ripple_m * 1e6,
                measured * 1e6,
                (measured / c.ripple_m - 1.0) * 100.0
            );
            assert!(
                (measured / c.ripple_m - 1.0).abs() <= 0.2,
                "{amplitude_a} A at {frequency_hz} Hz: measured {measured} m, predicted {} m",
                c.ripple_m
            );
            checked += 1;
        }
    }
    assert_eq!(
        checked, 7,
        "0.75 mA at 250 Hz is below mΩ = 3, the rest pass"
    );
}

/// At 2 kHz servod needs CAN FD (classic CAN carries at most 1044 Hz at
/// 1 Mbit/s): servod's FD mode on a Pair bus at 1 Mbit/s arbitration and
/// 5 Mbit/s data. The choice at 2 kHz ripples within 20 % of its
/// prediction.
#[test]
fn the_chosen_dither_ripples_as_predicted_at_2_khz_on_can_fd() {
    let rig = RigFile::FIG11;
    let chosen = choose(&rig, 2000.0);
    let mut config = ControlConfig::DEFAULT;
    config.loop_hz = 2000.0;
    config.dither = chosen.dither;
    config
        .validate()
        .expect("2 kHz with the chosen dither is valid");
    let measured = ripple_on(&rig, config, 0.4, 16, BusTiming::FD_1M_5M);
    println!(
        "2 kHz, CAN FD 1/5 Mbit/s: chosen {} mA at {} Hz, mΩ {:.3}: ripple predicted {:.3} µm, measured {:.3} µm ({:+.1} %)",
        chosen.dither.amplitude_a * 1e3,
        chosen.dither.frequency_hz,
        chosen.model.m_omega,
        chosen.ripple_m * 1e6,
        measured * 1e6,
        (measured / chosen.ripple_m - 1.0) * 100.0
    );
    assert!(
        (measured / chosen.ripple_m - 1.0).abs() <= 0.2,
        "ripple measured {measured} m, predicted {} m",
        chosen.ripple_m
    );
}

/// The sweep behind `MIN_M_OMEGA` and `MAX_LOOP_GAIN_PER_DITHER_RAD`
/// (docs/analysis-dither.md): `LOOP_HZ`, `AMPS` (mA) and `NS` (cycles per
/// half period) choose the grid.
#[test]
#[ignore = "a sweep that prints figures"]
fn explore() {
    let rig = RigFile::FIG11;
    let loop_hz: f64 = std::env::var("LOOP_HZ")
        .map(|s| s.parse().unwrap())
        .unwrap_or(1000.0);
    let mut control = ControlConfig::DEFAULT;
    control.loop_hz = loop_hz;
    let mut request = Request::new(rig.hydraulics, rig.pilot, control, 1.0, 0.0);
    request.min_m_omega = 0.0;
    let amps: Vec<f64> = std::env::var("AMPS")
        .map(|s| {
            s.split(',')
                .map(|x| x.parse::<f64>().unwrap() * 1e-3)
                .collect()
        })
        .unwrap_or(vec![0.5e-3, 1e-3, 1.5e-3, 3e-3]);
    let ns: Vec<u32> = std::env::var("NS")
        .map(|s| s.split(',').map(|x| x.parse().unwrap()).collect())
        .unwrap_or(vec![1, 2, 4, 8]);
    println!("f_hz amp_mA mOmega alpha beta theta_deg H_um ripple_pred_um ripple_meas_um ratio t63_meas_ms t63_pred_ms t63_ratio");
    for &n in &ns {
        let f = loop_hz / (2.0 * f64::from(n));
        for &a in &amps {
            let d = DitherConfig {
                amplitude_a: a,
                frequency_hz: f,
            };
            let c = dither_tuning::evaluate(&request, d, &alpha_beta);
            let mut config = control;
            config.dither = d;
            let bus = std::env::var("BUS_BPS").map_or(BusTiming::DEFAULT, |b| BusTiming::Bitrate {
                bitrate_bps: b.parse().unwrap(),
            });
            let meas = ripple_on(&rig, config, 0.4, 8, bus);
            let sch = schedule_for(&rig, &config, &alpha_beta);
            let react = sch.kp * c.ripple_m / c.model.trapezoid.height_m;
            // The step runs on servod's default bus only.
            let (tm, tp) = if bus == BusTiming::DEFAULT {
                step_t63(&rig, config, 0.001)
            } else {
                (f64::NAN, f64::NAN)
            };
            println!(
                "{f:.2} {:.2} {:.3} {:.4} {:.4} {:.1} {:.1} {:.3} {:.3} {:.3} {:.2} {:.2} {:.3} kp {:.3} K {:.0} react {:.3} K/wd {:.3}",
                a * 1e3, c.model.m_omega, c.model.alpha, c.model.beta,
                c.model.trapezoid.ramp_angle_rad.to_degrees(), c.model.trapezoid.height_m * 1e6,
                c.ripple_m * 1e6, meas * 1e6, meas / c.ripple_m, tm * 1e3, tp * 1e3, tm / tp, sch.kp, sch.loop_gain_per_s, react, sch.loop_gain_per_s / (2.0 * std::f64::consts::PI * f)
            );
        }
    }
}
