//! One control cycle, sans-IO: the `Controller` takes the frames of a cycle
//! and returns the frames to send. See the [module overview](super).

use crate::control::config::ControlConfig;
use crate::control::dither_signal;
use crate::control::law::{self, LawInput};
use crate::control::reference::Reference;
use crate::control::schedule::Schedule;
use crate::control::supervisor::{Observations, State, Supervisor};
use crate::protocol::{
    Codec, ControlWord, ControllerStatus, Emcy, EmcyCode, ErrorRegister, Frame, Freshness,
    FreshnessTracker, Heartbeat, Message, NmtState, NodeIds, NodeRole, ParseError, StatusWord,
    SyncCounter, SyncObject, ValveCommand,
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

/// Counters of everything received and everything unusual.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Cycles run.
    pub cycles: u64,
    /// Frames received and parsed.
    pub frames_received: u64,
    /// Feedback frames of the current cycle.
    pub fresh: u64,
    /// Feedback frames from earlier cycles.
    pub stale: u64,
    /// Feedback frames repeating the last fresh counter.
    pub repeated: u64,
    /// Feedback frames with a counter not yet sent.
    pub future: u64,
    /// Frames with an id outside the protocol.
    pub unknown_id: u64,
    /// Frames of a known id with the wrong length.
    pub wrong_length: u64,
    /// Frames with out-of-range values, reserved bits, RTR or extended ids.
    pub malformed: u64,
    /// Valid frames that the controller does not consume (its own kinds
    /// sent by someone else, heartbeats …).
    pub ignored: u64,
    /// Cycles that ended without complete feedback.
    pub missing_feedback: u64,
    /// EMCYs received from other nodes.
    pub emcy_received: u64,
    /// Cycles whose deadline was missed (reported by the caller).
    pub overruns: u64,
    /// Gain schedules installed.
    pub schedules: u64,
}

/// One row of the cycle record (`--record`), filled by the controller; the
/// daemon adds its timing figures.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleRecord {
    /// Cycle index since start (cycles run, skipped slots not counted).
    pub cycle: u64,
    /// SYNC counter of the cycle.
    pub sync_counter: u8,
    /// Controller state (as on the wire).
    pub state: u8,
    /// Reference position, m (absolute).
    pub reference_m: f64,
    /// Measured position, m (NaN when none arrived).
    pub position_m: f64,
    /// Spool position reported by the valve, m (NaN when none arrived).
    pub spool_m: f64,
    /// Average spool opening the law asked for, m.
    pub spool_demand_m: f64,
    /// Commanded current, A.
    pub current_a: f64,
    /// The dither's sign this cycle (+1, −1, 0 without dither).
    pub dither_sign: f64,
    /// Scheduled gain, A/m.
    pub gain_a_per_m: f64,
}

