//! NMT (CiA 301 §7.2.8): the node-control commands a master sends on COB-ID
//! 0x000, and the NMT slave state machine of a node.
//!
//! ```text
//!  power on ─► Initialising ──boot()──► Pre-operational ◄──► Operational
//!                 ▲   (boot-up 0x700+n, [0x00])     ▲  ╲        ▲
//!                 │                                  ╰──► Stopped ◄╯
//!   Reset node / Reset communication (from any state) → Initialising,
//!   the application resets what the reset covers, then boot() again
//! ```

use super::{frame, function_code, Frame, NodeId};

/// An NMT node-control command (byte 0 of the NMT frame).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NmtCommand {
    /// 0x01: start remote node → operational.
    Start,
    /// 0x02: stop remote node → stopped.
    Stop,
    /// 0x80: enter pre-operational.
    EnterPreOperational,
    /// 0x81: reset node (application and communication parameters).
    ResetNode,
    /// 0x82: reset communication (communication parameters only).
    ResetCommunication,
}

impl NmtCommand {
    /// Every command.
    pub const ALL: [NmtCommand; 5] = [
        NmtCommand::Start,
        NmtCommand::Stop,
        NmtCommand::EnterPreOperational,
        NmtCommand::ResetNode,
        NmtCommand::ResetCommunication,
    ];

    /// The command specifier on the wire.
    pub const fn raw(self) -> u8 {
        match self {
            NmtCommand::Start => 0x01,
            NmtCommand::Stop => 0x02,
            NmtCommand::EnterPreOperational => 0x80,
            NmtCommand::ResetNode => 0x81,
            NmtCommand::ResetCommunication => 0x82,
        }
    }

    /// The command for a wire byte, if it is one.
    pub const fn from_raw(raw: u8) -> Option<NmtCommand> {
        match raw {
            0x01 => Some(NmtCommand::Start),
            0x02 => Some(NmtCommand::Stop),
            0x80 => Some(NmtCommand::EnterPreOperational),
            0x81 => Some(NmtCommand::ResetNode),
            0x82 => Some(NmtCommand::ResetCommunication),
            _ => None,
        }
    }
}

/// Whom an NMT command addresses: byte 1 of the frame, 0 for all nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NmtTarget {
    /// Node id 0: every node.
    All,
    /// One node.
    Node(NodeId),
}

impl NmtTarget {
    /// Whether a node with id `node` must act on it.
    pub fn addresses(self, node: NodeId) -> bool {
        match self {
            NmtTarget::All => true,
            NmtTarget::Node(n) => n == node,
        }
    }
}

/// One NMT node-control frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct NmtFrame {
    /// What to do.
    pub command: NmtCommand,
    /// To whom.
    pub target: NmtTarget,
}

/// Why a frame on COB-ID 0x000 is not an NMT command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum NmtParseError {
    /// Not COB-ID 0x000.
    #[error("COB-ID {0:#05x} is not NMT (0x000)")]
    NotNmt(u16),
    /// NMT frames have exactly 2 data bytes.
    #[error("NMT frame has {0} data bytes, must have 2")]
    WrongLength(usize),
    /// Byte 0 is no command specifier.
    #[error("unknown NMT command specifier {0:#04x}")]
    UnknownCommand(u8),
    /// Byte 1 is above 127.
    #[error("NMT node id {0} is outside 0..=127")]
    BadNodeId(u8),
}

impl NmtFrame {
    /// Parses a frame on COB-ID 0x000.
    pub fn parse(frame: &Frame) -> Result<NmtFrame, NmtParseError> {
        if frame.id() != function_code::NMT {
            return Err(NmtParseError::NotNmt(frame.id()));
        }
        let [cs, node] = *frame.data() else {
            return Err(NmtParseError::WrongLength(frame.data().len()));
        };
        let command = NmtCommand::from_raw(cs).ok_or(NmtParseError::UnknownCommand(cs))?;
        let target = match node {
            0 => NmtTarget::All,
            n => NmtTarget::Node(NodeId::new(n).map_err(|_| NmtParseError::BadNodeId(n))?),
        };
        Ok(NmtFrame { command, target })
    }

