//! The two sides of the bus in one process, on simulated time, without
//! threads: servod's real [`Controller`] against the real valve and sensor
//! [`Node`] behind the real [`FaultLayer`], as quinn-proto's `Pair` runs a
//! client against a server. Deterministic: the same inputs give the same
//! frames, bit for bit.
//!
//! ```text
//!   Controller ──SYNC, valve_command──►┌─────┐──► Node ──► FaultLayer ──┐
//!   (cycle as servod's rt thread)      │ bus │                          │
//!        ▲ ◄──── feedback, EMCY, heartbeats ──────────────────────────────┘
//!        └ begin_cycle at k·T, end_cycle when the feedback is in or at k·T + f·T
//! ```
//!
//! * **The controller's shell** is that of `servod run` (`daemon/src/run/rt.rs`):
//!   cycle k begins at `first_sync_at + k·T` (`Controller::begin_cycle(k)`, the
//!   SYNC goes on the bus); every frame that reaches it goes to
//!   `Controller::on_frame`; the cycle ends (`Controller::end_cycle`, its
//!   frames go on the bus) as soon as the position and the valve status of
//!   cycle k are in, or at the receive deadline `k·T + f·T`. Computing takes
//!   no simulated time, so no cycle overruns. After `stopped` no further
//!   cycle begins. A `ReferenceSource::External` controller gets no samples
//!   (`end_cycle(false, None)`): use `Program` or `Bus` references.
//! * **The nodes' shell** is that of `hil-sim` (`src/can.rs`): every frame
//!   that passes the nodes' receive filter ([`Node::receive_ids`]) goes to
//!   [`Node::on_frame`], what they answer goes through
//!   [`FaultLayer::handle`] onto the bus, and [`Node::on_tick`] and the fault
//!   layer's timer run at their `poll_timeout`s.
//! * **The bus** ([`BusTiming`]) is either instant, or classic CAN or CAN FD
//!   (the cycle's frames with bit-rate switching) at a bit rate: one frame
//!   at a time, each occupying the bus for its worst-case
//!   stuffed length (`protocol::bus_load::frame_bits`); each sender's frames leave in the
//!   order it sent them (a SocketCAN transmit queue is FIFO), and when the
//!   bus falls idle the lowest id among the senders' first frames wins the
//!   arbitration. At 1 Mbit/s the
//!   SYNC takes 65 µs and the valve's command reaches it about 0.4 ms after
//!   the SYNC, as on the real bus. Error frames take no bus time.
//!
//! [`Pair::step`] handles the next event (the earliest of: a frame done on
//! the wire, a node or fault timer, the controller's next SYNC or receive
//! deadline); [`Pair::drive_until`] steps until a time or a predicate;
//! [`Pair::run_cycle`] until the controller has ended one more cycle.
//!
//! An **open-loop** pair ([`Pair::open_loop`]) has no controller: what
//! reaches the nodes is what a test puts on the bus with [`Pair::inject`]
//! (as `cansend` would), e.g. a SYNC and a command of its choosing in
//! [`Pair::open_loop_cycle`]. The node tests and `hil-sim bench` use it.

mod bus;
mod open_loop;

use std::time::Duration;

use firmware_model::control::cycle::{Controller, CycleOutput};
use firmware_model::control::supervisor::State;
use firmware_model::protocol::{Codec, SyncCounter};

use crate::faults::{FaultLayer, WireFrame};

use bus::Wire;
pub use bus::{BusTiming, Sender, Transmission};

use crate::node::{Node, Output, SyncSample};

/// The pair's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairConfig {
    /// The bus.
    pub bus: BusTiming,
    /// The controller's receive window as a fraction of its period, in
    /// (0, 1) (servod's `realtime.receive_deadline_fraction`).
    pub receive_window_fraction: f64,
    /// When the controller's first cycle begins (servod: one period after
    /// the loop starts).
    pub first_sync_at: Duration,
}

impl Default for PairConfig {
    /// servod's defaults: 1 Mbit/s, a window of 0.6 periods, the first SYNC
    /// at 1 ms.
    fn default() -> Self {
        PairConfig {
            bus: BusTiming::DEFAULT,
            receive_window_fraction: 0.6,
            first_sync_at: Duration::from_millis(1),
        }
    }
}

