//! `valve_pressures` (TPDO2 of the valve).

use super::{MessageRepr, Payload, Reader, Writer};
use crate::protocol::layout::{
    function_code, pressure_pa, CobId, FrameFormat, MessageKind, MessageLayout, Sender,
    SignalLayout,
};
use crate::protocol::{EmitError, NodeRole, ParseError};

/// `supply_pressure`.
pub const SUPPLY_PRESSURE: SignalLayout = pressure_pa("supply_pressure", 0);
/// `pressure_a`: chamber A.
pub const PRESSURE_A: SignalLayout = pressure_pa("pressure_a", 16);
/// `pressure_b`: chamber B.
pub const PRESSURE_B: SignalLayout = pressure_pa("pressure_b", 32);
/// The message.
pub const MESSAGE: MessageLayout = MessageLayout {
    kind: MessageKind::ValvePressures,
    name: "valve_pressures",
    cob_id: CobId::Node {
        function_code: function_code::TPDO2,
        node: NodeRole::Valve,
    },
    sender: Sender::Node(NodeRole::Valve),
    len: 6,
    format: FrameFormat::Classic,
    signals: &[SUPPLY_PRESSURE, PRESSURE_A, PRESSURE_B],
};

/// `valve_pressures`: the valve's pressure transducers (gauge).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValvePressures {
    /// Supply pressure, Pa (1 kPa resolution, −0.1..65.435 MPa).
    pub supply_pressure_pa: f64,
    /// Chamber A pressure, Pa.
    pub pressure_a_pa: f64,
    /// Chamber B pressure, Pa.
    pub pressure_b_pa: f64,
}

impl MessageRepr for ValvePressures {
    const LAYOUT: &'static MessageLayout = &MESSAGE;
    type EmitError = EmitError;

    fn decode(_node: NodeRole, data: &Payload) -> Result<Self, ParseError> {
        let r = Reader::new(&MESSAGE, data);
        Ok(ValvePressures {
            supply_pressure_pa: r.physical(&SUPPLY_PRESSURE)?,
            pressure_a_pa: r.physical(&PRESSURE_A)?,
            pressure_b_pa: r.physical(&PRESSURE_B)?,
        })
    }

    fn encode(&self, data: &mut Payload) -> Result<(), EmitError> {
        let mut w = Writer::new(&MESSAGE, data);
        w.physical(&SUPPLY_PRESSURE, self.supply_pressure_pa)?;
        w.physical(&PRESSURE_A, self.pressure_a_pa)?;
        w.physical(&PRESSURE_B, self.pressure_b_pa)
    }
}
