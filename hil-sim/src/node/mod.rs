//! The sans-IO valve and sensor nodes: a state machine that takes the time
//! and the received frames as arguments and returns the frames to send,
//! with the plant stepped to that time.
//!
//! ```text
//!           on_frame(now, frame) ─┐            ┌─► Output { frames, sample }
//!                  on_tick(now) ──┼─► Node ────┤
//!                                 │  (Plant,   └─► poll_timeout() → next deadline
//!                                 │   valve device state, heartbeats)
//! ```
//!
//! One [`Node`] plays both CANopen nodes of the rig, the valve (node id
//! 0x10 by default) and the position sensor (0x20), because both sample
//! the one plant.
//!
//! * **SYNC** (`sync`, 0x080): the plant is stepped to the SYNC's time and
//!   sampled; the answer is `valve_status`, `actuator_position` (both with
//!   the SYNC's counter) and `valve_pressures`, in that order.
//! * **Command** (`valve_command`, 0x200 + valve): applied when it arrives
//!   (zero-order hold): the plant is first stepped to the arrival time with
//!   the old command. The counter is not required to match the last SYNC
//!   (a mismatch is counted in [`Counters::command_counter_mismatches`]).
//! * **Control word** (CiA 408-style): D clear → DISABLED, torque-motor
//!   current 0, the spool returns to its fail-safe centre; D and H (no M) →
//!   HOLD, current 0 (the pilot holds the spool at centre, the piston
//!   stops); D, H and M → ACTIVE, the current setpoint drives the pilot.
//!   Any other word with D set is HOLD.
//! * **Receive timeout**: while the valve is enabled (HOLD or ACTIVE), no
//!   valid command for longer than [`NodeConfig::command_timeout_s`] trips
//!   it into FAULT: current 0, spool to centre, status word FAULT, one
//!   `emcy_valve` 0x8130 (feedback timeout). The fault is latched until a
//!   command with a rising edge of the reset bit R (the valve then sends
//!   EMCY 0x0000 and takes the state the same word asks for), unless
//!   [`FaultReset::Auto`] clears it on the next command. With
//!   [`Clock::Sync`] the timeout counts SYNC periods: the valve trips at the
//!   SYNC that ends N = round(timeout / period) consecutive periods without
//!   a command (20 at the defaults).
//! * **Heartbeats** (CiA 301): a boot-up message (NMT state 0) of each node
//!   on the first call, then `heartbeat_valve` and `heartbeat_sensor`
//!   (operational, 5) every [`NodeConfig::heartbeat_period`] of wall time,
//!   whatever the clock: a controller that waits for the nodes before it
//!   starts its SYNCs must see them.
//! * **Bad frames**: a frame the codec rejects (wrong length, unknown id,
//!   out-of-range value, reserved bits, remote or extended frame) is counted
//!   in [`Counters`] and changes nothing else; so is a valid frame of the
//!   protocol that the nodes do not consume (counted as ignored).
//!
//! # Clocks
//!
//! `now` is the monotonic wall time, as a [`Duration`] since any fixed
//! epoch; it drives the heartbeats. The plant's time depends on the
//! [`Clock`]: with [`Clock::Wall`] it is `now` minus the `now` given to
//! [`Node::new`] (physics in real time: every event steps the plant to the
//! time it happened); with [`Clock::Sync`] each SYNC advances it by the
//! nominal period and nothing else does (deterministic, and as fast as the
//! SYNCs come). A command received between two SYNCs then applies from the
//! earlier SYNC on, i.e. to the whole cycle it belongs to.

mod heartbeat;
mod sync_answer;
mod valve;

use std::time::Duration;

use firmware_model::plant::Outputs;
use firmware_model::plant::Plant;
use firmware_model::protocol::{Codec, Frame, Message, NodeIds, ParseError, SyncCounter};
use firmware_model::rig_file::{RigFile, RigFileError};
use thiserror::Error;

pub use valve::{DeviceState, Valve};

