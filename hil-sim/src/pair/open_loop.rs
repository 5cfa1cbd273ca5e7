//! The open-loop side of a [`Pair`]: a test puts frames of its choosing on
//! the bus, as `cansend` would, in place of (or beside) the controller.

use std::time::Duration;

use crate::fault_config::FaultConfig;
use firmware_model::protocol::{
    ControlWord, EmitError, Frame, Message, SyncCounter, SyncObject, ValveCommand,
};
use firmware_model::rig_file::RigFile;

use super::{BusTiming, Pair, PairConfig, Sender, Transmission};
use crate::faults::{FaultLayer, WireFrame};
use crate::node::{Node, NodeConfig, NodeError};

impl Pair {
    /// The nodes of `file` (built at time 0 with `config`) behind `faults`,
    /// open loop, on the instant bus: what the node and fault tests use.
    pub fn open_loop_rig(
        config: NodeConfig,
        file: &RigFile,
        faults: FaultConfig,
    ) -> Result<Pair, NodeError> {
        let nodes = Node::new(config, file, Duration::ZERO)?;
        let faults = FaultLayer::new(faults, config.nodes);
        let bus = PairConfig {
            bus: BusTiming::Instant,
            ..PairConfig::default()
        };
        Ok(Pair::open_loop(nodes, faults, bus))
    }

    /// Puts `frame` on the bus now, as a third node would (a test tool,
    /// `cansend`), and handles everything due by now: on the instant bus the
    /// frame and every answer to it have arrived when this returns.
    pub fn inject(&mut self, frame: Frame) {
        self.queue(Sender::Tool, WireFrame::Data(frame));
        self.wire.start_next(self.now);
        self.drive_for(Duration::ZERO);
    }

    /// Encodes `message` with the pair's codec and [`Pair::inject`]s it.
    pub fn inject_message(&mut self, message: &Message) -> Result<Frame, EmitError> {
        let frame = self.codec.emit(message)?;
        self.inject(frame);
        Ok(frame)
    }

    /// Open loop: a SYNC with the next counter of the test tool (1, 2, …,
    /// 240, 1, …), then, if given, a `valve_command` with that counter and
    /// `(control word, current A)`, then `period` of simulated time.
    /// Returns the SYNC's counter. Panics if the command cannot be encoded
    /// (a current beyond the signal's range: a mistake of the test).
    pub fn open_loop_cycle(
        &mut self,
        command: Option<(ControlWord, f64)>,
        period: Duration,
    ) -> SyncCounter {
        let counter = self.inject_sync();
        if let Some((control_word, current_a)) = command {
            self.inject_command(counter, control_word, current_a);
        }
        self.drive_for(period);
        counter
    }

    /// Open loop: injects a `valve_command` (`valve_command_fd` to nodes in
    /// FD mode) for the cycle of SYNC `counter`.
    /// Panics if it cannot be encoded (a current beyond the signal's range,
    /// NaN: a mistake of the test).
    pub fn inject_command(
        &mut self,
        counter: SyncCounter,
        control_word: ControlWord,
        current_a: f64,
    ) {
        let command = ValveCommand {
            control_word,
            current_setpoint_a: current_a,
            sync_counter: counter,
        };
        // Nodes in FD mode take their command as valve_command_fd (no dither).
        let message = command.into_message(self.nodes.config().fd);
        if let Err(e) = self.inject_message(&message) {
            panic!("Pair::inject_command: cannot encode {message:?}: {e}");
        }
    }

    /// Open loop: injects a SYNC with the test tool's next counter and
    /// returns that counter.
    pub fn inject_sync(&mut self) -> SyncCounter {
        let counter = self.tool_counter;
        self.tool_counter = counter.next();
        // Invariant: a SYNC with a counter in 1..=240 always encodes.
        if let Ok(frame) = self.codec.emit(&Message::Sync(SyncObject { counter })) {
            self.inject(frame);
        }
        counter
    }

    /// The decoded data frames `from` sent so far (malformed ones left
    /// out), with the time each was sent.
    pub fn messages_from(&self, from: Sender) -> Vec<(Duration, Message)> {
        self.log
            .iter()
            .filter(|t| t.from == from)
            .filter_map(|t| match t.decode(&self.codec) {
                Some(Ok(m)) => Some((t.at, m)),
                _ => None,
            })
            .collect()
    }

    /// What the nodes have sent so far (through the faults), in order: what
    /// the controller's side receives (while [`Pair::keep`]).
    pub fn received(&self) -> Vec<Transmission> {
        self.sent(Sender::Nodes).copied().collect()
    }

    /// The frames `from` has put on the bus so far, in order (while
    /// [`Pair::keep`]).
    pub fn sent(&self, from: Sender) -> impl Iterator<Item = &Transmission> + '_ {
        self.log.iter().filter(move |t| t.from == from)
    }
}
