//! The closed loop in CAN FD mode (`can.fd = true`), in process: servod's
//! controller and the real nodes in FD mode on a simulated CAN FD bus at
//! 1 Mbit/s arbitration and 5 Mbit/s data, at 2 kHz, where the classic
//! cycle does not fit (670 worst-case bits at 1 Mbit/s in a 500 µs period).

mod common_loop;

use std::time::Duration;

use common_loop::schedule_for;
use firmware_model::analysis::transfer_function::alpha_beta;
use firmware_model::control::config::ControlConfig;
use firmware_model::control::cycle::{Controller, ReferenceSource};
use firmware_model::control::model::{predict_step, StepMetrics};
use firmware_model::control::reference::{Basic, Reference};
use firmware_model::control::supervisor::State;
use firmware_model::protocol::{Message, MessageKind, NodeIds};
use firmware_model::rig_file::RigFile;
use hil_sim::fault_config::FaultConfig;
use hil_sim::faults::FaultLayer;
use hil_sim::node::{Node, NodeConfig};
use hil_sim::pair::{BusTiming, Pair, PairConfig};

const STEP_M: f64 = 0.001;
const STEP_AT_S: f64 = 0.1;
const DURATION_S: f64 = 0.3;

fn two_khz() -> ControlConfig {
    ControlConfig {
        loop_hz: 2000.0,
        ..ControlConfig::DEFAULT
    }
}

fn pair(fd: bool, bus: BusTiming) -> Pair {
    let rig = RigFile::FIG11;
    let config = two_khz();
    config
        .validate()
        .expect("2 kHz with the default dither is valid");
    let schedule = schedule_for(&rig, &config, &alpha_beta);
    let reference = Reference::single(Basic::Step {
        amplitude_m: STEP_M,
        at_s: STEP_AT_S,
    });
    let nodes = NodeIds::DEFAULT;
    let controller =
        Controller::new(nodes, config, schedule, ReferenceSource::Program(reference)).with_fd(fd);
    let node_config = NodeConfig {
        fd,
        ..NodeConfig::default()
    };
    let node = Node::new(node_config, &rig, Duration::ZERO).expect("valid rig");
    let faults = FaultLayer::new(FaultConfig::NONE, nodes);
    let pair_config = PairConfig {
        bus,
        first_sync_at: Duration::from_micros(500),
        ..PairConfig::default()
    };
    Pair::new(controller, node, faults, pair_config)
}

/// The 1 mm step of [`pair`], measured from the true piston position; the
/// frames on the bus counted by message; the cycles run.
fn step(
    fd: bool,
    bus: BusTiming,
) -> (
    StepMetrics,
    std::collections::BTreeMap<&'static str, u64>,
    u64,
    Pair,
) {
    let config = two_khz();
    let mut pair = pair(fd, bus);
    let period_s = config.period_s();
    let mut measured = None;
    let mut active_cycles = 0u64;
    let mut kinds = std::collections::BTreeMap::<&str, u64>::new();
    let mut cycles = 0u64;
    while active_cycles as f64 * period_s <= STEP_AT_S + DURATION_S {
        let cycle = pair.run_cycle().expect("the controller cycles");
        cycles += 1;
        assert!(cycles < 20_000, "never became active");
        let truth = cycle.sample.expect("the SYNC reached the nodes").outputs;
        if cycle.output.state == State::Active {
            let t = active_cycles as f64 * period_s;
            active_cycles += 1;
            if t >= STEP_AT_S {
                measured
                    .get_or_insert_with(|| StepMetrics::new(truth.piston_position_m, STEP_M, 0.01))
                    .add(t - STEP_AT_S, truth.piston_position_m);
            }
        }
        for t in pair.log.drain(..) {
            if let Some(Ok(m)) = t.decode(&pair.codec) {
                *kinds.entry(m.layout().name).or_default() += 1;
                if let Message::ValveCommandFd(c) = m {
                    // The dither's part is ±amplitude (or 0 outside active).
                    let a = c.dither_current_a.abs();
                    assert!(
                        a == 0.0 || (a - config.dither.amplitude_a).abs() < 1e-6,
                        "{c:?}"
                    );
                }
            }
        }
    }
    (
        measured.expect("the loop became active"),
        kinds,
        cycles,
        pair,
    )
}