/// CiA 301 producer heartbeat time used unless configured, 100 ms.
pub const DEFAULT_HEARTBEAT_PERIOD: Duration = Duration::from_millis(100);

/// Receive timeout of the valve used unless configured, 20 ms (20 cycles
/// of the default 1 kHz loop).
pub const DEFAULT_COMMAND_TIMEOUT_S: f64 = 0.020;

/// Nominal SYNC period of [`Clock::Sync`] used unless configured, 1 ms.
pub const DEFAULT_SYNC_PERIOD_S: f64 = 1.0e-3;

/// Most frames one call can return: two boot-ups, two heartbeats, three
/// SYNC answers and an EMCY.
pub const MAX_FRAMES_PER_CALL: usize = 8;

/// What advances the plant's time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Clock {
    /// Physics in real time: the plant is stepped to the wall time of each
    /// event.
    Wall,
    /// Each SYNC advances the plant by `period_s`; nothing else does.
    Sync {
        /// Nominal SYNC period, s.
        period_s: f64,
    },
}

/// How a latched receive-timeout fault is cleared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FaultReset {
    /// By a command with a rising edge of the control word's reset bit R
    /// (CiA 408). The default.
    #[default]
    Command,
    /// By the next valid command, whatever its control word.
    Auto,
}

/// The nodes' configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeConfig {
    /// Node ids of the controller, the valve and the sensor.
    pub nodes: NodeIds,
    /// What advances the plant.
    pub clock: Clock,
    /// Receive timeout of the valve, s (see the module docs).
    pub command_timeout_s: f64,
    /// Heartbeat producer time (wall time).
    pub heartbeat_period: Duration,
    /// How a timeout fault is cleared.
    pub fault_reset: FaultReset,
}

impl Default for NodeConfig {
    fn default() -> Self {
        NodeConfig {
            nodes: NodeIds::DEFAULT,
            clock: Clock::Wall,
            command_timeout_s: DEFAULT_COMMAND_TIMEOUT_S,
            heartbeat_period: DEFAULT_HEARTBEAT_PERIOD,
            fault_reset: FaultReset::Command,
        }
    }
}

/// Why a [`Node`] could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum NodeError {
    /// The rig file is invalid.
    #[error(transparent)]
    Rig(#[from] RigFileError),
    /// A configuration value is out of range.
    #[error("node configuration `{field}` must be a finite number > 0, got {value}")]
    NotPositive {
        /// Which setting.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
}

/// Everything that makes up the nodes' behaviour, for comparison in tests:
/// two nodes with equal states answer every input identically. The
/// diagnostic [`Counters`] are kept apart.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeState {
    /// The simulated valve, actuator and sensors (noise generator included).
    pub plant: Plant,
    /// The valve's device state.
    pub valve: Valve,
    /// `now` at construction: the wall clock's plant-time origin.
    pub epoch: Duration,
    /// Whether the boot-up messages have been sent.
    pub booted: bool,
    /// When the next heartbeats are due.
    pub next_heartbeat: Duration,
    /// SYNCs received.
    pub sync_index: u64,
    /// The counter of the last SYNC.
    pub last_sync: Option<SyncCounter>,
}

/// Diagnostic counts. They change on every frame, bad ones included.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// SYNCs answered.
    pub syncs: u64,
    /// Valve commands applied (or received while latched in FAULT).
    pub commands: u64,
    /// Commands whose counter was not that of the last SYNC.
    pub command_counter_mismatches: u64,
    /// Frames rejected for their length.
    pub wrong_length: u64,
    /// Frames with an id the protocol does not use.
    pub unknown_id: u64,
    /// Frames rejected otherwise (out-of-range value, reserved bits,
    /// remote or extended frame).
    pub malformed: u64,
    /// Valid frames of the protocol the nodes do not consume.
    pub ignored: u64,
    /// Values that could not be put in a frame (NaN): frame not sent.
    pub emit_errors: u64,
    /// Receive timeouts (FAULT trips).
    pub timeouts: u64,
}

