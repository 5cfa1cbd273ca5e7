//! The servo CAN protocol: CANopen-style (CiA 301) framing over classic CAN
//! or CAN FD with 11-bit ids, and a typed, allocation-free codec for it.
//!
//! # Source of truth
//!
//! `firmware-model/protocol/servo.dbc` describes every frame the product
//! sends or receives, scaled so that any DBC tool (cantools, SavvyCAN,
//! Vector tools) decodes straight into SI units. `docs/protocol.md` has the
//! frame table generated from it.
//!
//! # Why a hand-written table rather than generated code
//!
//! The layouts are written once, in Rust, in the `const` table of
//! [`layout`]; `tests/protocol_dbc.rs` parses the DBC with `can-dbc` and
//! proves that every message and signal there (id, length, transmitter,
//! start bit, size, byte order, sign, factor, offset, minimum, maximum,
//! unit, value tables) matches the table, and that the table has nothing the
//! DBC lacks. That was chosen over generating the codec with `dbc-codegen`
//! in `build.rs` because:
//!
//! * **Node ids are configurable.** A DBC has fixed ids; the codec must
//!   compute COB-ID = function code + node id at run time ([`NodeIds`]).
//!   Generated code matches on fixed ids and would have to be wrapped and
//!   re-addressed anyway; the table states the CiA 301 rule
//!   ([`layout::CobId`]) directly.
//! * **One layout for many ids.** Heartbeat and EMCY have one layout for
//!   every node; the DBC must repeat it per id, the table does not.
//! * **No build-time dependencies** for the firmware build: no `build.rs`,
//!   no generated file to review, `can-dbc` is only a dev-dependency.
//! * **The error model the control loop needs**: distinct errors for wrong
//!   length, unknown id, out-of-range raw values and reserved bits, and
//!   emit-side errors that name the signal.
//!
//! The DBC's ids are those of the default node ids ([`NodeIds::DEFAULT`]);
//! with other node ids, each node-addressed id moves with its node.
//!
//! # Framing
//!
//! | object | COB-ID | sender |
//! |---|---|---|
//! | `sync` | 0x080 | controller (SYNC producer), once per cycle |
//! | `emcy_{node}` | 0x080 + node | each node |
//! | `controller_status` | 0x180 + controller (TPDO1) | controller |
//! | `valve_status` | 0x180 + valve (TPDO1) | valve, on SYNC |
//! | `actuator_position` | 0x180 + sensor (TPDO1) | sensor, on SYNC |
//! | `valve_command` | 0x200 + valve (RPDO1) | controller, after SYNC |
//! | `valve_pressures` | 0x280 + valve (TPDO2) | valve, on SYNC |
//! | `position_setpoint` | 0x300 + controller (RPDO2) | test automation |
//! | `heartbeat_{node}` | 0x700 + node | each node |
//! | `valve_feedback_fd` | 0x380 + valve (TPDO3) | valve, on SYNC (FD mode) |
//! | `valve_command_fd` | 0x400 + valve (RPDO3) | controller, after SYNC (FD mode) |
//!
//! # Classic CAN and CAN FD
//!
//! Classic CAN is the default. In FD mode (`can.fd = true`) the frames of
//! the control cycle go out in the FD format with bit-rate switching
//! ([`Codec::sent_as_fd`]; CANopen's management frames stay classic); the
//! valve answers a SYNC
//! with `valve_feedback_fd` instead of `valve_status` and
//! `valve_pressures`, and the controller commands it with
//! `valve_command_fd` instead of `valve_command` ([`layout::FrameFormat`]).
//! The other messages keep their ids and bytes. [`bus_load`] counts both
//! formats.
//!
//! # One module per message
//!
//! Each message has its own module under [`message`] (re-exported as
//! [`layout`]`::valve_command` …): its layout entry, its typed struct and
//! its [`MessageRepr`] impl (`decode`/`encode`, like smoltcp's `Repr`).
//! The [`Codec`] looks the id up in the table and dispatches; ids and
//! roles come from the layout. Messages whose field types hold only
//! encodable values ([`SyncObject`], [`Heartbeat`]) emit infallibly.
//!
//! # Using it
//!
//! ```
//! use firmware_model::protocol::*;
//!
//! let codec = Codec::new(NodeIds::DEFAULT);
//! let cmd = ValveCommand {
//!     control_word: ControlWord::ACTIVE,
//!     current_setpoint_a: 0.0125,
//!     sync_counter: SyncCounter::FIRST,
//! };
//! let frame = codec.emit_repr(&cmd)?;
//! assert_eq!(frame.id(), 0x210);
//! assert_eq!(codec.parse(frame.id(), frame.data())?, Message::ValveCommand(cmd));
//! // The same through the enum of every message.
//! assert_eq!(codec.emit(&Message::ValveCommand(cmd))?, frame);
//! // A SYNC cannot fail to encode: its error type is `Infallible`.
//! let Ok(sync) = codec.emit_repr(&SyncObject { counter: SyncCounter::FIRST });
//! assert_eq!((sync.id(), sync.data()), (0x080, &[1u8][..]));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod bus_load;
mod error;
mod frame;
pub mod layout;
pub mod message;
mod node;
pub mod sequence;
mod words;

