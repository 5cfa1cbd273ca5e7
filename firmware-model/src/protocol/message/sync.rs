//! `sync` (0x080): the SYNC counter.

use super::{MessageRepr, Payload, Reader, Writer};
use crate::protocol::layout::{
    function_code, sync_counter, CobId, FrameFormat, MessageKind, MessageLayout, Sender,
    SignalLayout,
};
use crate::protocol::{NodeRole, ParseError, SyncCounter};

/// `sync_counter`: 1..=240.
pub const SYNC_COUNTER: SignalLayout = sync_counter(0);
/// The message.
pub const MESSAGE: MessageLayout = MessageLayout {
    kind: MessageKind::Sync,
    name: "sync",
    cob_id: CobId::Fixed(function_code::SYNC_EMCY),
    sender: Sender::Node(NodeRole::Controller),
    len: 1,
    format: FrameFormat::Classic,
    signals: &[SYNC_COUNTER],
};

/// `sync`: CiA 301 SYNC with counter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SyncObject {
    /// The counter of this control cycle.
    pub counter: SyncCounter,
}

impl MessageRepr for SyncObject {
    const LAYOUT: &'static MessageLayout = &MESSAGE;
    type EmitError = core::convert::Infallible;

    fn decode(_node: NodeRole, data: &Payload) -> Result<Self, ParseError> {
        let r = Reader::new(&MESSAGE, data);
        Ok(SyncObject {
            counter: r.counter(&SYNC_COUNTER)?,
        })
    }

    fn encode(&self, data: &mut Payload) -> Result<(), Self::EmitError> {
        Writer::new(&MESSAGE, data).exact(&SYNC_COUNTER, u64::from(self.counter.get()));
        Ok(())
    }
}