/// The frames to send at the end of a cycle, in order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleOutput {
    /// valve_command, then EMCY, controller_status, heartbeat as due.
    pub frames: [Option<Frame>; 4],
    /// The record of this cycle.
    pub record: CycleRecord,
    /// The state after this cycle.
    pub state: State,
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
    counters: Counters,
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
            counters: Counters {
                schedules: 1,
                ..Counters::default()
            },
        }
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
        // Invariant: a SYNC with a counter in 1..=240 always encodes.
        self.codec
            .emit(&Message::Sync(SyncObject {
                counter: self.counter,
            }))
            .unwrap_or_else(|_| unreachable_frame())
    }

    /// Takes one received frame (any id, any length).
    pub fn on_frame(&mut self, id: u16, data: &[u8]) {
        let message = match self.codec.parse(id, data) {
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
        self.counters.cycles += 1;
        if overrun {
            self.counters.overruns += 1;
        }
        let complete = self.position_m.is_some() && self.valve.is_some();
        if !complete {
            self.counters.missing_feedback += 1;
        }
        let status = self.valve.map(|(w, _)| w).unwrap_or(StatusWord(0));
        let obs = Observations {
            feedback_complete: complete,
            position_m: self.position_m,
            valve_limit: status.contains(StatusWord::LIMIT),
            valve_fault: status.contains(StatusWord::FAULT),
            node_emcy: self.node_emcy,
            overrun,
            shutdown: self.shutdown,
            reset: core::mem::take(&mut self.reset),
        };
        let before = self.supervisor.state();
        let decision = self.supervisor.step(&obs, &self.config);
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
        if decision.activated {
            self.origin_m = self.last_position_m;
            self.active_since = self.tick;
        }
        let (reference_m, reference_velocity) = if decision.follow_reference {
            let t = self.tick.saturating_sub(self.active_since) as f64 * self.config.period_s();
            match self.source {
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
        } else {
            (self.hold_m, 0.0)
        };
        let dither_on = self.config.dither.is_on() && decision.run_law;
        let dither_sign = if dither_on {
            dither_signal::sign(self.tick, self.config.dither_half_period_cycles())
        } else {
            0.0
        };
        let (spool_demand_m, current_a) = if decision.run_law {
            let out = law::evaluate(
                &self.schedule,
                &LawInput {
                    reference_m,
                    reference_velocity_m_s: reference_velocity,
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
        let mut frames = [None; 4];
        frames[0] = Some(self.emit_command(decision.control_word, current_a));
        let mut next = 1;
        if let Some(code) = decision.emcy {
            let register = if code == EmcyCode::NO_ERROR {
                ErrorRegister(0)
            } else {
                ErrorRegister(ErrorRegister::GENERIC)
            };
            frames[next] = self
                .codec
                .emit(&Message::Emcy(Emcy {
                    node: NodeRole::Controller,
                    error_code: code,
                    error_register: register,
                    vendor_data: [0; 5],
                }))
                .ok();
            next += 1;
        }
        if due(
            self.tick,
            &mut self.next_status_tick,
            self.config.status_every_cycles,
        ) {
            frames[next] = self
                .codec
                .emit(&Message::ControllerStatus(self.status()))
                .ok();
            next += 1;
        }
        if due(
            self.tick,
            &mut self.next_heartbeat_tick,
            self.config.heartbeat_every_cycles,
        ) {
            let state = match decision.state {
                State::Init => NmtState::PreOperational,
                State::Stopped => NmtState::Stopped,
                _ => NmtState::Operational,
            };
            frames[next] = self
                .codec
                .emit(&Message::Heartbeat(Heartbeat {
                    node: NodeRole::Controller,
                    state,
                }))
                .ok();
        }
        let record = CycleRecord {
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
        CycleOutput {
            frames,
            record,
            state: decision.state,
        }
    }

    /// The valve command; if it cannot be encoded (a non-finite current,
    /// which the law's clamps prevent), the disabled command instead.
    fn emit_command(&mut self, control_word: ControlWord, current_a: f64) -> Frame {
        let command = |control_word, current_setpoint_a| {
            Message::ValveCommand(ValveCommand {
                control_word,
                current_setpoint_a,
                sync_counter: self.counter,
            })
        };
        match self.codec.emit(&command(control_word, current_a)) {
            Ok(frame) => frame,
            Err(_) => {
                self.counters.malformed += 1;
                // Invariant: zero current with the disabled word always encodes.
                self.codec
                    .emit(&command(ControlWord::DISABLED, 0.0))
                    .unwrap_or_else(|_| unreachable_frame())
            }
        }
    }

    /// The `controller_status` of now.
    pub fn status(&self) -> ControllerStatus {
        ControllerStatus {
            state: self.supervisor.state().wire(),
            fault_code: self.supervisor.fault(),
            scheduled_gain_a_per_m: self.schedule.gain_a_per_m.clamp(0.0, 655.35),
            dither_m_omega: self.schedule.m_omega.clamp(0.0, 65.535),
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

    /// The counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The configuration.
    pub fn config(&self) -> &ControlConfig {
        &self.config
    }
}

/// Whether a frame sent every `every` ticks is due at `tick`; moves `next`
/// to the next multiple of `every` after `tick`. With consecutive ticks
/// from 0 that is `tick % every == 0`; after skipped slots the frame goes
/// out at once rather than waiting for the next multiple.
fn due(tick: u64, next: &mut u64, every: u32) -> bool {
    let every = u64::from(every.max(1));
    if tick < *next {
        return false;
    }
    *next = (tick / every + 1) * every;
    true
}

/// What a frame that provably always encodes falls back to, so that no
/// `unwrap` is needed: a SYNC with counter 1. Never sent in practice.
fn unreachable_frame() -> Frame {
    const SYNC_ID: embedded_can::StandardId = match embedded_can::StandardId::new(0x080) {
        Some(id) => id,
        None => panic!("0x080 is an 11-bit id"),
    };
    Frame::from_parts(SYNC_ID, 1, [1, 0, 0, 0, 0, 0, 0, 0])
}

#[cfg(test)]
mod tests {
    use super::due;

    #[test]
    fn due_at_each_multiple_and_once_after_a_gap() {
        // Every 4 ticks: 0, 4, 8, 12 …; slots 6..=8 skipped, so the frame of
        // 8 goes out at 9, and 12 is due again on time.
        let ticks = [0, 1, 2, 3, 4, 5, 9, 10, 11, 12, 13];
        let expected = [
            true, false, false, false, true, false, true, false, false, true, false,
        ];
        let mut next = 0;
        for (tick, want) in ticks.into_iter().zip(expected) {
            assert_eq!(due(tick, &mut next, 4), want, "tick {tick}");
        }
    }
}
