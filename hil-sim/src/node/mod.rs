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
//! * **CANopen** (CiA 301, [`canopen`](self::canopen)): each node is a
//!   `firmware_model::canopen::slave::Slave` over its object table
//!   (`devices::valve`, `devices::sensor`): a boot-up message (NMT state 0)
//!   on the first call, then pre-operational (SDO, EMCY, heartbeats; no
//!   PDOs: SYNCs unanswered, commands ignored) until an NMT start, or at
//!   once operational with [`NmtStartup::AutoStart`]; stopped; NMT reset
//!   node / communication boot again with the dictionary restored.
//!   Heartbeats every 0x1017 ms of wall time, whatever the clock. What SDO
//!   writes change is in [`objects`](self::objects): 0x1017, the command
//!   timeout 0x1400:05, the PDOs' COB-ID valid bit and mapping count.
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

mod canopen;
mod counters;
mod objects;
mod power_reset;
mod sync_answer;
mod valve;

use std::time::Duration;

use firmware_model::canopen::devices::{sensor, valve as valve_table, ERROR_HISTORY_LEN};
use firmware_model::canopen::slave::Slave;
use firmware_model::plant::Outputs;
use firmware_model::plant::Plant;
use firmware_model::protocol::{
    ActuatorPosition, Codec, Frame, Message, NodeIds, ParseError, SyncCounter, ValveCommand,
    ValvePressures, ValveStatus,
};
use firmware_model::rig_file::{RigFile, RigFileError};
use thiserror::Error;

pub use counters::Counters;
pub use objects::{Pdo, PdoState};
pub use valve::{DeviceState, Valve};

/// The valve's CANopen stack over its table (CiA 408).
pub type ValveSlave = Slave<{ valve_table::LEN }, ERROR_HISTORY_LEN>;

/// The sensor's CANopen stack over its table (CiA 406).
pub type SensorSlave = Slave<{ sensor::LEN }, ERROR_HISTORY_LEN>;

/// CiA 301 producer heartbeat time used unless configured, 100 ms.
pub const DEFAULT_HEARTBEAT_PERIOD: Duration = Duration::from_millis(100);

/// Receive timeout of the valve used unless configured, 20 ms (20 cycles
/// of the default 1 kHz loop).
pub const DEFAULT_COMMAND_TIMEOUT_S: f64 = 0.020;

/// Nominal SYNC period of [`Clock::Sync`] used unless configured, 1 ms.
pub const DEFAULT_SYNC_PERIOD_S: f64 = 1.0e-3;

/// Most frames one call can return: two boot-ups, two heartbeats, two SDO
/// timeout aborts, three SYNC answers and an EMCY (fewer come together).
pub const MAX_FRAMES_PER_CALL: usize = 12;

/// What the nodes do after their boot-up message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NmtStartup {
    /// Enter operational at once, as if an NMT master had started them
    /// (after power-on only; after an NMT reset they wait for a start like
    /// any CANopen device). For a controller that is no NMT master: the
    /// library's default, for the in-process users that have none (servod
    /// `--loopback`, the benches, the tests). The binary's `--nmt` defaults
    /// to pre-operational, since servod is the NMT master by default.
    #[default]
    AutoStart,
    /// Stay pre-operational (SDO, no PDOs) until an NMT start, as CiA 301
    /// devices do.
    PreOperational,
}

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
    /// Receive timeout of the valve at power-on, s (see the module docs);
    /// 0x1400:05 reads it rounded to whole ms, and a write replaces it.
    pub command_timeout_s: f64,
    /// Heartbeat producer time at power-on (0x1017; wall time, whole ms,
    /// 1..=65535 ms).
    pub heartbeat_period: Duration,
    /// How a timeout fault is cleared.
    pub fault_reset: FaultReset,
    /// Operational at once, or pre-operational until an NMT start.
    pub nmt: NmtStartup,
    /// CAN FD mode (`hil-sim --fd`, servod's `can.fd`): the valve answers a
    /// SYNC with `valve_feedback_fd` (status, spool and pressures in one
    /// frame) instead of `valve_status` and `valve_pressures`, and takes its
    /// command as `valve_command_fd`. Off: classic CAN, the default.
    pub fd: bool,
}

