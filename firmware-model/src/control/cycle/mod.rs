//! One control cycle, sans-IO: the `Controller` takes the frames of a cycle
//! and returns the frames to send. See the [module overview](super).

use crate::control::config::ControlConfig;
use crate::control::dither_signal;
use crate::control::law::{self, LawInput};
use crate::control::reference::Reference;
use crate::control::schedule::Schedule;
mod command;
mod frames;
mod report;

pub use report::{Counters, CycleOutput, CycleRecord};

use crate::control::supervisor::{Decision, Observations, State, Supervisor};
use crate::protocol::layout::controller_status::{DITHER_M_OMEGA, SCHEDULED_GAIN};
use crate::protocol::layout::{
    actuator_position, valve_feedback_fd, valve_pressures, valve_status,
};
use crate::protocol::message::saturate;
use crate::protocol::{
    Codec, ControllerStatus, EmcyCode, EmitError, Frame, Freshness, FreshnessTracker, Message,
    MessageKind, NodeIds, NodeRole, ParseError, StatusWord, SyncCounter, SyncObject,
    ValveFeedbackFd,
};

/// Where the reference comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReferenceSource {
    /// A built-in trajectory, as offsets from the position at activation.
    Program(Reference),
    /// `position_setpoint` frames from the bus (absolute positions); holds
    /// the position at activation until the first one arrives.
    Bus,
    /// The caller passes a sample to every [`Controller::end_cycle`]
    /// (offsets from the position at activation), e.g. a CSV trajectory.
    External,
}

/// The controller.
#[derive(Debug, Clone)]
pub struct Controller {
    codec: Codec,
    config: ControlConfig,
    schedule: Schedule,
    source: ReferenceSource,
    supervisor: Supervisor,
    counter: SyncCounter,
    started: bool,
    cycle: u64,
    tick: u64,
    tick_offset: u64,
    next_status_tick: u64,
    next_heartbeat_tick: u64,
    position_tracker: FreshnessTracker,
    valve_tracker: FreshnessTracker,
    position_m: Option<f64>,
    valve: Option<(StatusWord, f64)>,
    last_position_m: f64,
    supply_pressure_pa: Option<f64>,
    node_emcy: bool,
    bus_setpoint_m: Option<f64>,
    origin_m: f64,
    hold_m: f64,
    active_since: u64,
    shutdown: bool,
    reset: bool,
    node_fault: Option<EmcyCode>,
    announced: Option<EmcyCode>,
    nodes_pending: bool,
    restart_reference: bool,
    counters: Counters,
    last_encode_error: Option<EmitError>,
    feedback_ids: [(u16, MessageKind, NodeRole); 4],
    fd: bool,
}

impl Controller {
    /// A controller in `init`; `config` must be valid.
    pub fn new(
        nodes: NodeIds,
        config: ControlConfig,
        schedule: Schedule,
        source: ReferenceSource,
    ) -> Self {
        Controller {
            codec: Codec::new(nodes),
            config,
            schedule,
            source,
            supervisor: Supervisor::new(),
            counter: SyncCounter::FIRST,
            started: false,
            cycle: 0,
            tick: 0,
            tick_offset: 0,
            next_status_tick: 0,
            next_heartbeat_tick: 0,
            position_tracker: FreshnessTracker::new(),
            valve_tracker: FreshnessTracker::new(),
            position_m: None,
            valve: None,
            last_position_m: 0.0,
            supply_pressure_pa: None,
            node_emcy: false,
            bus_setpoint_m: None,
            origin_m: 0.0,
            hold_m: 0.0,
            active_since: 0,
            shutdown: false,
            reset: false,
            node_fault: None,
            announced: None,
            nodes_pending: false,
            restart_reference: false,
            counters: Counters {
                schedules: 1,
                ..Counters::default()
            },
            last_encode_error: None,
            feedback_ids: feedback_ids(&Codec::new(nodes), nodes),
            fd: false,
        }
    }

    /// The same controller for a bus in CAN FD mode (`can.fd = true`): it
    /// commands the valve with `valve_command_fd` (the dither's part and
    /// half period beside the current) instead of `valve_command`. It takes
    /// the valve's answer in either form (`valve_feedback_fd`, or
    /// `valve_status` and `valve_pressures`) in both modes.
    #[must_use]
    pub fn with_fd(mut self, fd: bool) -> Self {
        self.fd = fd;
        self
    }

    /// Whether the controller sends the CAN FD command ([`Controller::with_fd`]).
    pub fn is_fd(&self) -> bool {
        self.fd
    }

