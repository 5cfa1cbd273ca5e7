//! The identification as a sans-IO state machine, one call per SYNC cycle:
//! the cycle's feedback in (position from the sensor's `actuator_position`,
//! the valve's state from `valve_status`), the cycle's command out.
//!
//! ```text
//! enable ─► hold (closed loop, P law) ─► quiet (0 A, 3 cycles) ─► test (open loop) ─┐
//!             ▲                                                                  │
//!             └──────────────────────────── next test ◄──────────────────────────┘
//! ```
//!
//! After the last test the hold brings the piston back to mid-stroke, and
//! the session ends.
//!
//! Every cycle it checks the feedback: a missing position (the sensor
//! silent for [`MAX_MISSING_CYCLES`]), a valve in FAULT, or a position
//! beyond the limit ends the session with an error that names the test;
//! the shell then commands the safe state ([`SAFE_COMMAND`]: HOLD, 0 A).

use firmware_model::protocol::{ControlWord, Message, SyncCounter, ValveState};
use firmware_model::rig_file::RigFile;
use thiserror::Error;

use super::plan::{Plan, Test};
use firmware_model::analysis::transfer_function::no_dither_gain_per_s;

/// What one cycle brought back.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Feedback {
    /// `actuator_position` of this SYNC, m.
    pub position_m: Option<f64>,
    /// The valve's state from `valve_status` of this SYNC.
    pub valve: Option<ValveState>,
}

impl Feedback {
    /// Takes `message` if it is this cycle's (SYNC `counter`) position or
    /// valve state: `actuator_position`, `valve_status` or, in FD mode,
    /// `valve_feedback_fd`; anything else (another cycle's, another
    /// message) is left.
    pub fn take(&mut self, message: &Message, counter: SyncCounter) {
        match message {
            Message::ActuatorPosition(p) if p.sync_counter == counter => {
                self.position_m = Some(p.position_m);
            }
            Message::ValveStatus(s) if s.sync_counter == counter => {
                self.valve = Some(s.status_word.state());
            }
            Message::ValveFeedbackFd(f) if f.status.sync_counter == counter => {
                self.valve = Some(f.status.status_word.state());
            }
            _ => {}
        }
    }

    /// Both the position and the valve state are in.
    pub fn is_complete(&self) -> bool {
        self.position_m.is_some() && self.valve.is_some()
    }
}

/// The command of one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Control word.
    pub control_word: ControlWord,
    /// Current setpoint, A (whole µA, as the codec carries it).
    pub current_a: f64,
}

/// The safe state: HOLD with zero current (the spool centred, the piston
/// stopped).
pub const SAFE_COMMAND: Command = Command {
    control_word: ControlWord::HOLD,
    current_a: 0.0,
};

/// Consecutive cycles without a position before the session gives up.
pub const MAX_MISSING_CYCLES: u32 = 3;

/// Cycles the valve has to become ACTIVE.
pub const ENABLE_CYCLES: u32 = 50;

/// Zero-current cycles between the hold and a test.
pub const QUIET_CYCLES: u32 = 3;

/// Why the session stopped. Each names the test (or the hold before it).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SessionError {
    /// No position feedback.
    #[error("{during}: no actuator_position from the sensor for {cycles} cycles (sensor silent?)")]
    SensorSilent {
        /// Where.
        during: String,
        /// Cycles without it.
        cycles: u32,
    },
    /// The valve reported FAULT.
    #[error("{during}: the valve reports FAULT")]
    ValveFault {
        /// Where.
        during: String,
    },
    /// The valve did not become ACTIVE.
    #[error("the valve did not become ACTIVE within {cycles} cycles (last state {state:?})")]
    NotActive {
        /// Cycles waited.
        cycles: u32,
        /// Its last state.
        state: Option<ValveState>,
    },
    /// The piston left the limits.
    #[error(
        "{during}: the piston is at {position_m} m, {offset_m} m from mid-stroke, beyond the \
         position limit {limit_m} m"
    )]
    PositionLimit {
        /// Where.
        during: String,
        /// Position, m.
        position_m: f64,
        /// Offset from mid, m.
        offset_m: f64,
        /// Limit, m.
        limit_m: f64,
    },
    /// The hold did not settle.
    #[error(
        "{during}: the hold did not settle within {timeout_s} s (error {error_m} m, tolerance \
         {tolerance_m} m)"
    )]
    HoldTimeout {
        /// Where.
        during: String,
        /// Timeout, s.
        timeout_s: f64,
        /// Last error, m.
        error_m: f64,
        /// Tolerance, m.
        tolerance_m: f64,
    },
}

