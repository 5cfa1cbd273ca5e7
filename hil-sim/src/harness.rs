//! A two-node harness without CAN: a minimal controller (SYNC producer and
//! command sender) wired to the [`Node`] through the [`FaultLayer`], on a
//! simulated wall clock. Deterministic; used by the tests and the
//! benchmark.

use std::time::Duration;

use firmware_model::protocol::{
    Codec, ControlWord, Frame, Message, ParseError, SyncCounter, SyncObject, ValveCommand,
};
use firmware_model::rig_file::RigFile;

use crate::fault_config::FaultConfig;
use crate::faults::{FaultLayer, WireFrame};
use crate::node::{Node, NodeConfig, NodeError, SyncSample};

/// What the controller side saw on the bus, with the wall time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Received {
    /// Wall time the frame went out.
    pub at: Duration,
    /// The frame.
    pub frame: WireFrame,
}

impl Received {
    /// The frame decoded, if it is a valid data frame.
    pub fn decode(&self, codec: &Codec) -> Option<Result<Message, ParseError>> {
        match self.frame {
            WireFrame::Data(f) => Some(codec.parse(f.id(), f.data())),
            WireFrame::Error(_) => None,
        }
    }
}

/// Controller + bus + nodes in one process.
#[derive(Debug, Clone)]
pub struct Harness {
    /// The nodes under test.
    pub node: Node,
    /// The fault layer in front of them.
    pub faults: FaultLayer,
    /// The simulated wall clock.
    pub now: Duration,
    /// The controller's codec.
    pub codec: Codec,
    /// The counter of the next SYNC.
    pub next_counter: SyncCounter,
    /// Everything the nodes sent, in order.
    pub received: Vec<Received>,
    /// The samples the node took at each SYNC.
    pub samples: Vec<SyncSample>,
    /// Whether to keep `received` and `samples` (off for benchmarks).
    pub keep: bool,
    wire: Vec<WireFrame>,
}

impl Harness {
    /// Nodes built from `file` and `config` at wall time 0, without
    /// faults; the boot-up messages are sent.
    pub fn new(config: NodeConfig, file: &RigFile) -> Result<Harness, NodeError> {
        Self::with_faults(config, file, FaultConfig::NONE)
    }

    /// As [`Harness::new`] with the fault configuration `faults`.
    pub fn with_faults(
        config: NodeConfig,
        file: &RigFile,
        faults: FaultConfig,
    ) -> Result<Harness, NodeError> {
        let node = Node::new(config, file, Duration::ZERO)?;
        let mut h = Harness {
            faults: FaultLayer::new(faults, config.nodes),
            codec: Codec::new(config.nodes),
            node,
            now: Duration::ZERO,
            next_counter: SyncCounter::FIRST,
            received: Vec::new(),
            samples: Vec::new(),
            keep: true,
            wire: Vec::with_capacity(16),
        };
        let out = h.node.on_tick(h.now);
        h.deliver(out);
        Ok(h)
    }

    fn deliver(&mut self, out: crate::node::Output) {
        self.wire.clear();
        let sim = self.node.sim_time_s();
        self.faults
            .handle(self.now, sim, out.frames(), &mut self.wire);
        if self.keep {
            let now = self.now;
            self.received
                .extend(self.wire.iter().map(|&frame| Received { at: now, frame }));
            if let Some(s) = out.sample {
                self.samples.push(s);
            }
        }
    }

    /// Delivers a raw frame to the nodes now; returns how many frames they
    /// (through the faults) sent in response.
    pub fn send(&mut self, frame: &Frame) -> usize {
        let out = self.node.on_frame(self.now, frame);
        self.deliver(out);
        self.wire.len()
    }

    /// Sends a SYNC with the next counter, and returns that counter.
    pub fn sync(&mut self) -> SyncCounter {
        let counter = self.next_counter;
        self.next_counter = counter.next();
        let frame = self.emit(&Message::Sync(SyncObject { counter }));
        self.send(&frame);
        counter
    }

    /// Sends a `valve_command` for the cycle of SYNC `counter`.
    pub fn command(&mut self, counter: SyncCounter, control_word: ControlWord, current_a: f64) {
        let frame = self.emit(&Message::ValveCommand(ValveCommand {
            control_word,
            current_setpoint_a: current_a,
            sync_counter: counter,
        }));
        self.send(&frame);
    }

    /// One control cycle: SYNC, then (if `command` is given) the command
    /// with that counter, then the clock runs for `period`.
    pub fn cycle(&mut self, command: Option<(ControlWord, f64)>, period: Duration) -> SyncCounter {
        let counter = self.sync();
        if let Some((word, current_a)) = command {
            self.command(counter, word, current_a);
        }
        self.advance(period);
        counter
    }

    /// Lets `dt` of wall time pass, calling the nodes' and the faults'
    /// timers when they are due.
    pub fn advance(&mut self, dt: Duration) {
        let end = self.now + dt;
        loop {
            let mut next = self.node.poll_timeout();
            if let Some(t) = self.faults.poll_timeout() {
                next = next.min(t);
            }
            if next > end {
                break;
            }
            self.now = self.now.max(next);
            let out = self.node.on_tick(self.now);
            self.deliver(out);
        }
        self.now = end;
    }

    fn emit(&self, message: &Message) -> Frame {
        // The harness emits SYNCs and commands only; a command the codec
        // rejects (a current beyond ±1 A, NaN) is a mistake in the test
        // that drives it, and panics with the codec's reason.
        match self.codec.emit(message) {
            Ok(frame) => frame,
            Err(e) => panic!("harness: cannot emit {message:?}: {e}"),
        }
    }

    /// The decoded data frames received so far (malformed ones skipped).
    pub fn messages(&self) -> Vec<(Duration, Message)> {
        self.received
            .iter()
            .filter_map(|r| match r.decode(&self.codec) {
                Some(Ok(m)) => Some((r.at, m)),
                _ => None,
            })
            .collect()
    }
}