/// The true state at one SYNC, for `--record`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyncSample {
    /// Plant time, s.
    pub time_s: f64,
    /// The SYNC's counter.
    pub sync_counter: SyncCounter,
    /// Torque-motor current driving the pilot, A (0 unless ACTIVE).
    pub current_a: f64,
    /// Whether the valve electronics are enabled (HOLD or ACTIVE).
    pub enabled: bool,
    /// Device state.
    pub state: DeviceState,
    /// The true plant state, with the sensor readings sent.
    pub outputs: Outputs,
}

/// Frames to send, in order, and the SYNC sample if a SYNC was answered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    frames: [Option<Frame>; MAX_FRAMES_PER_CALL],
    len: usize,
    /// The state sampled at the SYNC this call answered, if any.
    pub sample: Option<SyncSample>,
}

impl Default for Output {
    /// Nothing to send, no sample.
    fn default() -> Self {
        Output::new()
    }
}

impl Output {
    fn new() -> Self {
        Output {
            frames: [None; MAX_FRAMES_PER_CALL],
            len: 0,
            sample: None,
        }
    }

    fn push(&mut self, frame: Frame) {
        // MAX_FRAMES_PER_CALL is the most one call produces (see there);
        // a further frame would be a bug, and is dropped rather than panic.
        if self.len < MAX_FRAMES_PER_CALL {
            self.frames[self.len] = Some(frame);
            self.len += 1;
        }
    }

    /// The frames, in the order they are to be sent.
    pub fn frames(&self) -> impl Iterator<Item = Frame> + '_ {
        self.frames[..self.len].iter().flatten().copied()
    }

    /// How many frames.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there is nothing to send.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// The valve and sensor nodes around one plant. See the module docs.
#[derive(Debug, Clone)]
pub struct Node {
    config: NodeConfig,
    codec: Codec,
    stroke_m: f64,
    timeout_syncs: u64,
    state: NodeState,
    counters: Counters,
}

