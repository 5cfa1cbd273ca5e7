//! `heartbeat_{node}` (0x700 + node id).

use super::{MessageRepr, Payload, Reader, Writer};
use crate::protocol::layout::{
    function_code, unsigned, CobId, FrameFormat, MessageKind, MessageLayout, Sender, SignalLayout,
};
use crate::protocol::{NmtState, NodeRole, ParseError};

/// `nmt_state`: [`NmtState`].
pub const NMT_STATE: SignalLayout = unsigned("nmt_state", 0, 8, 0, 127);
/// The message.
pub const MESSAGE: MessageLayout = MessageLayout {
    kind: MessageKind::Heartbeat,
    name: "heartbeat",
    cob_id: CobId::EveryNode {
        function_code: function_code::HEARTBEAT,
    },
    sender: Sender::AddressedNode,
    len: 1,
    format: FrameFormat::Classic,
    signals: &[NMT_STATE],
};

/// `heartbeat_{node}`: CiA 301 heartbeat.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Heartbeat {
    /// The producer.
    pub node: NodeRole,
    /// Its NMT state.
    pub state: NmtState,
}

impl MessageRepr for Heartbeat {
    const LAYOUT: &'static MessageLayout = &MESSAGE;
    type EmitError = core::convert::Infallible;

    fn node(&self) -> NodeRole {
        self.node
    }

    fn decode(node: NodeRole, data: &Payload) -> Result<Self, ParseError> {
        let r = Reader::new(&MESSAGE, data);
        Ok(Heartbeat {
            node,
            state: r.enumerated(&NMT_STATE, NmtState::from_raw)?,
        })
    }

    fn encode(&self, data: &mut Payload) -> Result<(), Self::EmitError> {
        Writer::new(&MESSAGE, data).exact(&NMT_STATE, u64::from(self.state.raw()));
        Ok(())
    }
}
