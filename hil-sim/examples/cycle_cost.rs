//! Runs N control cycles with no I/O, for counting instructions per cycle
//! under `valgrind --tool=callgrind` (see `tools/bench-cycle-cost` and
//! docs/performance.md): a cost that machine noise does not change.
//!
//! One cycle is what the real-time thread of `servod run` asks of
//! firmware-model, in the same order:
//!
//! 1. `Controller::begin_cycle` (the SYNC, encoded by the codec);
//! 2. `Controller::on_frame` × 3: valve_status, actuator_position and
//!    valve_pressures for this SYNC counter, as the valve and the sensor
//!    send them (encoded by the codec before the loop, one set per counter
//!    value; parsed here);
//! 3. `Controller::end_cycle`: supervisor, the gain-scheduled law, the
//!    dither, valve_command (+ controller_status every 10th, heartbeat
//!    every 100th cycle) encoded by the codec;
//! 4. one `transfer_function::dither_coefficients` lookup, the run-time
//!    α/β table that the gain schedule reads.
//!
//! The default configuration and the Fig. 11 rig, with the reference of
//! `servod bench loop` (±2 mm at 5 Hz from 0.1 s). The feedback is a
//! fixed ±1 mm sine, one period per 240 SYNC counters: the cost of a cycle
//! does not depend on what the plant does, and a plant here would count
//! the plant's instructions, not the controller's. The loop stays active
//! (checked at the end).
//!
//! ```sh
//! cargo run --release -p firmware-model --example cycle_cost -- 100000
//! ```

use std::hint::black_box;
use std::process::ExitCode;

use firmware_model::analysis::transfer_function::{
    self, DITHER_TABLE_MAX_M_OMEGA, DITHER_TABLE_MIN_M_OMEGA,
};
use firmware_model::control::config::ControlConfig;
use firmware_model::control::cycle::{Controller, ReferenceSource};
use firmware_model::control::reference::{Basic, Reference};
use firmware_model::control::schedule::{self, Schedule};
use firmware_model::control::supervisor::State;
use firmware_model::protocol::{
    ActuatorPosition, Codec, Frame, Message, NodeIds, StatusWord, SyncCounter, ValvePressures,
    ValveStatus,
};
use firmware_model::rig_file::RigFile;

/// The three feedback frames of each SYNC counter value 1..=240.
type FeedbackTable = Vec<[Frame; 3]>;

fn feedback_table(nodes: NodeIds, rig: &RigFile) -> Result<FeedbackTable, String> {
    let codec = Codec::new(nodes);
    let emit = |m: Message| codec.emit(&m).map_err(|e| format!("{e:?}"));
    let mut table = Vec::new();
    for k in SyncCounter::MIN..=SyncCounter::MAX {
        let counter = SyncCounter::new(k).ok_or("sync counter")?;
        let phase = 2.0 * std::f64::consts::PI * f64::from(k) / f64::from(SyncCounter::MAX);
        table.push([
            emit(Message::ValveStatus(ValveStatus {
                status_word: StatusWord(StatusWord::ENABLED | StatusWord::READY),
                spool_position_m: 1.0e-5 * phase.cos(),
                sync_counter: counter,
            }))?,
            emit(Message::ActuatorPosition(ActuatorPosition {
                position_m: 1.0e-3 * phase.sin(),
                sync_counter: counter,
            }))?,
            emit(Message::ValvePressures(ValvePressures {
                supply_pressure_pa: rig.hydraulics.supply_pressure_pa,
                pressure_a_pa: 0.5 * rig.hydraulics.supply_pressure_pa,
                pressure_b_pa: 0.5 * rig.hydraulics.supply_pressure_pa,
            }))?,
        ]);
    }
    Ok(table)
}

/// Runs `cycles` cycles; returns the state at the end and a checksum of
/// what was sent (so that nothing is optimized away).
#[inline(never)]
fn run_cycles(
    controller: &mut Controller,
    table: &FeedbackTable,
    m_omega: f64,
    cycles: u64,
) -> (State, f64) {
    let mut checksum = 0.0;
    for k in 0..cycles {
        let sync = controller.begin_cycle(k);
        // The SYNC's data byte is its counter, 1..=240.
        let counter = usize::from(sync.data()[0].max(1)) - 1;
        for frame in &table[counter % table.len()] {
            controller.on_frame(frame.id(), frame.data());
        }
        let out = controller.end_cycle(false, None);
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
    (controller.state(), checksum)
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
    let table = match feedback_table(nodes, &rig) {
        Ok(t) => t,
        Err(e) => {
            eprintln!("cycle_cost: cannot encode the feedback: {e}");
            return ExitCode::FAILURE;
        }
    };
    let reference = Reference::single(Basic::Sine {
        amplitude_m: 0.002,
        frequency_hz: 5.0,
        at_s: 0.1,
    });
    let mut controller =
        Controller::new(nodes, config, schedule, ReferenceSource::Program(reference));
    let (state, checksum) = run_cycles(&mut controller, &table, m_omega, cycles);
    let c = controller.counters();
    println!(
        "cycles: {cycles}  state: {}  fresh feedback frames: {}  missing feedback: {}  checksum: {checksum:.6e}",
        state.name(),
        c.fresh,
        c.missing_feedback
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
