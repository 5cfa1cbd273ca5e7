//! The closed loop of the tests: servod's controller against the real
//! valve and sensor nodes in a [`Pair`], on servod's default bus
//! (1 Mbit/s) and receive window, the nodes on the wall clock (each
//! command applies when it arrives, about 0.4 ms after the SYNC).

#![allow(dead_code)]

use std::time::Duration;

use firmware_model::control::config::ControlConfig;
use firmware_model::control::cycle::{Controller, ReferenceSource};
use firmware_model::control::schedule::{self, Schedule};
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
