//! The bus the identification runs on, behind one small trait, and the
//! loop that drives a [`Session`] over it: SYNC, the answers of that SYNC,
//! the session's command, the next SYNC. [`PairBus`] is the in-process
//! plant behind the codec and the fault layer (`servod identify
//! --simulate`); servod's SocketCAN shell implements the same trait.

use std::time::Duration;

use firmware_model::protocol::{ControlWord, Message, SyncCounter};
use firmware_model::rig_file::RigFile;
use thiserror::Error;

use super::session::{Feedback, Progress, Session, SessionError, TestRecord, SAFE_COMMAND};
use crate::fault_config::FaultConfig;
use crate::node::{Clock, NodeConfig, NodeError};
use crate::pair::{Pair, Sender};

/// One SYNC cycle's worth of bus, as the identification's master sees it.
pub trait CycleBus {
    /// The bus's error.
    type Error: std::error::Error + Send + Sync + 'static;
    /// Sends the SYNC and returns what the nodes answered to it within the
    /// cycle's receive window.
    fn sync(&mut self) -> Result<Feedback, Self::Error>;
    /// Sends this cycle's `valve_command` and waits until the next SYNC is
    /// due.
    fn command(&mut self, control_word: ControlWord, current_a: f64) -> Result<(), Self::Error>;
}

/// Why a run stopped.
#[derive(Debug, Error)]
pub enum RunError<E: std::error::Error + 'static> {
    /// The session stopped (a limit, a fault, a silent sensor); the safe
    /// state has been commanded.
    #[error("{0}; the valve was put in the safe state (HOLD, 0 A)")]
    Session(#[source] SessionError),
    /// The bus failed.
    #[error("the bus failed: {0}")]
    Bus(#[source] E),
}

/// Cycles of the safe state sent after a run, ended or aborted.
pub const SAFE_CYCLES: u32 = 3;

/// Runs `session` on `bus` to its end, calling `progress` every cycle;
/// returns the records. On any error the safe state is sent (as far as the
/// bus still works) before the error is returned.
pub fn run<B: CycleBus>(
    bus: &mut B,
    mut session: Session,
    mut progress: impl FnMut(Progress),
) -> Result<Vec<TestRecord>, RunError<B::Error>> {
    let result = loop {
        let feedback = match bus.sync() {
            Ok(f) => f,
            Err(e) => break Err(RunError::Bus(e)),
        };
        match session.on_cycle(&feedback) {
            Ok(Some(c)) => {
                if let Err(e) = bus.command(c.control_word, c.current_a) {
                    break Err(RunError::Bus(e));
                }
            }
            Ok(None) => break Ok(()),
            Err(e) => break Err(RunError::Session(e)),
        }
        progress(session.progress());
    };
    for _ in 0..SAFE_CYCLES {
        // Best effort: a bus that failed may fail again; the first error
        // is the one reported.
        if bus.sync().is_err()
            || bus
                .command(SAFE_COMMAND.control_word, SAFE_COMMAND.current_a)
                .is_err()
        {
            break;
        }
    }
    result.map(|()| session.into_records())
}

/// The in-process bus: the nodes of the true rig behind the fault layer in
/// an open-loop [`Pair`] on simulated time (the nodes' clock advancing one
/// SYNC period per SYNC), the frames through the codec as on a real bus.
#[derive(Debug)]
pub struct PairBus {
    pair: Pair,
    period: Duration,
    counter: Option<SyncCounter>,
}

/// The in-process bus never fails.
#[derive(Debug, Error)]
#[error("the simulated bus cannot fail")]
pub enum Never {}

impl PairBus {
    /// The true rig `file` with `faults`, at the SYNC period `period_s`.
    pub fn new(file: &RigFile, faults: FaultConfig, period_s: f64) -> Result<PairBus, NodeError> {
        let config = NodeConfig {
            clock: Clock::Sync { period_s },
            ..NodeConfig::default()
        };
        let pair = Pair::open_loop_rig(config, file, faults)?;
        Ok(PairBus {
            pair,
            period: Duration::from_secs_f64(period_s),
            counter: None,
        })
    }

    /// The pair (what went on the bus in the last cycle is in its log).
    pub fn pair(&self) -> &Pair {
        &self.pair
    }

    /// Simulated time, s.
    pub fn sim_time_s(&self) -> f64 {
        self.pair.nodes.sim_time_s()
    }
}

impl CycleBus for PairBus {
    type Error = Never;

    fn sync(&mut self) -> Result<Feedback, Never> {
        self.pair.log.clear();
        self.pair.samples.clear();
        let counter = self.pair.inject_sync();
        self.counter = Some(counter);
        let mut feedback = Feedback::default();
        for (_, message) in self.pair.messages_from(Sender::Nodes) {
            match message {
                Message::ActuatorPosition(p) if p.sync_counter == counter => {
                    feedback.position_m = Some(p.position_m);
                }
                Message::ValveStatus(s) if s.sync_counter == counter => {
                    feedback.valve = Some(s.status_word.state());
                }
                Message::ValveFeedbackFd(f) if f.status.sync_counter == counter => {
                    feedback.valve = Some(f.status.status_word.state());
                }
                _ => {}
            }
        }
        Ok(feedback)
    }

    fn command(&mut self, control_word: ControlWord, current_a: f64) -> Result<(), Never> {
        if let Some(counter) = self.counter {
            self.pair.inject_command(counter, control_word, current_a);
        }
        self.pair.drive_for(self.period);
        Ok(())
    }
}