    /// Starts the cycle of SYNC slot `tick` (the k of the loop: the slot
    /// starts at k·T after the loop's start, T = 1/`loop_hz`): the SYNC to
    /// send now. Ticks increase; a gap (the caller skipped slots after an
    /// overrun) moves the reference, the dither and the heartbeat on by the
    /// skipped time, while the SYNC counter still counts SYNCs sent. A tick
    /// at or before the previous one (a caller whose loop counts from 0
    /// again) is taken as the slot after the previous one.
    #[must_use = "the SYNC must be sent"]
    pub fn begin_cycle(&mut self, tick: u64) -> Frame {
        let mut tick = tick.saturating_add(self.tick_offset);
        if self.started {
            self.counter = self.counter.next();
            if tick <= self.tick {
                let next = self.tick.saturating_add(1);
                self.tick_offset = self.tick_offset.saturating_add(next - tick);
                tick = next;
            }
        }
        self.started = true;
        self.tick = tick;
        self.position_m = None;
        self.valve = None;
        self.node_emcy = false;
        // A SYNC's counter type holds only encodable values.
        let Ok(sync) = self.codec.emit_repr(&SyncObject {
            counter: self.counter,
        });
        sync
    }

    /// Takes one received frame (any id, any length).
    pub fn on_frame(&mut self, id: u16, data: &[u8]) {
        let known = self.feedback_ids.iter().find(|f| f.0 == id);
        let parsed = match known {
            Some(&(_, kind, node)) => Message::parse(kind, node, data),
            None => self.codec.parse(id, data),
        };
        let message = match parsed {
            Ok(m) => m,
            Err(ParseError::UnknownId { .. }) => {
                self.counters.unknown_id += 1;
                return;
            }
            Err(ParseError::WrongLength { .. }) => {
                self.counters.wrong_length += 1;
                return;
            }
            Err(_) => {
                self.counters.malformed += 1;
                return;
            }
        };
        self.counters.frames_received += 1;
        match message {
            Message::ActuatorPosition(p) => {
                if self.count_freshness(true, p.sync_counter) {
                    self.position_m = Some(p.position_m);
                }
            }
            Message::ValveStatus(s) => {
                if self.count_freshness(false, s.sync_counter) {
                    self.valve = Some((s.status_word, s.spool_position_m));
                }
            }
            Message::ValvePressures(p) => self.supply_pressure_pa = Some(p.supply_pressure_pa),
            Message::ValveFeedbackFd(ValveFeedbackFd { status, pressures }) => {
                if self.count_freshness(false, status.sync_counter) {
                    self.valve = Some((status.status_word, status.spool_position_m));
                }
                self.supply_pressure_pa = Some(pressures.supply_pressure_pa);
            }
            Message::PositionSetpoint(p) => self.bus_setpoint_m = Some(p.position_m),
            Message::Emcy(e) if e.node != NodeRole::Controller => {
                self.counters.emcy_received += 1;
                if e.error_code != EmcyCode::NO_ERROR {
                    self.node_emcy = true;
                }
            }
            _ => self.counters.ignored += 1,
        }
    }

    /// Takes a frame that is not a classic 11-bit data frame (an extended id
    /// or a remote frame): counted as malformed, nothing else.
    pub fn on_foreign_frame(&mut self) {
        self.counters.malformed += 1;
    }

    fn count_freshness(&mut self, position: bool, received: SyncCounter) -> bool {
        let tracker = if position {
            &mut self.position_tracker
        } else {
            &mut self.valve_tracker
        };
        match tracker.observe(self.counter, received) {
            Freshness::Fresh => {
                self.counters.fresh += 1;
                true
            }
            Freshness::Repeated => {
                self.counters.repeated += 1;
                false
            }
            Freshness::Stale { .. } => {
                self.counters.stale += 1;
                false
            }
            Freshness::Future { .. } => {
                self.counters.future += 1;
                false
            }
        }
    }

    /// Ends the cycle at its receive deadline: runs the supervisor and the
    /// law and returns the frames to send. `overrun` reports that the
    /// previous cycle missed its deadline; `external` is the reference
    /// sample (offset m, velocity m/s) for [`ReferenceSource::External`].
    #[must_use = "the frames must be sent"]
    pub fn end_cycle(&mut self, overrun: bool, external: Option<(f64, f64)>) -> CycleOutput {
        let mut output = CycleOutput::NONE;
        self.end_cycle_into(overrun, external, &mut output);
        output
    }