/// What [`Pair::step`] handled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// A frame finished on the wire and reached the other side(s).
    Delivered(Transmission),
    /// The nodes' timer: heartbeats, the wall-clock receive timeout.
    NodesTimer,
    /// The fault layer's timer: delayed frames released.
    FaultsTimer,
    /// The controller began a cycle: its SYNC is on the bus.
    CycleBegan,
    /// The controller's receive deadline ended a cycle without complete
    /// feedback.
    ReceiveDeadline,
}

/// The controller's cycle, as servod's real-time thread runs it.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Asleep until the next SYNC.
    Waiting { next_sync: Duration },
    /// SYNC sent; receiving until the feedback is in or `deadline`.
    Receiving {
        deadline: Duration,
        next_sync: Duration,
    },
    /// The controller reached `stopped` (or there is none).
    Stopped,
}

/// Counts of the pair itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PairCounters {
    /// Cycles the controller ended.
    pub cycles: u64,
    /// Error frames that reached the controller (servod counts them as
    /// `bus_errors`).
    pub bus_errors: u64,
    /// Frames on the bus, all senders.
    pub frames: u64,
}

/// One controller cycle as [`Pair::run_cycle`] returns it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cycle {
    /// What the controller returned from `end_cycle`.
    pub output: CycleOutput,
    /// What the nodes sampled at this cycle's SYNC (the true plant state),
    /// if the SYNC reached them.
    pub sample: Option<SyncSample>,
}

/// Controller, bus and nodes in one process. See the module docs.
#[derive(Debug, Clone)]
pub struct Pair {
    /// servod's controller; `None` in an open-loop pair.
    pub controller: Option<Controller>,
    /// The valve and sensor nodes.
    pub nodes: Node,
    /// The fault layer in front of them.
    pub faults: FaultLayer,
    /// Simulated time (the monotonic clock both shells would read).
    pub now: Duration,
    /// Bus and timing.
    pub config: PairConfig,
    /// The codec of the configured node ids (for decoding [`Pair::log`]).
    pub codec: Codec,
    /// Every frame put on the bus, in order (while [`Pair::keep`]).
    pub log: Vec<Transmission>,
    /// The nodes' sample at each SYNC (while [`Pair::keep`]).
    pub samples: Vec<SyncSample>,
    /// Each cycle's controller output (while [`Pair::keep`]).
    pub cycles: Vec<CycleOutput>,
    /// Whether to keep `log`, `samples` and `cycles` (off for long runs and
    /// benchmarks).
    pub keep: bool,
    /// Counts.
    pub counters: PairCounters,
    phase: Phase,
    /// The SYNC slot k of the controller's next cycle.
    slot: u64,
    wire: Wire,
    answers: Vec<WireFrame>,
    last_sample: Option<SyncSample>,
    last_cycle: Option<CycleOutput>,
    tool_counter: SyncCounter,
}

/// Where [`Pair::drive_until`] stops: an absolute simulated time (a
/// [`Duration`]), a predicate on the pair (`FnMut(&Pair) -> bool`), or both
/// as `(predicate, time)`, whichever comes first.
pub trait Until {
    /// Whether to stop now.
    fn reached(&mut self, pair: &Pair) -> bool;
    /// The time not to pass, if any.
    fn deadline(&self) -> Option<Duration>;
}

impl Until for Duration {
    fn reached(&mut self, pair: &Pair) -> bool {
        pair.now >= *self
    }
    fn deadline(&self) -> Option<Duration> {
        Some(*self)
    }
}

impl<F: FnMut(&Pair) -> bool> Until for F {
    fn reached(&mut self, pair: &Pair) -> bool {
        self(pair)
    }
    fn deadline(&self) -> Option<Duration> {
        None
    }
}

impl<F: FnMut(&Pair) -> bool> Until for (F, Duration) {
    fn reached(&mut self, pair: &Pair) -> bool {
        (self.0)(pair)
    }
    fn deadline(&self) -> Option<Duration> {
        Some(self.1)
    }
}

impl Pair {
    /// The controller against the nodes, at simulated time 0; the nodes'
    /// boot-up messages go on the bus. The nodes must have been built at
    /// `now` = 0 and share the controller's node ids.
    pub fn new(
        controller: Controller,
        nodes: Node,
        faults: FaultLayer,
        config: PairConfig,
    ) -> Pair {
        let mut pair = Pair::open_loop(nodes, faults, config);
        pair.controller = Some(controller);
        pair.phase = Phase::Waiting {
            next_sync: config.first_sync_at,
        };
        pair
    }