impl Node {
    /// Builds the nodes with the plant of `file` at rest, at wall time
    /// `now` (the wall clock's plant-time origin). Nothing is sent until
    /// the first call, which sends the boot-up messages.
    pub fn new(config: NodeConfig, file: &RigFile, now: Duration) -> Result<Node, NodeError> {
        let plant = Plant::try_from(file)?;
        let positive = |field: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(NodeError::NotPositive { field, value })
            }
        };
        positive("command_timeout_s", config.command_timeout_s)?;
        positive("heartbeat_period_s", config.heartbeat_period.as_secs_f64())?;
        let timeout_syncs = match config.clock {
            Clock::Wall => 0,
            Clock::Sync { period_s } => {
                positive("sync_period_s", period_s)?;
                ((config.command_timeout_s / period_s).round() as u64).max(1)
            }
        };
        Ok(Node {
            config,
            codec: Codec::new(config.nodes),
            stroke_m: file.hydraulics.spool_stroke_m,
            timeout_syncs,
            state: NodeState {
                plant,
                valve: Valve::new(),
                epoch: now,
                booted: false,
                next_heartbeat: now,
                sync_index: 0,
                last_sync: None,
            },
            counters: Counters::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &NodeConfig {
        &self.config
    }

    /// The codec (for the configured node ids).
    pub fn codec(&self) -> &Codec {
        &self.codec
    }

    /// The complete behavioural state.
    pub fn state(&self) -> &NodeState {
        &self.state
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.state.plant
    }

    /// Mutable access to the plant (tests and experiments: initial states).
    pub fn plant_mut(&mut self) -> &mut Plant {
        &mut self.state.plant
    }

    /// Diagnostic counts.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The plant time, s.
    pub fn sim_time_s(&self) -> f64 {
        self.state.plant.time_s()
    }

    /// With [`Clock::Sync`], the number of SYNC periods without a command
    /// after which the valve trips.
    pub fn timeout_syncs(&self) -> u64 {
        self.timeout_syncs
    }

    /// The ids of the frames the nodes consume: the SYNC and the valve's
    /// `valve_command` (its RPDO1). Every other frame is counted and
    /// dropped; a shell sets its receive filters to exactly these.
    pub fn receive_ids(&self) -> [u16; 2] {
        use firmware_model::protocol::layout::function_code;
        [
            function_code::SYNC_EMCY,
            function_code::RPDO1 + u16::from(self.config.nodes.valve()),
        ]
    }

    /// The next time [`Node::on_tick`] has something to do: a heartbeat,
    /// or (wall clock) the valve's receive-timeout deadline.
    #[must_use = "on_tick must be called by then"]
    pub fn poll_timeout(&self) -> Duration {
        let mut next = self.state.next_heartbeat;
        if !self.state.booted {
            return self.state.epoch;
        }
        if let (Clock::Wall, Some(deadline_s)) = (self.config.clock, self.wall_deadline_s()) {
            // 1 µs late rather than a rounding early: `on_tick` at this
            // instant must find the deadline passed, or a caller that waits
            // for it would be called again at once.
            let at = self.state.epoch
                + Duration::from_secs_f64(deadline_s.max(0.0))
                + Duration::from_micros(1);
            next = next.min(at);
        }
        next
    }

    /// Handles one received frame (any `embedded_can` frame).
    #[must_use = "the frames must be sent"]
    pub fn on_frame<F: embedded_can::Frame>(&mut self, now: Duration, frame: &F) -> Output {
        let mut out = Output::new();
        let message = match self.codec.parse_frame(frame) {
            Ok(m) => m,
            Err(e) => {
                self.count_rejected(e);
                return out;
            }
        };
        match message {
            Message::Sync(sync) => {
                self.boot(now, &mut out);
                self.on_sync(now, sync.counter, &mut out);
            }
            Message::ValveCommand(command) => {
                self.boot(now, &mut out);
                self.on_command(now, command, &mut out);
            }
            _ => self.counters.ignored += 1,
        }
        out
    }

    /// Handles the passage of time: boot-up, heartbeats and (wall clock)
    /// the plant and the receive timeout. Call it at
    /// [`Node::poll_timeout`], or more often.
    #[must_use = "the frames must be sent"]
    pub fn on_tick(&mut self, now: Duration) -> Output {
        let mut out = Output::new();
        self.boot(now, &mut out);
        if self.config.clock == Clock::Wall {
            self.advance_to(self.wall_time_s(now), &mut out);
        }
        self.heartbeats(now, &mut out);
        out
    }

    fn count_rejected(&mut self, e: ParseError) {
        match e {
            ParseError::WrongLength { .. } => self.counters.wrong_length += 1,
            ParseError::UnknownId { .. } => self.counters.unknown_id += 1,
            ParseError::ExtendedId { .. }
            | ParseError::RemoteFrame { .. }
            | ParseError::OutOfRange { .. }
            | ParseError::ReservedBits { .. } => self.counters.malformed += 1,
        }
        tracing::debug!(error = %e, "frame ignored");
    }

    fn wall_time_s(&self, now: Duration) -> f64 {
        now.saturating_sub(self.state.epoch).as_secs_f64()
    }

    /// Steps the plant to `target_s` with the valve's inputs, tripping the
    /// receive timeout (wall clock) at its deadline on the way.
    fn advance_to(&mut self, target_s: f64, out: &mut Output) {
        if self.config.clock == Clock::Wall {
            if let Some(deadline_s) = self.wall_deadline_s() {
                if deadline_s <= target_s {
                    let dt = deadline_s - self.state.plant.time_s();
                    let inputs = self.state.valve.inputs();
                    self.state.plant.step(dt, &inputs);
                    self.trip(out);
                }
            }
        }
        let dt = target_s - self.state.plant.time_s();
        let inputs = self.state.valve.inputs();
        self.state.plant.step(dt, &inputs);
    }

    fn emit(&mut self, message: &Message, out: &mut Output) {
        match self.codec.emit(message) {
            Ok(frame) => out.push(frame),
            Err(e) => {
                self.counters.emit_errors += 1;
                tracing::warn!(error = %e, "frame not sent");
            }
        }
    }
}
