//! Runs N control cycles of servod's controller against the real valve
//! and sensor nodes in a `hil_sim::pair::Pair` (simulated time, no I/O),
//! for counting instructions per cycle under `valgrind --tool=callgrind`
//! (see `tools/bench-cycle-cost` and docs/performance.md): a cost that
//! machine noise does not change.
//!
//! One cycle is what the real-time thread of `servod run` asks of
//! firmware-model, in the same order, with the feedback the real node
//! sends (status word, LIMIT bit, clamps, its heartbeats):
//!
//! 1. `Controller::begin_cycle` (the SYNC, encoded by the codec);
//! 2. `Controller::on_frame` for each frame of the nodes: valve_status,
//!    actuator_position and valve_pressures for this SYNC counter (and a
//!    heartbeat pair every 100 ms);
//! 3. `Controller::end_cycle`: supervisor, the gain-scheduled law, the
//!    dither, valve_command (+ controller_status every 10th, heartbeat
//!    every 100th cycle) encoded by the codec;
//! 4. one `transfer_function::dither_coefficients` lookup, the α/β table
//!    that the gain scheduler reads; servod runs the scheduler off the
//!    real-time path (start, reload, supply drift), so the tool counts it
//!    apart from the cycle.
//!
//! Around it the pair runs the far side as hil-sim does: the 1 Mbit/s bus,
//! `Node::on_frame` (codec, device logic, the plant stepped to the
//! arrival: `paper` fidelity, wall clock), the fault layer (none
//! configured). `tools/bench-cycle-cost` counts the controller's part (what
//! servod's real-time thread runs: steps 1–3), the lookup, and the whole.
//!
//! The default configuration and the Fig. 11 rig, with the reference of
//! `servod bench loop` (±2 mm at 5 Hz from 0.1 s). The loop stays active
//! (checked at the end).
//!
//! ```sh
//! cargo run --release -p hil-sim --example cycle_cost -- 100000
//! ```

use std::hint::black_box;
use std::process::ExitCode;
use std::time::Duration;

use firmware_model::analysis::transfer_function::{
    self, DITHER_TABLE_MAX_M_OMEGA, DITHER_TABLE_MIN_M_OMEGA,
};
use firmware_model::control::config::ControlConfig;
use firmware_model::control::cycle::{Controller, ReferenceSource};
use firmware_model::control::reference::{Basic, Reference};
use firmware_model::control::schedule::{self, Schedule};
use firmware_model::control::supervisor::State;
use firmware_model::protocol::NodeIds;
use firmware_model::rig_file::RigFile;
use hil_sim::fault_config::FaultConfig;
use hil_sim::faults::FaultLayer;
use hil_sim::node::{Node, NodeConfig};
use hil_sim::pair::{Pair, PairConfig};

/// Runs `cycles` cycles; returns the state at the end and a checksum of
/// what was sent (so that nothing is optimized away).
#[inline(never)]
fn run_cycles(pair: &mut Pair, m_omega: f64, cycles: u64) -> (State, f64) {
    let mut checksum = 0.0;
    for k in 0..cycles {
        let Some(cycle) = pair.run_cycle() else {
            break;
        };
        let out = cycle.output;
        for frame in out.frames.iter().flatten() {
            checksum += f64::from(frame.data()[0]);
        }
        checksum += out.record.current_a;
        // The run-time table, at a mΩ that moves a little each cycle.
        let x = black_box(m_omega) * (1.0 + 1e-6 * (k % 1000) as f64);
        if let Ok(c) = transfer_function::dither_coefficients(x) {
            checksum += c.alpha + c.beta;
        }
        black_box(&out);
    }
    (pair.controller().state(), checksum)
}

fn main() -> ExitCode {
    let Some(cycles) = std::env::args().nth(1).and_then(|a| a.parse::<u64>().ok()) else {
        eprintln!("usage: cycle_cost CYCLES   (runs CYCLES control cycles, no I/O)");
        return ExitCode::from(2);
    };
    let rig = RigFile::FIG11;
    let nodes = NodeIds::DEFAULT;
    let config = ControlConfig::DEFAULT;
    let schedule: Schedule = schedule::compute(
        &rig.hydraulics,
        &rig.pilot,
        &config,
        None,
        &transfer_function::alpha_beta,
    );
    let m_omega = schedule
        .m_omega
        .clamp(DITHER_TABLE_MIN_M_OMEGA, DITHER_TABLE_MAX_M_OMEGA);
    let reference = Reference::single(Basic::Sine {
        amplitude_m: 0.002,
        frequency_hz: 5.0,
        at_s: 0.1,
    });
    let controller = Controller::new(nodes, config, schedule, ReferenceSource::Program(reference));
    let node_config = NodeConfig {
        nodes,
        ..NodeConfig::default()
    };
    let node = match Node::new(node_config, &rig, Duration::ZERO) {
        Ok(n) => n,
        Err(e) => {
            eprintln!("cycle_cost: cannot build the nodes: {e}");
            return ExitCode::FAILURE;
        }
    };
    let faults = FaultLayer::new(FaultConfig::NONE, nodes);
    let mut pair = Pair::new(controller, node, faults, PairConfig::default());
    pair.keep = false;
    let (state, checksum) = run_cycles(&mut pair, m_omega, cycles);
    let c = pair.controller().counters();
    println!(
        "cycles: {cycles}  state: {}  fresh feedback frames: {}  missing feedback: {}  frames on the bus: {}  checksum: {checksum:.6e}",
        state.name(),
        c.fresh,
        c.missing_feedback,
        pair.counters.frames,
    );
    // Past the 20 ready cycles the loop must be active, or the figure
    // would be that of a faulted controller.
    if cycles > u64::from(config.ready_cycles) && state != State::Active {
        eprintln!(
            "cycle_cost: the controller ended in {}, not active",
            state.name()
        );
        return ExitCode::FAILURE;
    }
    ExitCode::SUCCESS
}
