//! `position_setpoint` (RPDO2 of the controller).

use super::{MessageRepr, Payload, Reader, Writer};
use crate::protocol::layout::{
    function_code, position_m, CobId, FrameFormat, MessageKind, MessageLayout, Sender, SignalLayout,
};
use crate::protocol::{EmitError, NodeRole, ParseError};

/// `position`: the reference, 0.1 µm per count, ±10 m.
pub const POSITION: SignalLayout = position_m("position", 0);
/// The message.
pub const MESSAGE: MessageLayout = MessageLayout {
    kind: MessageKind::PositionSetpoint,
    name: "position_setpoint",
    cob_id: CobId::Node {
        function_code: function_code::RPDO2,
        node: NodeRole::Controller,
    },
    sender: Sender::TestAutomation,
    len: 4,
    format: FrameFormat::Classic,
    signals: &[POSITION],
};

/// `position_setpoint`: an external reference position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionSetpoint {
    /// Reference actuator position, m (0.1 µm resolution, ±10 m).
    pub position_m: f64,
}

impl MessageRepr for PositionSetpoint {
    const LAYOUT: &'static MessageLayout = &MESSAGE;
    type EmitError = EmitError;

    fn decode(_node: NodeRole, data: &Payload) -> Result<Self, ParseError> {
        let r = Reader::new(&MESSAGE, data);
        Ok(PositionSetpoint {
            position_m: r.physical(&POSITION)?,
        })
    }

    fn encode(&self, data: &mut Payload) -> Result<(), EmitError> {
        Writer::new(&MESSAGE, data).physical(&POSITION, self.position_m)
    }
}
