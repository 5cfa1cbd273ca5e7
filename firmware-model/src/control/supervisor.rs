//! The controller's state machine, after the CiA 408 device state machine:
//!
//! ```text
//! init ──first consistent feedback──▶ ready ──ready_cycles──▶ active
//!   ▲                                   │                        │
//!   └──────── operator reset ◀── fault ◀┴── timeout, limit, overruns, EMCY
//! any ── SIGTERM ──▶ stopping (current ramps to 0) ──▶ stopped
//! ```
//!
//! In `fault` the controller commands zero current with the control word's
//! disable bit (the valve centres its spool, its fail-safe), announces the
//! fault once with its own EMCY, and stays there until an operator reset
//! (which sends the CiA 301 "error reset" EMCY, code 0, and returns to
//! `init`). In `init`, a valve that reports a latched fault is sent rising
//! edges of the control word's reset bit until it clears; a fault of the
//! bus or of a node (`Observations::node_fault`) faults the loop from
//! `init` as from `ready` and `active`.

use crate::control::config::ControlConfig;
use crate::protocol::{ControlWord, ControllerState, EmcyCode};

/// The supervisor's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// Waiting for the first consistent feedback.
    Init,
    /// Feedback is consistent; holding the position, valve enabled.
    Ready,
    /// Closing the loop on the reference.
    Active,
    /// Fault: zero current, valve disabled, until reset.
    Fault,
    /// Shutting down: the current ramps to zero.
    Stopping,
    /// Done: the last command was the disabled one.
    Stopped,
}

impl State {
    /// The state as the protocol's `controller_status.state` carries it.
    pub fn wire(self) -> ControllerState {
        match self {
            State::Init => ControllerState::Init,
            State::Ready | State::Stopping => ControllerState::Hold,
            State::Active => ControllerState::Active,
            State::Fault => ControllerState::Fault,
            State::Stopped => ControllerState::Disabled,
        }
    }

    /// Lower-case name for logs and records.
    pub fn name(self) -> &'static str {
        match self {
            State::Init => "init",
            State::Ready => "ready",
            State::Active => "active",
            State::Fault => "fault",
            State::Stopping => "stopping",
            State::Stopped => "stopped",
        }
    }
}

/// What one cycle observed.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Observations {
    /// Fresh position and valve status both arrived for this cycle.
    pub feedback_complete: bool,
    /// The measured position, if fresh this cycle, m.
    pub position_m: Option<f64>,
    /// The valve's status word reports a current limit.
    pub valve_limit: bool,
    /// The valve's status word reports a fault.
    pub valve_fault: bool,
    /// A node sent an EMCY with a non-zero code this cycle.
    pub node_emcy: bool,
    /// The previous cycle missed its deadline.
    pub overrun: bool,
    /// Shutdown requested (SIGTERM/SIGINT).
    pub shutdown: bool,
    /// Operator reset requested.
    pub reset: bool,
    /// A CANopen node failed while running (its heartbeat was lost, or it
    /// reset), as the NMT master reports it: the fault's code.
    pub node_fault: Option<EmcyCode>,
    /// A CANopen node is not (again) configured by the NMT master: the
    /// loop may not leave `init`.
    pub nodes_pending: bool,
}

/// The supervisor's decision for one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// The state after this cycle's observations.
    pub state: State,
    /// Control word to send.
    pub control_word: ControlWord,
    /// Whether the law runs (else the current is zero).
    pub run_law: bool,
    /// Whether the law follows the reference (active) or holds (ready, stopping).
    pub follow_reference: bool,
    /// Scale on the commanded current (ramps 1 → 0 while stopping).
    pub current_scale: f64,
    /// An EMCY to send this cycle.
    pub emcy: Option<EmcyCode>,
    /// The loop became active this cycle (latch the reference origin).
    pub activated: bool,
}

/// The state machine and its counters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Supervisor {
    state: State,
    fault: EmcyCode,
    missing_streak: u32,
    ready_count: u32,
    overrun_level: f64,
    stop_cycles: u32,
    stop_total: u32,
    reset_edge: bool,
}

