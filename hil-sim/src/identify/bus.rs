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
use crate::faults::FaultLayer;
use crate::node::{Clock, Node, NodeConfig, NodeError};
use crate::pair::{BusTiming, Event, Pair, PairConfig, Sender};

/// One SYNC cycle's worth of bus, as the identification's master sees it.
pub trait CycleBus {
    /// The bus's error.
    type Error: std::error::Error + Send + Sync + 'static;
    /// Sends the SYNC and returns what the nodes answered to it within the
    /// cycle's receive window.
    fn sync(&mut self) -> Result<Feedback, Self::Error>;
    /// Sends this cycle's `valve_command` and waits until the next SYNC is
    /// due. Returns the time from the cycle's sample (the SYNC at the
    /// nodes) to the command taking effect, s, as far as the bus knows it
    /// (0 for nodes that apply a command to the whole cycle of its SYNC).
    fn command(&mut self, control_word: ControlWord, current_a: f64) -> Result<f64, Self::Error>;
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
            Ok(Some(c)) => match bus.command(c.control_word, c.current_a) {
                Ok(delay_s) => session.command_applied(delay_s),
                Err(e) => break Err(RunError::Bus(e)),
            },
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
/// an open-loop [`Pair`], the frames through the codec as on a real bus.
///
/// * [`PairBus::new`]: the nodes' clock advances one SYNC period per SYNC
///   (`--clock sync`), a command acts on the whole cycle of its SYNC, the
///   bus is instant: deterministic and fastest.
/// * [`PairBus::wall_clock`]: the nodes on wall-clock time (the plant
///   stepped to every frame's arrival), classic CAN at 1 Mbit/s: the SYNC
///   reaches the nodes after its wire time, the master waits the receive
///   window for the answers, and the command acts from its arrival on, as
///   on a rig. The delay from the SYNC's to the command's arrival is
///   measured from the deliveries and returned.
#[derive(Debug)]
pub struct PairBus {
    pair: Pair,
    period: Duration,
    /// `Some(window)`: wall-clock nodes on a timed bus.
    window: Option<Duration>,
    counter: Option<SyncCounter>,
    cycle_start: Duration,
    sync_arrival: Duration,
}

/// The in-process bus never fails.
#[derive(Debug, Error)]
#[error("the simulated bus cannot fail")]
pub enum Never {}

impl PairBus {
    /// The true rig `file` with `faults`, at the SYNC period `period_s`,
    /// nodes on `--clock sync`, instant bus.
    pub fn new(file: &RigFile, faults: FaultConfig, period_s: f64) -> Result<PairBus, NodeError> {
        let config = NodeConfig {
            clock: Clock::Sync { period_s },
            ..NodeConfig::default()
        };
        let pair = Pair::open_loop_rig(config, file, faults)?;
        Ok(PairBus::around(pair, period_s, None))
    }

    /// The true rig on wall-clock nodes and a 1 Mbit/s bus, the answers
    /// awaited for `window_fraction` of a period.
    pub fn wall_clock(
        file: &RigFile,
        faults: FaultConfig,
        period_s: f64,
        window_fraction: f64,
    ) -> Result<PairBus, NodeError> {
        let config = NodeConfig {
            clock: Clock::Wall,
            ..NodeConfig::default()
        };
        let nodes = Node::new(config, file, Duration::ZERO)?;
        let faults = FaultLayer::new(faults, config.nodes);
        let bus = PairConfig {
            bus: BusTiming::DEFAULT,
            ..PairConfig::default()
        };
        let pair = Pair::open_loop(nodes, faults, bus);
        let window = Duration::from_secs_f64(period_s * window_fraction);
        Ok(PairBus::around(pair, period_s, Some(window)))
    }

    fn around(pair: Pair, period_s: f64, window: Option<Duration>) -> PairBus {
        PairBus {
            pair,
            period: Duration::from_secs_f64(period_s),
            window,
            counter: None,
            cycle_start: Duration::ZERO,
            sync_arrival: Duration::ZERO,
        }
    }

    /// The pair (what went on the bus in the last cycle is in its log).
    pub fn pair(&self) -> &Pair {
        &self.pair
    }

    /// Simulated time, s.
    pub fn sim_time_s(&self) -> f64 {
        self.pair.nodes.sim_time_s()
    }

    /// Steps the pair until a frame of the test tool's that decodes as
    /// `what` says has been delivered (it was queued last); returns when.
    /// The frame cannot be lost: the tool's frames pass no fault layer.
    fn delivered(&mut self, what: fn(&Message) -> bool) -> Duration {
        loop {
            if let Event::Delivered(t) = self.pair.step() {
                let decoded = t.decode(&self.pair.codec);
                if t.from == Sender::Tool && matches!(decoded, Some(Ok(m)) if what(&m)) {
                    return self.pair.now;
                }
            }
        }
    }
}

impl CycleBus for PairBus {
    type Error = Never;

    fn sync(&mut self) -> Result<Feedback, Never> {
        self.pair.log.clear();
        self.pair.samples.clear();
        self.cycle_start = self.pair.now;
        let counter = self.pair.inject_sync();
        self.counter = Some(counter);
        if let Some(window) = self.window {
            self.sync_arrival = self.delivered(|m| matches!(m, Message::Sync(_)));
            self.pair.drive_until(self.cycle_start + window);
        }
        let mut feedback = Feedback::default();
        for (_, message) in self.pair.messages_from(Sender::Nodes) {
            feedback.take(&message, counter);
        }
        Ok(feedback)
    }

    fn command(&mut self, control_word: ControlWord, current_a: f64) -> Result<f64, Never> {
        let mut delay_s = 0.0;
        if let Some(counter) = self.counter {
            self.pair.inject_command(counter, control_word, current_a);
            if self.window.is_some() {
                let arrival = self.delivered(|m| {
                    matches!(m, Message::ValveCommand(_) | Message::ValveCommandFd(_))
                });
                delay_s = (arrival - self.sync_arrival).as_secs_f64();
            }
        }
        self.pair.drive_until(self.cycle_start + self.period);
        Ok(delay_s)
    }
}