impl Default for NodeConfig {
    fn default() -> Self {
        NodeConfig {
            nodes: NodeIds::DEFAULT,
            clock: Clock::Wall,
            command_timeout_s: DEFAULT_COMMAND_TIMEOUT_S,
            heartbeat_period: DEFAULT_HEARTBEAT_PERIOD,
            fault_reset: FaultReset::Command,
            nmt: NmtStartup::AutoStart,
            fd: false,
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
    /// The heartbeat period is not a whole number of ms in 1..=65535
    /// (0x1017 is an UNSIGNED16 of ms).
    #[error("node configuration `heartbeat_period` must be whole ms in 1..=65535, got {0:?}")]
    HeartbeatPeriod(Duration),
    /// An object table failed its own checks (a bug of the table).
    #[error("object table: {0}")]
    Table(#[from] firmware_model::canopen::od::TableError),
}

/// Everything that makes up the nodes' behaviour, for comparison in tests:
/// two nodes with equal states answer every input identically. The
/// diagnostic [`Counters`] are kept apart.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeState {
    /// The simulated valve, actuator and sensors (noise generator included).
    pub plant: Plant,
    /// The valve's device state.
    pub valve: Valve,
    /// `now` at construction: the wall clock's plant-time origin.
    pub epoch: Duration,
    /// Whether the boot-up messages have been sent.
    pub booted: bool,
    /// SYNCs received.
    pub sync_index: u64,
    /// The counter of the last SYNC.
    pub last_sync: Option<SyncCounter>,
    /// The valve's CANopen stack: NMT state, heartbeat, SDO, EMCY and its
    /// dictionary.
    pub valve_slave: ValveSlave,
    /// The sensor's.
    pub sensor_slave: SensorSlave,
    /// The valve's receive timeout now, s (0x1400:05; `None`: off).
    pub command_timeout_s: Option<f64>,
    /// Each PDO's COB-ID valid bit and mapping ([`Pdo`] indexes it).
    pub pdos: [PdoState; Pdo::COUNT],
    /// What the PDOs last carried, for the mapped objects' SDO reads.
    pub last_pdos: LastPdos,
}

/// The last frame of each PDO: the values of its mapped objects.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LastPdos {
    /// The last applied `valve_command` (RPDO1).
    pub command: Option<ValveCommand>,
    /// The last `valve_status` sent.
    pub status: Option<ValveStatus>,
    /// The last `actuator_position` sent.
    pub position: Option<ActuatorPosition>,
    /// The last `valve_pressures` sent.
    pub pressures: Option<ValvePressures>,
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

    fn push_some(&mut self, frame: Option<Frame>) {
        if let Some(f) = frame {
            self.push(f);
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
    /// The hydraulic model of the rig file, for a rig change.
    plant_config: firmware_model::plant::PlantConfig,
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
        let heartbeat_ms = config.heartbeat_period.as_millis();
        if !(1..=u128::from(u16::MAX)).contains(&heartbeat_ms)
            || !config
                .heartbeat_period
                .subsec_nanos()
                .is_multiple_of(1_000_000)
        {
            return Err(NodeError::HeartbeatPeriod(config.heartbeat_period));
        }
        if let Clock::Sync { period_s } = config.clock {
            positive("sync_period_s", period_s)?;
        }
        let valve_id = canopen::node_id(config.nodes.valve());
        let sensor_id = canopen::node_id(config.nodes.sensor());
        let mut node = Node {
            config,
            codec: Codec::new(config.nodes),
            stroke_m: file.hydraulics.spool_stroke_m,
            plant_config: file.plant,
            state: NodeState {
                plant,
                valve: Valve::new(),
                epoch: now,
                booted: false,
                sync_index: 0,
                last_sync: None,
                valve_slave: Slave::new(valve_table::OBJECTS, valve_id)?,
                sensor_slave: Slave::new(sensor::OBJECTS, sensor_id)?,
                command_timeout_s: Some(config.command_timeout_s),
                pdos: [PdoState::DEFAULT; Pdo::COUNT],
                last_pdos: LastPdos::default(),
            },
            counters: Counters::default(),
        };
        node.restore_stored(None);
        Ok(node)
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
    /// after which the valve trips (`None`: wall clock, or the timeout is
    /// off, 0x1400:05 = 0).
    pub fn timeout_syncs(&self) -> Option<u64> {
        match (self.config.clock, self.state.command_timeout_s) {
            (Clock::Sync { period_s }, Some(timeout_s)) => {
                Some(((timeout_s / period_s).round() as u64).max(1))
            }
            _ => None,
        }
    }

    /// The ids of the frames the nodes consume: the SYNC, the valve's
    /// `valve_command` (its RPDO1), NMT (0x000) and both nodes' SDO
    /// requests (0x600 + node id). Every other frame is counted and
    /// dropped; a shell sets its receive filters to exactly these.
    pub fn receive_ids(&self) -> [u16; 5] {
        use firmware_model::canopen::function_code as canopen_fc;
        use firmware_model::protocol::layout::function_code;
        let nodes = self.config.nodes;
        [
            function_code::SYNC_EMCY,
            if self.config.fd {
                function_code::RPDO3
            } else {
                function_code::RPDO1
            } + u16::from(nodes.valve()),
            canopen_fc::NMT,
            canopen_fc::SDO_RX + u16::from(nodes.valve()),
            canopen_fc::SDO_RX + u16::from(nodes.sensor()),
        ]
    }

    /// The next time [`Node::on_tick`] has something to do: a heartbeat,
    /// an SDO server timeout, or (wall clock) the valve's receive-timeout
    /// deadline. `Duration::MAX` when nothing is due (heartbeats off).
    #[must_use = "on_tick must be called by then"]
    pub fn poll_timeout(&self) -> Duration {
        if !self.state.booted {
            return self.state.epoch;
        }
        let mut next = [
            self.state.valve_slave.poll_timeout(),
            self.state.sensor_slave.poll_timeout(),
        ]
        .into_iter()
        .flatten()
        .min()
        .unwrap_or(Duration::MAX);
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
        if let Some(f) = self.canopen_frame(frame) {
            self.boot(now, &mut out);
            self.on_canopen(now, &f, &mut out);
            return out;
        }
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
            Message::ValveCommand(command) if !self.config.fd => {
                self.boot(now, &mut out);
                self.on_command(now, command, &mut out);
            }
            Message::ValveCommandFd(fd) if self.config.fd => {
                self.boot(now, &mut out);
                self.on_command(now, fd.command, &mut out);
            }
            _ => self.counters.ignored += 1,
        }
        out
    }

    /// Handles the passage of time: boot-up, heartbeats, SDO timeouts and
    /// (wall clock) the plant and the receive timeout. Call it at
    /// [`Node::poll_timeout`], or more often.
    #[must_use = "the frames must be sent"]
    pub fn on_tick(&mut self, now: Duration) -> Output {
        let mut out = Output::new();
        self.boot(now, &mut out);
        if self.config.clock == Clock::Wall {
            self.advance_to(self.wall_time_s(now), &mut out);
        }
        self.poll_stacks(now, &mut out);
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

    /// Steps the plant to `now` first (wall clock), so that a change of the
    /// valve's inputs applies from `now` on (zero-order hold).
    fn hold_until(&mut self, now: Duration, out: &mut Output) {
        if self.config.clock == Clock::Wall {
            self.advance_to(self.wall_time_s(now), out);
        }
    }
}