impl Supervisor {
    /// Starts in `init`.
    pub const fn new() -> Self {
        Supervisor {
            state: State::Init,
            fault: EmcyCode::NO_ERROR,
            missing_streak: 0,
            ready_count: 0,
            overrun_level: 0.0,
            stop_cycles: 0,
            stop_total: 0,
            reset_edge: false,
        }
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// The active fault's code (0 when none).
    pub fn fault(&self) -> EmcyCode {
        self.fault
    }

    /// Decides this cycle.
    pub fn step(&mut self, obs: &Observations, config: &ControlConfig) -> Decision {
        let mut emcy = None;
        let mut activated = false;
        // Overruns: an exponentially decaying count over the window.
        let decay = 1.0 - 1.0 / f64::from(config.overrun_window_cycles);
        self.overrun_level = self.overrun_level * decay + if obs.overrun { 1.0 } else { 0.0 };
        if obs.feedback_complete {
            self.missing_streak = 0;
        } else {
            self.missing_streak = self.missing_streak.saturating_add(1);
        }
        if obs.shutdown && !matches!(self.state, State::Stopping | State::Stopped) {
            self.stop_total = libm::ceil(config.ramp_down_s * config.loop_hz) as u32;
            self.stop_cycles = 0;
            self.state = if self.state == State::Fault || self.state == State::Init {
                State::Stopped
            } else {
                State::Stopping
            };
        }
        match self.state {
            // A fault from the bus or the NMT master (bus off, transmit
            // drops, a node's reset or lost heartbeat) is latched in init
            // as well: the loop must not go on to ready behind it.
            State::Init if obs.node_fault.is_some() => {
                if let Some(code) = obs.node_fault {
                    self.state = State::Fault;
                    self.fault = code;
                    emcy = Some(code);
                }
            }
            State::Init => {
                if obs.feedback_complete && !obs.valve_fault && !obs.nodes_pending {
                    self.state = State::Ready;
                    self.ready_count = 0;
                }
            }
            State::Ready | State::Active => {
                if let Some(code) = self.detect_fault(obs, config) {
                    self.state = State::Fault;
                    self.fault = code;
                    emcy = Some(code);
                } else if self.state == State::Ready {
                    self.ready_count += 1;
                    if self.ready_count >= config.ready_cycles {
                        self.state = State::Active;
                        activated = true;
                    }
                }
            }
            State::Fault => {
                if obs.reset {
                    self.state = State::Init;
                    self.fault = EmcyCode::NO_ERROR;
                    self.missing_streak = 0;
                    self.overrun_level = 0.0;
                    emcy = Some(EmcyCode::NO_ERROR);
                }
            }
            State::Stopping => {
                self.stop_cycles += 1;
                if self.stop_cycles >= self.stop_total {
                    self.state = State::Stopped;
                }
            }
            State::Stopped => {}
        }
        // A valve that latched a fault (e.g. its own receive timeout while
        // servod was away) clears it on a rising edge of the control word's
        // reset bit (CiA 408): in init, toggle it until the fault is gone.
        self.reset_edge = self.state == State::Init && obs.valve_fault && !self.reset_edge;
        let (control_word, run_law, follow, scale) = match self.state {
            State::Init if self.reset_edge => {
                (ControlWord::DISABLED.with_reset_fault(), false, false, 0.0)
            }
            State::Init | State::Fault | State::Stopped => {
                (ControlWord::DISABLED, false, false, 0.0)
            }
            State::Ready => (ControlWord::HOLD, true, false, 1.0),
            State::Active => (ControlWord::ACTIVE, true, true, 1.0),
            State::Stopping => {
                let left = 1.0 - f64::from(self.stop_cycles) / f64::from(self.stop_total.max(1));
                (ControlWord::HOLD, true, false, left.max(0.0))
            }
        };
        Decision {
            state: self.state,
            control_word,
            run_law,
            follow_reference: follow,
            current_scale: scale,
            emcy,
            activated,
        }
    }

    fn detect_fault(&self, obs: &Observations, config: &ControlConfig) -> Option<EmcyCode> {
        if obs.node_fault.is_some() {
            return obs.node_fault;
        }
        if self.missing_streak >= config.feedback_timeout_cycles {
            return Some(EmcyCode::FEEDBACK_TIMEOUT);
        }
        if let Some(x) = obs.position_m {
            if libm::fabs(x) > config.position_limit_m {
                return Some(EmcyCode::POSITION_LIMIT);
            }
        }
        if obs.valve_limit {
            return Some(EmcyCode::CURRENT_LIMIT);
        }
        if obs.valve_fault || obs.node_emcy {
            return Some(EmcyCode::NODE_EMCY_RECEIVED);
        }
        if self.overrun_level >= f64::from(config.overrun_fault_count) {
            return Some(EmcyCode::DEADLINE_OVERRUN);
        }
        None
    }
}

impl Default for Supervisor {
    fn default() -> Self {
        Supervisor::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good(x: f64) -> Observations {
        Observations {
            feedback_complete: true,
            position_m: Some(x),
            ..Observations::default()
        }
    }

    fn active(config: &ControlConfig) -> Supervisor {
        let mut s = Supervisor::new();
        for _ in 0..=config.ready_cycles {
            s.step(&good(0.0), config);
        }
        assert_eq!(s.state(), State::Active);
        s
    }

    #[test]
    fn a_node_fault_stops_the_loop_and_unconfigured_nodes_keep_it_in_init() {
        let c = ControlConfig::DEFAULT;
        let mut s = active(&c);
        let lost = EmcyCode(0x8130);
        let d = s.step(
            &Observations {
                node_fault: Some(lost),
                nodes_pending: true,
                ..good(0.0)
            },
            &c,
        );
        assert_eq!(d.state, State::Fault);
        assert_eq!(d.emcy, Some(lost));
        assert_eq!(d.control_word, ControlWord::DISABLED);
        assert_eq!(s.fault(), lost);
        // Reset while the node is still being re-configured: init, and
        // there it stays, however good the feedback.
        let pending = Observations {
            nodes_pending: true,
            ..good(0.0)
        };
        let d = s.step(
            &Observations {
                reset: true,
                ..pending
            },
            &c,
        );
        assert_eq!(d.state, State::Init);
        for _ in 0..10 * c.ready_cycles {
            let d = s.step(&pending, &c);
            assert_eq!(d.state, State::Init);
            assert!(!d.run_law);
        }
        // Configured again: ready, then active.
        assert_eq!(s.step(&good(0.0), &c).state, State::Ready);
    }

    /// An operator reset with good feedback: back to init, with the error
    /// reset EMCY.
    fn reset_to_init(s: &mut Supervisor, c: &ControlConfig) {
        let d = s.step(
            &Observations {
                reset: true,
                ..good(0.0)
            },
            c,
        );
        assert_eq!((d.state, d.emcy), (State::Init, Some(EmcyCode::NO_ERROR)));
    }

    #[test]
    fn bus_or_node_fault_in_init_is_latched() {
        let c = ControlConfig::DEFAULT;
        let bus_off = EmcyCode(0x8100);
        let mut s = Supervisor::new();
        assert_eq!(s.step(&Observations::default(), &c).state, State::Init);
        let d = s.step(
            &Observations {
                node_fault: Some(bus_off),
                ..Observations::default()
            },
            &c,
        );
        assert_eq!((d.state, d.emcy), (State::Fault, Some(bus_off)));
        assert_eq!(d.control_word, ControlWord::DISABLED);
        assert_eq!(s.fault(), bus_off);
        // Good feedback does not take it out of fault; a reset does.
        for _ in 0..10 * c.ready_cycles {
            assert_eq!(s.step(&good(0.0), &c).state, State::Fault);
        }
        reset_to_init(&mut s, &c);
        assert_eq!(s.step(&good(0.0), &c).state, State::Ready);
    }

    #[test]
    fn init_ready_active() {
        let c = ControlConfig::DEFAULT;
        let mut s = Supervisor::new();
        assert_eq!(s.step(&Observations::default(), &c).state, State::Init);
        let d = s.step(&good(0.0), &c);
        assert_eq!(d.state, State::Ready);
        assert_eq!(d.control_word, ControlWord::HOLD);
        let mut activated = 0;
        for _ in 0..c.ready_cycles {
            activated += s.step(&good(0.0), &c).activated as u32;
        }
        assert_eq!(s.state(), State::Active);
        assert_eq!(activated, 1);
    }

    #[test]
    fn feedback_timeout_after_the_configured_cycles() {
        let c = ControlConfig::DEFAULT;
        let mut s = active(&c);
        for i in 1..=c.feedback_timeout_cycles {
            let d = s.step(&Observations::default(), &c);
            if i < c.feedback_timeout_cycles {
                assert_eq!(d.state, State::Active);
            } else {
                assert_eq!(d.state, State::Fault);
                assert_eq!(d.emcy, Some(EmcyCode::FEEDBACK_TIMEOUT));
                assert_eq!(d.control_word, ControlWord::DISABLED);
                assert!(!d.run_law);
            }
        }
        // Stays in fault, EMCY only once, until reset.
        for _ in 0..10 {
            let d = s.step(&good(0.0), &c);
            assert_eq!((d.state, d.emcy), (State::Fault, None));
        }
        reset_to_init(&mut s, &c);
    }

    #[test]
    fn each_fault_cause_has_its_code() {
        let c = ControlConfig::DEFAULT;
        let cases = [
            (good(c.position_limit_m * 1.1), EmcyCode::POSITION_LIMIT),
            (
                Observations {
                    valve_limit: true,
                    ..good(0.0)
                },
                EmcyCode::CURRENT_LIMIT,
            ),
            (
                Observations {
                    valve_fault: true,
                    ..good(0.0)
                },
                EmcyCode::NODE_EMCY_RECEIVED,
            ),
            (
                Observations {
                    node_emcy: true,
                    ..good(0.0)
                },
                EmcyCode::NODE_EMCY_RECEIVED,
            ),
        ];
        for (obs, code) in cases {
            let mut s = active(&c);
            assert_eq!(s.step(&obs, &c).emcy, Some(code));
        }
    }

    #[test]
    fn repeated_overruns_fault_isolated_ones_do_not() {
        let c = ControlConfig::DEFAULT;
        let mut s = active(&c);
        // One overrun every 200 cycles: tolerated indefinitely.
        for i in 0..20_000 {
            let d = s.step(
                &Observations {
                    overrun: i % 200 == 0,
                    ..good(0.0)
                },
                &c,
            );
            assert_eq!(d.state, State::Active);
        }
        let mut faulted = false;
        for _ in 0..c.overrun_fault_count + 1 {
            faulted |= s
                .step(
                    &Observations {
                        overrun: true,
                        ..good(0.0)
                    },
                    &c,
                )
                .emcy
                == Some(EmcyCode::DEADLINE_OVERRUN);
        }
        assert!(faulted);
    }

    #[test]
    fn init_toggles_the_reset_bit_while_the_valve_reports_a_fault() {
        let c = ControlConfig::DEFAULT;
        let mut s = Supervisor::new();
        let faulted = Observations {
            valve_fault: true,
            ..good(0.0)
        };
        let words: [u16; 4] = core::array::from_fn(|_| s.step(&faulted, &c).control_word.0);
        assert_eq!(
            words,
            [ControlWord::RESET_FAULT, 0, ControlWord::RESET_FAULT, 0]
        );
        assert_eq!(s.state(), State::Init);
        assert_eq!(s.step(&good(0.0), &c).state, State::Ready);
    }

    #[test]
    fn shutdown_ramps_then_stops() {
        let c = ControlConfig::DEFAULT;
        let mut s = active(&c);
        let mut last = 1.0;
        let mut cycles = 0;
        loop {
            let d = s.step(
                &Observations {
                    shutdown: true,
                    ..good(0.0)
                },
                &c,
            );
            cycles += 1;
            assert!(d.current_scale <= last);
            last = d.current_scale;
            if d.state == State::Stopped {
                assert_eq!(d.control_word, ControlWord::DISABLED);
                break;
            }
        }
        assert_eq!(cycles, (c.ramp_down_s * c.loop_hz) as u32);
    }
}