/// One test as run: the commands and the positions.
#[derive(Debug, Clone, PartialEq)]
pub struct TestRecord {
    /// The test.
    pub test: Test,
    /// Positions at the SYNC before each command and after the last
    /// (`cycles + 1` values), m; NaN where the frame was missing.
    pub positions_m: Vec<f64>,
    /// Currents commanded, one per cycle, A.
    pub currents_a: Vec<f64>,
    /// For each command, the time from its cycle's sample (the SYNC at the
    /// nodes) to the command taking effect, s: 0 where the nodes apply a
    /// command to the whole cycle of its SYNC (hil-sim's `--clock sync`),
    /// the bus latency on a wall-clock rig.
    pub command_delays_s: Vec<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Enable { cycles: u32 },
    Hold { cycles: u32, settled: u32 },
    Quiet { cycles: u32 },
    Run { cycle: u32 },
    Done,
}

/// Where the session is, for a progress display.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    /// Index of the current test.
    pub test: usize,
    /// Number of tests.
    pub tests: usize,
    /// Test cycles run so far (all tests).
    pub test_cycles_done: u64,
    /// Test cycles of the whole plan.
    pub test_cycles_total: u64,
}

/// The state machine. See the module docs.
#[derive(Debug, Clone)]
pub struct Session {
    plan: Plan,
    phase: Phase,
    test: usize,
    missing: u32,
    hold_gain_a_per_m: f64,
    hold_current_a: f64,
    records: Vec<TestRecord>,
    done_cycles: u64,
    /// The last command returned was a test's: its delay goes in its record.
    awaiting_delay: bool,
}

/// `current_a` rounded to whole µA, as `valve_command` carries it, so
/// that what is recorded is what the valve applies.
fn quantized(current_a: f64) -> f64 {
    (current_a * 1e6).round() / 1e6
}

impl Session {
    /// A session for `plan` on the rig described (as far as it is known) by
    /// `prior`, whose K_v (Eq. 15) and pilot gain set the hold's gain.
    pub fn new(plan: Plan, prior: &RigFile) -> Session {
        let k_i = prior.hydraulics.spool_stroke_m / prior.pilot.rated_current_a;
        let k_v = no_dither_gain_per_s(&prior.hydraulics);
        let hold_gain_a_per_m = plan.settings.hold_gain_per_s / (k_v * k_i);
        Session {
            hold_current_a: prior.pilot.rated_current_a.min(plan.settings.max_current_a),
            plan,
            phase: Phase::Enable { cycles: 0 },
            test: 0,
            missing: 0,
            hold_gain_a_per_m,
            records: Vec::new(),
            done_cycles: 0,
            awaiting_delay: false,
        }
    }

    /// The plan.
    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// Whether every test has run.
    pub fn is_done(&self) -> bool {
        self.phase == Phase::Done
    }

    /// The progress.
    pub fn progress(&self) -> Progress {
        Progress {
            test: self.test.min(self.plan.tests.len().saturating_sub(1)),
            tests: self.plan.tests.len(),
            test_cycles_done: self.done_cycles,
            test_cycles_total: self.plan.test_cycles(),
        }
    }

    /// The records of the tests run so far.
    pub fn records(&self) -> &[TestRecord] {
        &self.records
    }

    /// The records, consuming the session.
    pub fn into_records(self) -> Vec<TestRecord> {
        self.records
    }

    fn during(&self) -> String {
        match (self.phase, self.plan.tests.get(self.test)) {
            (Phase::Run { .. }, Some(t)) => format!("test `{}`", t.name()),
            (_, Some(t)) => format!("the hold before test `{}`", t.name()),
            (_, None) => "the hold after the last test".into(),
        }
    }