    /// [`Controller::end_cycle`] into `output`, which the caller keeps from
    /// one cycle to the next: the output is about 300 bytes (four frames of
    /// CAN FD size), which a return by value copies (`memcpy`) on every
    /// cycle of the real-time thread.
    pub fn end_cycle_into(
        &mut self,
        overrun: bool,
        external: Option<(f64, f64)>,
        output: &mut CycleOutput,
    ) {
        let obs = self.observe(overrun);
        let before = self.supervisor.state();
        let decision = self.supervisor.step(&obs, &self.config);
        self.latch_positions(before, &decision);
        let (reference_m, reference_velocity_m_s) = self.reference(&decision, external);
        let dither_sign = if self.config.dither.is_on() && decision.run_law {
            dither_signal::sign(self.tick, self.config.dither_half_period_cycles())
        } else {
            0.0
        };
        let (spool_demand_m, current_a) = if decision.run_law {
            let out = law::evaluate(
                &self.schedule,
                &LawInput {
                    reference_m,
                    reference_velocity_m_s,
                    position_m: self.last_position_m,
                    dither_sign,
                    dither_amplitude_a: self.config.dither.amplitude_a,
                    current_limit_a: self.config.current_limit_a,
                    offset_scale: 1.0,
                },
            );
            (out.spool_demand_m, out.current_a * decision.current_scale)
        } else {
            (0.0, 0.0)
        };
        // The dither's part of the current, as the law added it (scaled as
        // the whole current is during the shutdown ramp).
        let dither_a = if decision.run_law {
            dither_sign * self.config.dither.amplitude_a * decision.current_scale
        } else {
            0.0
        };
        // The frames are written in place (a local array moved into the
        // output would be another copy of its 280 bytes).
        output.frames = [None; 4];
        output.state = decision.state;
        self.frames(&decision, current_a, dither_a, &mut output.frames);
        output.record = CycleRecord {
            cycle: self.cycle,
            sync_counter: self.counter.get(),
            state: decision.state.wire().raw(),
            reference_m,
            position_m: self.position_m.unwrap_or(f64::NAN),
            spool_m: self.valve.map_or(f64::NAN, |(_, y)| y),
            spool_demand_m,
            current_a,
            dither_sign,
            gain_a_per_m: self.schedule.gain_a_per_m,
        };
        self.cycle += 1;
    }

    /// What the supervisor sees of this cycle; counts the cycle, the
    /// overrun and missing feedback.
    fn observe(&mut self, overrun: bool) -> Observations {
        self.counters.cycles += 1;
        if overrun {
            self.counters.overruns += 1;
        }
        let complete = self.feedback_complete();
        if !complete {
            self.counters.missing_feedback += 1;
        }
        let status = self.valve.map(|(w, _)| w).unwrap_or(StatusWord(0));
        Observations {
            feedback_complete: complete,
            position_m: self.position_m,
            valve_limit: status.contains(StatusWord::LIMIT),
            valve_fault: status.contains(StatusWord::FAULT),
            node_emcy: self.node_emcy,
            overrun,
            shutdown: self.shutdown,
            reset: core::mem::take(&mut self.reset),
            node_fault: self.node_fault.take(),
            nodes_pending: self.nodes_pending,
        }
    }

    /// Keeps the last measured position, and latches where to hold and the
    /// reference origin on the transitions that need them.
    fn latch_positions(&mut self, before: State, decision: &Decision) {
        if let Some(x) = self.position_m {
            self.last_position_m = x;
        }
        // Hold where the actuator is when the valve is first enabled, and
        // where it is when the shutdown ramp starts.
        if before == State::Init && decision.state == State::Ready {
            self.origin_m = self.last_position_m;
            self.hold_m = self.last_position_m;
        }
        if before != State::Stopping && decision.state == State::Stopping {
            self.hold_m = self.last_position_m;
        }
        if core::mem::take(&mut self.restart_reference) || decision.activated {
            self.origin_m = self.last_position_m;
            self.active_since = self.tick;
        }
    }

    /// The reference position (absolute, m) and velocity (m/s) of this
    /// cycle: the source's while active, the hold position otherwise.
    fn reference(&self, decision: &Decision, external: Option<(f64, f64)>) -> (f64, f64) {
        if !decision.follow_reference {
            return (self.hold_m, 0.0);
        }
        let t = self.tick.saturating_sub(self.active_since) as f64 * self.config.period_s();
        match &self.source {
            ReferenceSource::Program(r) => {
                let (p, v) = r.sample(t);
                (self.origin_m + p, v)
            }
            ReferenceSource::Bus => (self.bus_setpoint_m.unwrap_or(self.origin_m), 0.0),
            ReferenceSource::External => {
                let (p, v) = external.unwrap_or((0.0, 0.0));
                (self.origin_m + p, v)
            }
        }
    }