/// 2 kHz in FD mode at 1/5 Mbit/s: every cycle's feedback in its window,
/// only the FD cycle's frames on the bus, and the step as fast as the same
/// loop on an ideal bus that takes no time (within 5 % in t63). The
/// scheduled model is printed beside it: it was checked at 1 kHz
/// (`closed_loop.rs`); at 2 kHz it predicts a slower t63 than the loop
/// shows on either bus.
#[test]
fn two_khz_in_fd_mode_closes_the_loop_as_on_an_ideal_bus() {
    let config = two_khz();
    let (m, kinds, cycles, pair) = step(true, BusTiming::FD_1M_5M);
    // Only the FD cycle's frames: the classic command and answers never.
    for classic in ["valve_command", "valve_status", "valve_pressures"] {
        assert!(
            !kinds.contains_key(classic),
            "{classic} in FD mode: {kinds:?}"
        );
    }
    let per_cycle = |name: &str| kinds.get(name).copied().unwrap_or(0);
    assert_eq!(per_cycle("sync"), cycles, "{kinds:?}");
    assert_eq!(per_cycle("valve_command_fd"), cycles, "{kinds:?}");
    assert_eq!(per_cycle("valve_feedback_fd"), cycles, "{kinds:?}");
    assert_eq!(per_cycle("actuator_position"), cycles, "{kinds:?}");
    let counters = *pair.controller().counters();
    assert_eq!(counters.missing_feedback, 0, "{counters:?}");
    assert_eq!(counters.stale, 0, "{counters:?}");
    assert_eq!(pair.nodes.counters().command_counter_mismatches, 0);
    let (ideal, _, _, _) = step(true, BusTiming::Instant);
    let schedule = *pair.controller().schedule();
    let p = predict_step(
        &schedule,
        STEP_M,
        config.loop_hz,
        config.delay_cycles,
        DURATION_S,
    );
    let (t63, t63_ideal) = (
        m.t63_s().expect("reached 63 %"),
        ideal.t63_s().expect("ideal"),
    );
    println!(
        "2 kHz, CAN FD 1/5 Mbit/s, 1 mm step with dither: t63 {:.2} ms (ideal bus {:.2} ms, model {:.2} ms), \
         overshoot {:.1} % (ideal bus {:.1} %); {} cycles, frames {kinds:?}",
        t63 * 1e3,
        t63_ideal * 1e3,
        p.t63_s().unwrap_or(f64::NAN) * 1e3,
        m.overshoot() * 100.0,
        ideal.overshoot() * 100.0,
        cycles
    );
    assert!(
        (t63 / t63_ideal - 1.0).abs() <= 0.05,
        "t63 on CAN FD {t63} s, on an ideal bus {t63_ideal} s"
    );
}

/// The same 2 kHz loop on a classic 1 Mbit/s bus: the cycle's frames need
/// more wire time than the period, so feedback misses its window and the
/// controller never closes the loop.
#[test]
fn two_khz_on_classic_can_misses_its_feedback() {
    let mut pair = pair(false, BusTiming::DEFAULT);
    let mut active = 0;
    for _ in 0..400 {
        let cycle = pair.run_cycle().expect("the controller cycles");
        if cycle.output.state == State::Active {
            active += 1;
        }
    }
    let counters = *pair.controller().counters();
    assert!(counters.missing_feedback > 100, "{counters:?}");
    assert!(active < 400, "active in {active} of 400 cycles");
    // FD frames never appear on a classic bus.
    assert!(pair.log.iter().all(|t| !matches!(
        t.decode(&pair.codec),
        Some(Ok(m)) if matches!(m.layout().kind, MessageKind::ValveCommandFd | MessageKind::ValveFeedbackFd)
    )));
}
