//! `actuator_position` (TPDO1 of the sensor).

use super::{MessageRepr, Payload, Reader, Writer};
use crate::protocol::layout::{
    function_code, position_m, sync_counter, CobId, FrameFormat, MessageKind, MessageLayout,
    Sender, SignalLayout,
};
use crate::protocol::{EmitError, NodeRole, ParseError, SyncCounter};

/// `position`: 0.1 µm per count, ±10 m.
pub const POSITION: SignalLayout = position_m("position", 0);
/// `sync_counter` of the SYNC answered.
pub const SYNC_COUNTER: SignalLayout = sync_counter(32);
/// The message.
pub const MESSAGE: MessageLayout = MessageLayout {
    kind: MessageKind::ActuatorPosition,
    name: "actuator_position",
    cob_id: CobId::Node {
        function_code: function_code::TPDO1,
        node: NodeRole::Sensor,
    },
    sender: Sender::Node(NodeRole::Sensor),
    len: 5,
    format: FrameFormat::Classic,
    signals: &[POSITION, SYNC_COUNTER],
};

/// `actuator_position`: the position sensor's answer to a SYNC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorPosition {
    /// Actuator position, m (0.1 µm resolution, ±10 m).
    pub position_m: f64,
    /// Counter of the SYNC answered.
    pub sync_counter: SyncCounter,
}

impl MessageRepr for ActuatorPosition {
    const LAYOUT: &'static MessageLayout = &MESSAGE;
    type EmitError = EmitError;

    fn decode(_node: NodeRole, data: &Payload) -> Result<Self, ParseError> {
        let r = Reader::new(&MESSAGE, data);
        Ok(ActuatorPosition {
            position_m: r.physical(&POSITION)?,
            sync_counter: r.counter(&SYNC_COUNTER)?,
        })
    }

    fn encode(&self, data: &mut Payload) -> Result<(), EmitError> {
        let mut w = Writer::new(&MESSAGE, data);
        w.physical(&POSITION, self.position_m)?;
        w.exact(&SYNC_COUNTER, u64::from(self.sync_counter.get()));
        Ok(())
    }
}