pub use error::{EmitError, ParseError};
pub use frame::{fd_padded_len, is_valid_len, Frame, Payload, FD_LENGTHS, MAX_DATA_LEN};
pub use layout::{FrameFormat, MessageKind, MessageLayout, SignalLayout};
pub use message::{
    visit_messages, ActuatorPosition, ControllerStatus, Emcy, Heartbeat, Message, MessageRepr,
    MessageVisitor, PositionSetpoint, SyncObject, ValveCommand, ValveCommandFd, ValveFeedbackFd,
    ValvePressures, ValveStatus,
};
pub use node::{NodeIdError, NodeIds, NodeRole};
pub use sequence::{classify, Freshness, FreshnessTracker, SyncCounter};
pub use words::{
    ControlWord, ControllerState, EmcyCode, ErrorRegister, NmtState, StatusWord, ValveState,
};

use embedded_can::{Id, StandardId};

/// The codec: parses frames into [`Message`]s and emits them, for one set
/// of [`NodeIds`]. It holds no state and never allocates or panics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Codec {
    nodes: NodeIds,
}

impl Codec {
    /// A codec for `nodes`.
    pub const fn new(nodes: NodeIds) -> Codec {
        Codec { nodes }
    }

    /// The node ids in use.
    pub const fn nodes(&self) -> NodeIds {
        self.nodes
    }

    /// The layout and the addressed node of the message on `id`.
    pub fn lookup(&self, id: u16) -> Option<(&'static MessageLayout, NodeRole)> {
        for m in layout::MESSAGES {
            match m.cob_id {
                layout::CobId::Fixed(fixed) => {
                    if fixed == id {
                        return Some((m, NodeRole::Controller));
                    }
                }
                layout::CobId::Node { node, .. } => {
                    if m.id(&self.nodes, node) == id {
                        return Some((m, node));
                    }
                }
                layout::CobId::EveryNode { .. } => {
                    for node in NodeRole::ALL {
                        if m.id(&self.nodes, node) == id {
                            return Some((m, node));
                        }
                    }
                }
            }
        }
        None
    }

    /// Whether `frame` goes out in the CAN FD format on a bus in FD mode:
    /// one longer than 8 bytes, or one of the control cycle's
    /// ([`MessageKind::fd_in_fd_mode`]); the rest stay classic frames.
    pub fn sent_as_fd(&self, frame: &Frame) -> bool {
        frame.needs_fd()
            || self
                .lookup(frame.id())
                .is_some_and(|(m, _)| m.kind.fd_in_fd_mode())
    }

    /// Parses any `embedded_can` frame.
    pub fn parse_frame<F: embedded_can::Frame>(&self, frame: &F) -> Result<Message, ParseError> {
        let id = match frame.id() {
            Id::Standard(id) => id.as_raw(),
            Id::Extended(id) => {
                return Err(if frame.is_remote_frame() {
                    ParseError::RemoteFrame { id: id.as_raw() }
                } else {
                    ParseError::ExtendedId { id: id.as_raw() }
                })
            }
        };
        if frame.is_remote_frame() {
            return Err(ParseError::RemoteFrame { id: u32::from(id) });
        }
        self.parse(id, frame.data())
    }

    /// Parses the data frame with 11-bit `id` and payload `data`.
    pub fn parse(&self, id: u16, data: &[u8]) -> Result<Message, ParseError> {
        let (m, node) = self.lookup(id).ok_or(ParseError::UnknownId { id })?;
        Message::parse(m.kind, node, data)
    }