    /// The `controller_status` of now.
    pub fn status(&self) -> ControllerStatus {
        ControllerStatus {
            state: self.supervisor.state().wire(),
            fault_code: self.supervisor.fault(),
            scheduled_gain_a_per_m: saturate(&SCHEDULED_GAIN, self.schedule.gain_a_per_m),
            dither_m_omega: saturate(&DITHER_M_OMEGA, self.schedule.m_omega),
            loop_overruns: (self.counters.overruns % 256) as u8,
        }
    }

    /// Whether this cycle's position and valve status have both arrived (the
    /// receive window may close early then).
    pub fn feedback_complete(&self) -> bool {
        self.position_m.is_some() && self.valve.is_some()
    }

    /// Replaces the configuration and the schedule together (a reload).
    /// The loop rate cannot change while running; the caller checks that.
    pub fn reconfigure(&mut self, config: ControlConfig, schedule: Schedule) {
        self.config = config;
        self.set_schedule(schedule);
    }

    /// Requests the shutdown ramp (SIGTERM).
    pub fn request_shutdown(&mut self) {
        self.shutdown = true;
    }

    /// Requests an operator reset of a fault.
    pub fn request_reset(&mut self) {
        self.reset = true;
    }

    /// A CANopen node failed while running (heartbeat lost, or it reset):
    /// the loop faults with `code` at the end of this cycle. From servod's
    /// NMT master, off the real-time path.
    pub fn node_fault(&mut self, code: EmcyCode) {
        self.node_fault = Some(code);
    }

    /// Sends the controller's EMCY `code` without a fault (the bus's
    /// health: error passive 0x8120, recovered from bus off 0x8140), at the
    /// end of this cycle, or of the next when a fault's EMCY goes first.
    /// A second one before it went out replaces it.
    pub fn announce(&mut self, code: EmcyCode) {
        self.announced = Some(code);
    }

    /// Whether a CANopen node waits for (re-)configuration by the NMT
    /// master; while one does, the loop stays in `init` (it never goes
    /// active with a device that failed its configuration).
    pub fn set_nodes_pending(&mut self, pending: bool) {
        self.nodes_pending = pending;
    }

    /// Replaces the reference (an operator's, through servod's control
    /// socket) and starts it from where the actuator is: from this cycle
    /// on its time counts from 0 and its offsets from the last measured
    /// position. In a state that does not follow the reference it waits,
    /// as the reference given at start does, for the activation, which
    /// latches the origin again.
    pub fn set_reference(&mut self, source: ReferenceSource) {
        self.source = source;
        self.restart_reference = true;
    }

    /// Installs a new gain schedule (computed off the real-time path).
    pub fn set_schedule(&mut self, schedule: Schedule) {
        self.schedule = schedule;
        self.counters.schedules += 1;
    }

    /// The schedule in force.
    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    /// The latest measured supply pressure, Pa.
    pub fn measured_supply_pressure_pa(&self) -> Option<f64> {
        self.supply_pressure_pa
    }

    /// The state.
    pub fn state(&self) -> State {
        self.supervisor.state()
    }

    /// The fault code (0 when none).
    pub fn fault(&self) -> EmcyCode {
        self.supervisor.fault()
    }

    /// The last frame that could not be encoded, and why (counted in
    /// [`Counters::encode_errors`]).
    pub fn last_encode_error(&self) -> Option<EmitError> {
        self.last_encode_error
    }

    /// The counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The configuration.
    pub fn config(&self) -> &ControlConfig {
        &self.config
    }
}

/// The ids of the frames every cycle brings (valve_status,
/// actuator_position, valve_pressures) with what [`Codec::lookup`] finds
/// on them, looked up once: [`Controller::on_frame`] parses those without
/// the codec's search. An id the codec resolves to another message is
/// left to it (u16::MAX, which no 11-bit id equals).
fn feedback_ids(codec: &Codec, nodes: NodeIds) -> [(u16, MessageKind, NodeRole); 4] {
    [
        (&valve_status::MESSAGE, NodeRole::Valve),
        (&actuator_position::MESSAGE, NodeRole::Sensor),
        (&valve_pressures::MESSAGE, NodeRole::Valve),
        (&valve_feedback_fd::MESSAGE, NodeRole::Valve),
    ]
    .map(|(layout, node)| {
        let id = layout.id(&nodes, node);
        match codec.lookup(id) {
            Some((found, n)) if found.kind == layout.kind && n == node => (id, layout.kind, node),
            _ => (u16::MAX, layout.kind, node),
        }
    })
}

#[cfg(test)]
mod tests;