    /// The frame, COB-ID 0x000, 2 bytes.
    #[must_use = "the NMT frame must be sent"]
    pub fn emit(&self) -> Frame {
        let node = match self.target {
            NmtTarget::All => 0,
            NmtTarget::Node(n) => n.get(),
        };
        frame(function_code::NMT, &[self.command.raw(), node])
    }
}

/// A node's NMT state as its heartbeat reports it (CiA 301 Table 57):
/// the protocol's own type, whose bytes the DBC's value table lists.
pub use crate::protocol::NmtState;

/// The state of an [`NmtSlave`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SlaveState {
    /// Initialising: after power-on or a reset, until [`NmtSlave::boot`].
    Initialising,
    /// Pre-operational.
    PreOperational,
    /// Operational.
    Operational,
    /// Stopped.
    Stopped,
}

impl SlaveState {
    /// What its heartbeat says (initialising sends none; it is reported as
    /// boot-up, the message that ends it).
    pub const fn heartbeat(self) -> NmtState {
        match self {
            SlaveState::Initialising => NmtState::BootUp,
            SlaveState::PreOperational => NmtState::PreOperational,
            SlaveState::Operational => NmtState::Operational,
            SlaveState::Stopped => NmtState::Stopped,
        }
    }
}

/// What a node must do after an NMT command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NmtAction {
    /// Nothing (not addressed, or already in that state).
    None,
    /// The state changed; the application enables or disables PDOs.
    Changed {
        /// Before.
        from: SlaveState,
        /// Now.
        to: SlaveState,
    },
    /// Reset node: restore every object to its default (application and
    /// communication area), then [`NmtSlave::boot`].
    ResetNode,
    /// Reset communication: restore 0x1000..=0x1FFF to defaults, then
    /// [`NmtSlave::boot`].
    ResetCommunication,
}

/// The NMT slave state machine of one node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NmtSlave {
    node: NodeId,
    state: SlaveState,
}

impl NmtSlave {
    /// A node that has just been powered on (initialising).
    pub const fn new(node: NodeId) -> NmtSlave {
        NmtSlave {
            node,
            state: SlaveState::Initialising,
        }
    }

    /// Its node id.
    pub const fn node(&self) -> NodeId {
        self.node
    }

    /// Its state.
    pub const fn state(&self) -> SlaveState {
        self.state
    }

    /// Whether SDO is served (pre-operational and operational).
    pub const fn sdo_allowed(&self) -> bool {
        matches!(
            self.state,
            SlaveState::PreOperational | SlaveState::Operational
        )
    }

    /// Whether PDOs are sent and accepted (operational only).
    pub const fn pdo_allowed(&self) -> bool {
        matches!(self.state, SlaveState::Operational)
    }

    /// Whether EMCY may be sent (pre-operational and operational).
    pub const fn emcy_allowed(&self) -> bool {
        self.sdo_allowed()
    }

    /// Ends initialisation: the node enters pre-operational and returns its
    /// boot-up message (0x700 + node id, one byte 0x00). `None` when it is
    /// not initialising.
    #[must_use = "the boot-up message must be sent"]
    pub fn boot(&mut self) -> Option<Frame> {
        if self.state != SlaveState::Initialising {
            return None;
        }
        self.state = SlaveState::PreOperational;
        Some(frame(
            self.node.cob_id(function_code::HEARTBEAT),
            &[NmtState::BootUp.raw()],
        ))
    }

    /// Applies an NMT command frame (ignored unless it addresses this
    /// node). A reset puts the node back into initialising.
    pub fn on_command(&mut self, command: &NmtFrame) -> NmtAction {
        if !command.target.addresses(self.node) {
            return NmtAction::None;
        }
        let to = match command.command {
            NmtCommand::ResetNode => {
                self.state = SlaveState::Initialising;
                return NmtAction::ResetNode;
            }
            NmtCommand::ResetCommunication => {
                self.state = SlaveState::Initialising;
                return NmtAction::ResetCommunication;
            }
            // Commands other than reset are ignored while initialising
            // (the node is not on the network yet).
            _ if self.state == SlaveState::Initialising => return NmtAction::None,
            NmtCommand::Start => SlaveState::Operational,
            NmtCommand::Stop => SlaveState::Stopped,
            NmtCommand::EnterPreOperational => SlaveState::PreOperational,
        };
        let from = self.state;
        if from == to {
            return NmtAction::None;
        }
        self.state = to;
        NmtAction::Changed { from, to }
    }