    /// The nodes alone: SYNCs and commands come from [`Pair::inject`].
    pub fn open_loop(nodes: Node, faults: FaultLayer, config: PairConfig) -> Pair {
        let codec = *nodes.codec();
        let mut pair = Pair {
            controller: None,
            nodes,
            faults,
            now: Duration::ZERO,
            config,
            codec,
            log: Vec::new(),
            samples: Vec::new(),
            cycles: Vec::new(),
            keep: true,
            counters: PairCounters::default(),
            phase: Phase::Stopped,
            slot: 0,
            wire: Wire::new(config.bus, codec),
            answers: Vec::with_capacity(16),
            last_sample: None,
            last_cycle: None,
            tool_counter: SyncCounter::FIRST,
        };
        let out = pair.nodes.on_tick(pair.now);
        pair.nodes_answered(out);
        pair.wire.start_next(pair.now);
        pair
    }

    /// The controller (panics in an open-loop pair: a mistake of the test).
    pub fn controller(&self) -> &Controller {
        match &self.controller {
            Some(c) => c,
            None => panic!("Pair::controller: an open-loop pair has no controller"),
        }
    }

    /// The controller, mutably (panics in an open-loop pair).
    pub fn controller_mut(&mut self) -> &mut Controller {
        match &mut self.controller {
            Some(c) => c,
            None => panic!("Pair::controller_mut: an open-loop pair has no controller"),
        }
    }

    /// The last cycle the controller ended.
    pub fn last_cycle(&self) -> Option<&CycleOutput> {
        self.last_cycle.as_ref()
    }

    /// The nodes' last SYNC sample.
    pub fn last_sample(&self) -> Option<&SyncSample> {
        self.last_sample.as_ref()
    }

    /// When the next event is due, and which.
    fn next_event(&self) -> (Duration, Next) {
        let mut next = (self.nodes.poll_timeout().max(self.now), Next::NodesTimer);
        let mut consider = |t: Duration, what: Next| {
            if t < next.0 {
                next = (t, what);
            }
        };
        if let Some(t) = self.faults.poll_timeout() {
            consider(t.max(self.now), Next::FaultsTimer);
        }
        if let Some(t) = self.wire.done_at() {
            consider(t, Next::Wire);
        }
        match self.phase {
            Phase::Waiting { next_sync } => consider(next_sync.max(self.now), Next::Sync),
            Phase::Receiving { deadline, .. } => consider(deadline.max(self.now), Next::Deadline),
            Phase::Stopped => {}
        }
        next
    }

    /// Handles the next event, advancing [`Pair::now`] to it.
    pub fn step(&mut self) -> Event {
        let (at, what) = self.next_event();
        self.now = at;
        let event = match what {
            Next::NodesTimer => {
                let out = self.nodes.on_tick(self.now);
                self.nodes_answered(out);
                Event::NodesTimer
            }
            Next::FaultsTimer => {
                self.nodes_answered(Output::default());
                Event::FaultsTimer
            }
            Next::Wire => self.deliver(),
            Next::Sync => {
                self.begin_cycle();
                Event::CycleBegan
            }
            Next::Deadline => {
                self.end_cycle();
                Event::ReceiveDeadline
            }
        };
        self.wire.start_next(self.now);
        event
    }

    /// Steps until `until` holds (see [`Until`]); returns whether it held
    /// (false: its time limit passed first; [`Pair::now`] is then that
    /// limit). A predicate without a time limit that never holds runs
    /// forever.
    pub fn drive_until(&mut self, mut until: impl Until) -> bool {
        loop {
            if until.reached(self) {
                return true;
            }
            let limit = until.deadline();
            if limit.is_some_and(|t| self.next_event().0 > t) {
                if let Some(t) = limit {
                    self.now = self.now.max(t);
                }
                return until.reached(self);
            }
            self.step();
        }
    }

    /// Lets `dt` of simulated time pass (every event due by then handled).
    pub fn drive_for(&mut self, dt: Duration) {
        let end = self.now + dt;
        while self.next_event().0 <= end {
            self.step();
        }
        self.now = end;
    }

    /// Drives until the controller has ended one more cycle; `None` when it
    /// cannot (open loop, or stopped).
    pub fn run_cycle(&mut self) -> Option<Cycle> {
        self.controller.as_ref()?;
        let before = self.counters.cycles;
        while self.counters.cycles == before {
            if self.phase == Phase::Stopped {
                return None;
            }
            self.step();
        }
        let output = self.last_cycle?;
        let sample = self
            .last_sample
            .filter(|s| s.sync_counter.get() == output.record.sync_counter);
        Some(Cycle { output, sample })
    }