    /// What the bus reported of the command just sent: the time from the
    /// cycle's sample to its taking effect, s (see
    /// [`TestRecord::command_delays_s`]).
    pub fn command_applied(&mut self, delay_s: f64) {
        if std::mem::take(&mut self.awaiting_delay) {
            if let Some(r) = self.records.last_mut() {
                r.command_delays_s.push(delay_s);
            }
        }
    }

    /// One cycle: this SYNC's feedback in, this cycle's command out, or
    /// `None` when the session is done (the shell then sends
    /// [`SAFE_COMMAND`]).
    pub fn on_cycle(&mut self, feedback: &Feedback) -> Result<Option<Command>, SessionError> {
        let s = &self.plan.settings;
        if let Phase::Enable { cycles } = self.phase {
            if feedback.valve == Some(ValveState::Active) && feedback.position_m.is_some() {
                self.phase = Phase::Hold {
                    cycles: 0,
                    settled: 0,
                };
            } else if cycles >= ENABLE_CYCLES {
                return Err(SessionError::NotActive {
                    cycles,
                    state: feedback.valve,
                });
            } else {
                self.phase = Phase::Enable { cycles: cycles + 1 };
                return Ok(Some(Command {
                    control_word: ControlWord::ACTIVE,
                    current_a: 0.0,
                }));
            }
        }
        if self.phase == Phase::Done {
            return Ok(None);
        }
        if feedback.valve == Some(ValveState::Fault) {
            return Err(SessionError::ValveFault {
                during: self.during(),
            });
        }
        let Some(x) = feedback.position_m else {
            self.missing += 1;
            if self.missing >= MAX_MISSING_CYCLES {
                return Err(SessionError::SensorSilent {
                    during: self.during(),
                    cycles: self.missing,
                });
            }
            // A test is open loop: it goes on, the sample recorded as
            // missing (NaN; the fit and the fundamental skip it). A hold
            // holds still for the cycle.
            if let Phase::Run { cycle } = self.phase {
                let current = self.run_cycle(cycle, f64::NAN);
                return Ok(Some(Command {
                    control_word: ControlWord::ACTIVE,
                    current_a: quantized(current),
                }));
            }
            return Ok(Some(SAFE_COMMAND));
        };
        self.missing = 0;
        let offset = x - s.mid_m;
        if offset.abs() > s.position_limit_m {
            return Err(SessionError::PositionLimit {
                during: self.during(),
                position_m: x,
                offset_m: offset,
                limit_m: s.position_limit_m,
            });
        }
        let current = match self.phase {
            Phase::Hold { cycles, settled } => {
                // Before a test, its start; after the last, mid-stroke.
                let next = self.plan.tests.get(self.test);
                let error = next.map_or(s.mid_m, |t| t.start_m) - x;
                let settled = if error.abs() < s.hold_tolerance_m {
                    settled + 1
                } else {
                    0
                };
                if f64::from(cycles) * s.period_s > s.hold_timeout_s {
                    return Err(SessionError::HoldTimeout {
                        during: self.during(),
                        timeout_s: s.hold_timeout_s,
                        error_m: error,
                        tolerance_m: s.hold_tolerance_m,
                    });
                }
                self.phase = if settled >= s.hold_settled_cycles {
                    if next.is_none() {
                        self.phase = Phase::Done;
                        return Ok(None);
                    }
                    Phase::Quiet { cycles: 0 }
                } else {
                    Phase::Hold {
                        cycles: cycles + 1,
                        settled,
                    }
                };
                (self.hold_gain_a_per_m * error).clamp(-self.hold_current_a, self.hold_current_a)
            }
            Phase::Quiet { cycles } => {
                if cycles + 1 >= QUIET_CYCLES {
                    self.phase = Phase::Run { cycle: 0 };
                    // Invariant: quiet is entered only with a next test.
                    let test = self.plan.tests[self.test];
                    self.records.push(TestRecord {
                        test,
                        positions_m: Vec::with_capacity(test.cycles as usize + 1),
                        currents_a: Vec::with_capacity(test.cycles as usize),
                        command_delays_s: Vec::with_capacity(test.cycles as usize),
                    });
                } else {
                    self.phase = Phase::Quiet { cycles: cycles + 1 };
                }
                0.0
            }
            Phase::Run { cycle } => self.run_cycle(cycle, x),
            Phase::Enable { .. } | Phase::Done => 0.0,
        };
        Ok(Some(Command {
            control_word: ControlWord::ACTIVE,
            current_a: quantized(current),
        }))
    }