    /// Parses `frame` as NMT and applies it; any other frame or a malformed
    /// NMT frame does nothing.
    pub fn on_frame(&mut self, frame: &Frame) -> NmtAction {
        match NmtFrame::parse(frame) {
            Ok(command) => self.on_command(&command),
            Err(_) => NmtAction::None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(n: u8) -> NodeId {
        NodeId::new(n).unwrap()
    }

    fn cmd(command: NmtCommand, target: u8) -> Frame {
        Frame::new(0, &[command.raw(), target]).unwrap()
    }

    #[test]
    fn frames_round_trip_and_bad_ones_are_named() {
        for c in NmtCommand::ALL {
            for target in [NmtTarget::All, NmtTarget::Node(node(0x10))] {
                let f = NmtFrame { command: c, target };
                assert_eq!(NmtFrame::parse(&f.emit()), Ok(f));
            }
        }
        assert_eq!(
            NmtFrame::parse(&Frame::new(0, &[1]).unwrap()),
            Err(NmtParseError::WrongLength(1))
        );
        assert_eq!(
            NmtFrame::parse(&Frame::new(0, &[3, 1]).unwrap()),
            Err(NmtParseError::UnknownCommand(3))
        );
        assert_eq!(
            NmtFrame::parse(&Frame::new(0, &[1, 128]).unwrap()),
            Err(NmtParseError::BadNodeId(128))
        );
        assert_eq!(
            NmtFrame::parse(&Frame::new(0x700, &[1, 1]).unwrap()),
            Err(NmtParseError::NotNmt(0x700))
        );
        // The wire bytes of CiA 301: start node 0x10 is 01 10.
        assert_eq!(
            NmtFrame {
                command: NmtCommand::Start,
                target: NmtTarget::Node(node(0x10))
            }
            .emit()
            .data(),
            &[0x01, 0x10]
        );
    }

    #[test]
    fn boot_sequence_and_transitions() {
        let mut s = NmtSlave::new(node(0x10));
        assert_eq!(s.state(), SlaveState::Initialising);
        assert!(!s.sdo_allowed());
        // Not on the network yet: start is ignored.
        assert_eq!(s.on_frame(&cmd(NmtCommand::Start, 0x10)), NmtAction::None);
        let boot = s.boot().unwrap();
        assert_eq!((boot.id(), boot.data()), (0x710, &[0u8][..]));
        assert_eq!(s.boot(), None, "boot-up only once");
        assert_eq!(s.state(), SlaveState::PreOperational);
        assert!(s.sdo_allowed() && !s.pdo_allowed());
        // Addressed to another node: nothing.
        assert_eq!(s.on_frame(&cmd(NmtCommand::Start, 0x11)), NmtAction::None);
        assert_eq!(
            s.on_frame(&cmd(NmtCommand::Start, 0)),
            NmtAction::Changed {
                from: SlaveState::PreOperational,
                to: SlaveState::Operational
            }
        );
        assert!(s.pdo_allowed());
        assert_eq!(s.on_frame(&cmd(NmtCommand::Start, 0x10)), NmtAction::None);
        assert_eq!(
            s.on_frame(&cmd(NmtCommand::Stop, 0x10)),
            NmtAction::Changed {
                from: SlaveState::Operational,
                to: SlaveState::Stopped
            }
        );
        assert!(!s.sdo_allowed() && !s.emcy_allowed());
        assert_eq!(s.state().heartbeat(), NmtState::Stopped);
        assert_eq!(
            s.on_frame(&cmd(NmtCommand::ResetCommunication, 0x10)),
            NmtAction::ResetCommunication
        );
        assert_eq!(s.state(), SlaveState::Initialising);
        assert!(s.boot().is_some());
        assert_eq!(
            s.on_frame(&cmd(NmtCommand::ResetNode, 0)),
            NmtAction::ResetNode
        );
        assert_eq!(s.state(), SlaveState::Initialising);
        // Malformed NMT frames change nothing.
        assert_eq!(
            s.on_frame(&Frame::new(0, &[0x81]).unwrap()),
            NmtAction::None
        );
        assert_eq!(s.state(), SlaveState::Initialising);
    }
}