    fn queue(&mut self, from: Sender, frame: WireFrame) {
        let sent = Transmission {
            at: self.now,
            from,
            frame,
        };
        self.counters.frames += 1;
        if self.keep {
            self.log.push(sent);
        }
        self.wire.queue(sent);
    }

    /// The frame on the wire is done: every other side receives it.
    fn deliver(&mut self) -> Event {
        let Some(sent) = self.wire.take_done() else {
            return Event::NodesTimer;
        };
        if sent.from != Sender::Nodes {
            if let WireFrame::Data(frame) = sent.frame {
                if self.nodes.receive_ids().contains(&frame.id()) {
                    let out = self.nodes.on_frame(self.now, &frame);
                    self.nodes_answered(out);
                }
            }
        }
        if sent.from != Sender::Controller {
            self.deliver_to_controller(sent.frame);
        }
        Event::Delivered(sent)
    }

    fn deliver_to_controller(&mut self, frame: WireFrame) {
        let Some(controller) = self.controller.as_mut() else {
            return;
        };
        match frame {
            WireFrame::Data(f) => controller.on_frame(f.id(), f.data()),
            WireFrame::Error(_) => self.counters.bus_errors += 1,
        }
        if matches!(self.phase, Phase::Receiving { .. }) && controller.feedback_complete() {
            self.end_cycle();
        }
    }

    /// What the nodes answered, through the faults, onto the bus.
    fn nodes_answered(&mut self, out: Output) {
        let mut answers = std::mem::take(&mut self.answers);
        answers.clear();
        self.faults.handle(
            self.now,
            self.nodes.sim_time_s(),
            out.frames(),
            &mut answers,
        );
        while let Some(reset) = self.faults.node_reset_due(self.nodes.sim_time_s()) {
            let boot = self.nodes.power_reset(self.now, &reset);
            let sim_time_s = self.nodes.sim_time_s();
            self.faults
                .handle(self.now, sim_time_s, boot.frames(), &mut answers);
        }
        while let Some(change) = self.faults.rig_change_due(self.nodes.sim_time_s()) {
            self.nodes.change_rig(&change);
        }
        for &frame in &answers {
            self.queue(Sender::Nodes, frame);
        }
        self.answers = answers;
        if let Some(s) = out.sample {
            self.last_sample = Some(s);
            if self.keep {
                self.samples.push(s);
            }
        }
    }

    fn begin_cycle(&mut self) {
        let Phase::Waiting { next_sync } = self.phase else {
            return;
        };
        let Some(controller) = self.controller.as_mut() else {
            // Taken away by the test: servod's process is gone.
            self.phase = Phase::Stopped;
            return;
        };
        let period = Duration::from_secs_f64(controller.config().period_s());
        let window = period.mul_f64(self.config.receive_window_fraction);
        let sync = controller.begin_cycle(self.slot);
        self.slot += 1;
        self.phase = Phase::Receiving {
            deadline: self.now + window,
            next_sync: next_sync + period,
        };
        self.queue(Sender::Controller, WireFrame::Data(sync));
    }

    fn end_cycle(&mut self) {
        let Phase::Receiving { next_sync, .. } = self.phase else {
            return;
        };
        let Some(controller) = self.controller.as_mut() else {
            self.phase = Phase::Stopped;
            return;
        };
        // Computing takes no simulated time, so no cycle overruns. (Into
        // a local: the count of tools/bench-cycle-cost covers what the
        // real-time thread runs, which keeps its output from cycle to
        // cycle.)
        let mut out = CycleOutput::NONE;
        controller.end_cycle_into(false, None, &mut out);
        self.phase = if out.state == State::Stopped {
            Phase::Stopped
        } else {
            Phase::Waiting { next_sync }
        };
        for frame in out.frames.iter().flatten() {
            self.queue(Sender::Controller, WireFrame::Data(*frame));
        }
        self.counters.cycles += 1;
        self.last_cycle = Some(out);
        if self.keep {
            self.cycles.push(out);
        }
    }
}

/// The kinds of event, in the order they are handled when due together.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Next {
    NodesTimer,
    FaultsTimer,
    Wire,
    Sync,
    Deadline,
}
