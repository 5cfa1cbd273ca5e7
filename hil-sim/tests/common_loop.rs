//! The closed loop of the tests: servod's controller against the real
//! valve and sensor nodes in a [`Pair`], on servod's default bus
//! (1 Mbit/s) and receive window, the nodes on the wall clock (each
//! command applies when it arrives, about 0.4 ms after the SYNC).

#![allow(dead_code)]

use std::time::Duration;

use firmware_model::control::config::ControlConfig;
use firmware_model::control::cycle::{Controller, ReferenceSource};
use firmware_model::control::model::{predict_step, StepMetrics};
use firmware_model::control::reference::{Basic, Reference};
use firmware_model::control::schedule::{self, Schedule};
use firmware_model::control::supervisor::State;
use firmware_model::protocol::NodeIds;
use firmware_model::rig_file::RigFile;
use hil_sim::fault_config::FaultConfig;
use hil_sim::faults::FaultLayer;
use hil_sim::node::{Node, NodeConfig};
use hil_sim::pair::{Pair, PairConfig};

pub fn schedule_for(
    rig: &RigFile,
    config: &ControlConfig,
    coefficients: &impl schedule::AlphaBeta,
) -> Schedule {
    schedule::compute(&rig.hydraulics, &rig.pilot, config, None, coefficients)
}

/// The controller of `config`, `schedule` and `source` against the nodes of
/// `rig`, no faults.
pub fn closed_loop(
    rig: &RigFile,
    config: ControlConfig,
    schedule: Schedule,
    source: ReferenceSource,
) -> Pair {
    let nodes = NodeIds::DEFAULT;
    let controller = Controller::new(nodes, config, schedule, source);
    let node = Node::new(NodeConfig::default(), rig, Duration::ZERO).expect("valid rig");
    let faults = FaultLayer::new(FaultConfig::NONE, nodes);
    Pair::new(controller, node, faults, PairConfig::default())
}

/// A step of `step_m` at 0.1 s of activation on the closed loop of `rig`,
/// `config` and `schedule`, measured on the plant's true position at each
/// SYNC for `duration_s`; and the scheduled model's prediction of it.
pub fn measured_step(
    rig: &RigFile,
    config: ControlConfig,
    schedule: Schedule,
    step_m: f64,
    duration_s: f64,
) -> (StepMetrics, StepMetrics) {
    let at_s = 0.1;
    let reference = Reference::single(Basic::Step {
        amplitude_m: step_m,
        at_s,
    });
    let mut pair = closed_loop(rig, config, schedule, ReferenceSource::Program(reference));
    pair.keep = false;
    let period_s = config.period_s();
    let mut measured = None;
    let mut active_cycles = 0u64;
    let total = ((at_s + duration_s + 1.0) * config.loop_hz) as u64;
    for _ in 0..total {
        let cycle = pair.run_cycle().expect("the controller cycles");
        let (out, truth) = (
            cycle.output,
            cycle.sample.expect("the SYNC reached the nodes").outputs,
        );
        if out.state == State::Active {
            let t = active_cycles as f64 * period_s;
            active_cycles += 1;
            if t >= at_s {
                let m = measured
                    .get_or_insert_with(|| StepMetrics::new(truth.piston_position_m, step_m, 0.01));
                m.add(t - at_s, truth.piston_position_m);
            }
        }
        if active_cycles as f64 * period_s > at_s + duration_s {
            break;
        }
    }
    let predicted = predict_step(
        &schedule,
        step_m,
        config.loop_hz,
        config.delay_cycles,
        duration_s,
    );
    (measured.expect("the loop became active"), predicted)
}