    /// A test's cycle: record, then its current (or the next hold's).
    fn run_cycle(&mut self, cycle: u32, x: f64) -> f64 {
        // Invariant: a test runs only after quiet found it.
        let test = self.plan.tests[self.test];
        let Some(record) = self.records.last_mut() else {
            return 0.0;
        };
        record.positions_m.push(x);
        if cycle < test.cycles {
            let current = quantized(test.current_at(cycle));
            record.currents_a.push(current);
            self.awaiting_delay = true;
            self.phase = Phase::Run { cycle: cycle + 1 };
            self.done_cycles += 1;
            current
        } else {
            self.test += 1;
            self.phase = Phase::Hold {
                cycles: 0,
                settled: 0,
            };
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::identify::plan::Settings;

    fn session() -> Session {
        let settings = Settings {
            m_omegas: vec![1.0],
            step_openings: vec![],
            ..Settings::default()
        };
        let plan = Plan::new(&RigFile::FIG11, &settings).unwrap();
        Session::new(plan, &RigFile::FIG11)
    }

    fn active(x: f64) -> Feedback {
        Feedback {
            position_m: Some(x),
            valve: Some(ValveState::Active),
        }
    }

    #[test]
    fn a_valve_that_never_becomes_active_is_reported() {
        let mut s = session();
        let off = Feedback {
            position_m: Some(0.0),
            valve: Some(ValveState::Hold),
        };
        let mut result = Ok(None);
        for _ in 0..=ENABLE_CYCLES {
            result = s.on_cycle(&off);
            if result.is_err() {
                break;
            }
            assert_eq!(
                result.as_ref().unwrap().unwrap().control_word,
                ControlWord::ACTIVE
            );
        }
        let err = result.unwrap_err();
        assert_eq!(
            err,
            SessionError::NotActive {
                cycles: ENABLE_CYCLES,
                state: Some(ValveState::Hold)
            }
        );
    }

    #[test]
    fn a_valve_fault_during_the_hold_names_the_test() {
        let mut s = session();
        s.on_cycle(&active(0.0)).unwrap();
        let fault = Feedback {
            position_m: Some(0.0),
            valve: Some(ValveState::Fault),
        };
        let err = s.on_cycle(&fault).unwrap_err();
        assert_eq!(
            err.to_string(),
            "the hold before test `frequency response at m_omega = 1 (Fig. 12)`: the valve \
             reports FAULT"
        );
    }

    #[test]
    fn a_hold_that_cannot_settle_times_out() {
        let mut s = session();
        let target = s.plan().tests[0].start_m;
        let mut last = Ok(None);
        // The piston never moves (e.g. a seized actuator).
        for _ in 0..3000 {
            last = s.on_cycle(&active(target + 1e-3));
            if last.is_err() {
                break;
            }
        }
        assert!(
            matches!(last, Err(SessionError::HoldTimeout { timeout_s, .. }) if timeout_s == 2.0),
            "{last:?}"
        );
    }

    #[test]
    fn commands_are_whole_microamperes_within_the_limits() {
        let mut s = session();
        let limit = s.plan().settings.max_current_a;
        let target = s.plan().tests[0].start_m;
        for k in 0..500 {
            let x = target + 1e-6 * f64::from(k % 7) / 3.0;
            match s.on_cycle(&active(x)).unwrap() {
                Some(c) => {
                    assert!(c.current_a.abs() <= limit);
                    assert_eq!((c.current_a * 1e6).round() / 1e6, c.current_a);
                }
                None => break,
            }
        }
    }
}
