//! `valve_status` (TPDO1 of the valve).

use super::{MessageRepr, Payload, Reader, Writer};
use crate::protocol::layout::{
    function_code, sync_counter, unsigned, ByteOrder, CobId, FrameFormat, MessageKind,
    MessageLayout, Sender, SignalLayout,
};
use crate::protocol::{EmitError, NodeRole, ParseError, StatusWord, SyncCounter};

/// `status_word`: CiA 408-style bits, see
/// [`StatusWord`].
pub const STATUS_WORD: SignalLayout = unsigned("status_word", 0, 16, 0, 0xFFFF);
/// `spool_position`: 0.1 µm per count, ±10 mm.
pub const SPOOL_POSITION: SignalLayout = SignalLayout {
    name: "spool_position",
    start_bit: 16,
    size: 32,
    byte_order: ByteOrder::LittleEndian,
    signed: true,
    factor: 1e-7,
    offset: 0.0,
    raw_min: -100_000,
    raw_max: 100_000,
    unit: "m",
};
/// `sync_counter` of the SYNC answered.
pub const SYNC_COUNTER: SignalLayout = sync_counter(48);
/// The message.
pub const MESSAGE: MessageLayout = MessageLayout {
    kind: MessageKind::ValveStatus,
    name: "valve_status",
    cob_id: CobId::Node {
        function_code: function_code::TPDO1,
        node: NodeRole::Valve,
    },
    sender: Sender::Node(NodeRole::Valve),
    len: 7,
    format: FrameFormat::Classic,
    signals: &[STATUS_WORD, SPOOL_POSITION, SYNC_COUNTER],
};

/// The status word's reserved bits, as a mask of the signal.
pub(super) const RESERVED: u64 = StatusWord::RESERVED_MASK as u64;

/// `valve_status`: the valve's answer to a SYNC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveStatus {
    /// Device status word.
    pub status_word: StatusWord,
    /// Spool position, m (0.1 µm resolution, ±10 mm).
    pub spool_position_m: f64,
    /// Counter of the SYNC answered.
    pub sync_counter: SyncCounter,
}

impl MessageRepr for ValveStatus {
    const LAYOUT: &'static MessageLayout = &MESSAGE;
    type EmitError = EmitError;

    fn decode(_node: NodeRole, data: &Payload) -> Result<Self, ParseError> {
        let r = Reader::new(&MESSAGE, data);
        Ok(ValveStatus {
            status_word: StatusWord(r.word(&STATUS_WORD, RESERVED)?),
            spool_position_m: r.physical(&SPOOL_POSITION)?,
            sync_counter: r.counter(&SYNC_COUNTER)?,
        })
    }

    fn encode(&self, data: &mut Payload) -> Result<(), EmitError> {
        let mut w = Writer::new(&MESSAGE, data);
        w.word(&STATUS_WORD, u64::from(self.status_word.0), RESERVED)?;
        w.physical(&SPOOL_POSITION, self.spool_position_m)?;
        w.exact(&SYNC_COUNTER, u64::from(self.sync_counter.get()));
        Ok(())
    }
}