    /// Puts one message into a frame with the configured node ids; the
    /// error type is the message's own (`Infallible` for [`SyncObject`]
    /// and [`Heartbeat`]).
    pub fn emit_repr<M: MessageRepr>(&self, message: &M) -> Result<Frame, M::EmitError> {
        let mut d = [0u8; MAX_DATA_LEN];
        message.encode(&mut d)?;
        Ok(self.frame(M::LAYOUT, message.node(), d))
    }

    /// Puts any `message` into a frame with the configured node ids.
    pub fn emit(&self, message: &Message) -> Result<Frame, EmitError> {
        let mut d = [0u8; MAX_DATA_LEN];
        message.encode(&mut d)?;
        Ok(self.frame(message.layout(), message.node(), d))
    }

    fn frame(&self, m: &MessageLayout, node: NodeRole, data: Payload) -> Frame {
        let id = m.id(&self.nodes, node);
        // NodeIds keeps every node id in 1..=127, and the largest function
        // code is 0x700, so every id is at most 0x77F and fits 11 bits.
        let id = StandardId::new(id).unwrap_or(StandardId::MAX);
        Frame::from_parts(id, m.len, data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_ids_validate() {
        assert_eq!(NodeIds::new(1, 0x10, 0x20), Ok(NodeIds::DEFAULT));
        assert_eq!(
            NodeIds::new(0, 2, 3),
            Err(NodeIdError::OutOfRange {
                role: NodeRole::Controller,
                id: 0
            })
        );
        assert_eq!(
            NodeIds::new(1, 2, 128),
            Err(NodeIdError::OutOfRange {
                role: NodeRole::Sensor,
                id: 128
            })
        );
        assert_eq!(
            NodeIds::new(5, 7, 5),
            Err(NodeIdError::Duplicate {
                a: NodeRole::Controller,
                b: NodeRole::Sensor,
                id: 5
            })
        );
    }

    #[test]
    fn no_two_messages_share_an_id() {
        for nodes in [
            NodeIds::DEFAULT,
            NodeIds::new(127, 1, 2).expect("valid"),
            NodeIds::new(3, 127, 64).expect("valid"),
        ] {
            let codec = Codec::new(nodes);
            let mut seen = 0usize;
            for id in 0..=0x7FFu16 {
                if let Some((m, node)) = codec.lookup(id) {
                    seen += 1;
                    assert_eq!(m.id(&nodes, node), id);
                }
            }
            // 9 single messages + 2 per-node messages × 3 nodes.
            assert_eq!(seen, 15);
        }
    }

    #[test]
    fn the_cycle_goes_fd_and_canopen_management_stays_classic() {
        let c = Codec::new(NodeIds::DEFAULT);
        let frame = |id: u16, len: usize| Frame::new(id, &[0u8; 64][..len]).expect("valid");
        for (id, len) in [(0x080, 1), (0x410, 12), (0x390, 16), (0x1A0, 5), (0x181, 8)] {
            assert!(c.sent_as_fd(&frame(id, len)), "{id:#x}");
        }
        // Heartbeat, EMCY, SDO, NMT, position_setpoint and the classic
        // command and answers stay classic; any frame above 8 bytes is FD.
        for (id, len) in [
            (0x710, 1),
            (0x090, 8),
            (0x590, 8),
            (0x000, 2),
            (0x301, 4),
            (0x210, 7),
            (0x190, 7),
            (0x290, 6),
        ] {
            assert!(!c.sent_as_fd(&frame(id, len)), "{id:#x}");
        }
        assert!(c.sent_as_fd(&frame(0x123, 12)));
    }

    #[test]
    fn default_ids() {
        let c = Codec::new(NodeIds::DEFAULT);
        let ids: [(u16, MessageKind); 15] = [
            (0x080, MessageKind::Sync),
            (0x081, MessageKind::Emcy),
            (0x090, MessageKind::Emcy),
            (0x0A0, MessageKind::Emcy),
            (0x181, MessageKind::ControllerStatus),
            (0x190, MessageKind::ValveStatus),
            (0x1A0, MessageKind::ActuatorPosition),
            (0x210, MessageKind::ValveCommand),
            (0x290, MessageKind::ValvePressures),
            (0x301, MessageKind::PositionSetpoint),
            (0x390, MessageKind::ValveFeedbackFd),
            (0x410, MessageKind::ValveCommandFd),
            (0x701, MessageKind::Heartbeat),
            (0x710, MessageKind::Heartbeat),
            (0x720, MessageKind::Heartbeat),
        ];
        for (id, kind) in ids {
            assert_eq!(c.lookup(id).map(|(m, _)| m.kind), Some(kind), "{id:#x}");
        }
    }
}
