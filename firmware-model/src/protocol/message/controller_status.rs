//! `controller_status` (TPDO1 of the controller).

use super::{MessageRepr, Payload, Reader, Writer};
use crate::protocol::layout::{
    function_code, unsigned, ByteOrder, CobId, FrameFormat, MessageKind, MessageLayout, Sender,
    SignalLayout,
};
use crate::protocol::{ControllerState, EmcyCode, EmitError, NodeRole, ParseError};

/// `state`: [`ControllerState`], 0..=4.
pub const STATE: SignalLayout = unsigned("state", 0, 8, 0, 4);
/// `fault_code`: an EMCY error code, 0 when none.
pub const FAULT_CODE: SignalLayout = unsigned("fault_code", 8, 16, 0, 0xFFFF);
/// `scheduled_gain`: A/m, 0.01 A/m per count.
pub const SCHEDULED_GAIN: SignalLayout = SignalLayout {
    name: "scheduled_gain",
    start_bit: 24,
    size: 16,
    byte_order: ByteOrder::LittleEndian,
    signed: false,
    factor: 0.01,
    offset: 0.0,
    raw_min: 0,
    raw_max: 0xFFFF,
    unit: "A/m",
};
/// `dither_m_omega`: the paper's mΩ, 0.001 per count.
pub const DITHER_M_OMEGA: SignalLayout = SignalLayout {
    name: "dither_m_omega",
    start_bit: 40,
    size: 16,
    byte_order: ByteOrder::LittleEndian,
    signed: false,
    factor: 0.001,
    offset: 0.0,
    raw_min: 0,
    raw_max: 0xFFFF,
    unit: "",
};
/// `loop_overruns`: count modulo 256.
pub const LOOP_OVERRUNS: SignalLayout = unsigned("loop_overruns", 56, 8, 0, 0xFF);
/// The message.
pub const MESSAGE: MessageLayout = MessageLayout {
    kind: MessageKind::ControllerStatus,
    name: "controller_status",
    cob_id: CobId::Node {
        function_code: function_code::TPDO1,
        node: NodeRole::Controller,
    },
    sender: Sender::Node(NodeRole::Controller),
    len: 8,
    format: FrameFormat::Classic,
    signals: &[
        STATE,
        FAULT_CODE,
        SCHEDULED_GAIN,
        DITHER_M_OMEGA,
        LOOP_OVERRUNS,
    ],
};

/// `controller_status`: servod's state and diagnostics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerStatus {
    /// Controller state.
    pub state: ControllerState,
    /// Code of the active fault, [`EmcyCode::NO_ERROR`] when none.
    pub fault_code: EmcyCode,
    /// Scheduled position-loop gain, A/m (range and resolution: [`SCHEDULED_GAIN`]).
    pub scheduled_gain_a_per_m: f64,
    /// The dither's normalized frequency mΩ (Eq. 26), dimensionless
    /// (range and resolution: [`DITHER_M_OMEGA`]).
    pub dither_m_omega: f64,
    /// Loop deadline overruns since start, modulo 256.
    pub loop_overruns: u8,
}

impl MessageRepr for ControllerStatus {
    const LAYOUT: &'static MessageLayout = &MESSAGE;
    type EmitError = EmitError;

    fn decode(_node: NodeRole, data: &Payload) -> Result<Self, ParseError> {
        let r = Reader::new(&MESSAGE, data);
        Ok(ControllerStatus {
            state: r.enumerated(&STATE, ControllerState::from_raw)?,
            fault_code: EmcyCode(r.unsigned(&FAULT_CODE)?),
            scheduled_gain_a_per_m: r.physical(&SCHEDULED_GAIN)?,
            dither_m_omega: r.physical(&DITHER_M_OMEGA)?,
            loop_overruns: r.unsigned(&LOOP_OVERRUNS)?,
        })
    }

    fn encode(&self, data: &mut Payload) -> Result<(), EmitError> {
        let mut w = Writer::new(&MESSAGE, data);
        w.exact(&STATE, u64::from(self.state.raw()));
        w.exact(&FAULT_CODE, u64::from(self.fault_code.0));
        w.physical(&SCHEDULED_GAIN, self.scheduled_gain_a_per_m)?;
        w.physical(&DITHER_M_OMEGA, self.dither_m_omega)?;
        w.exact(&LOOP_OVERRUNS, u64::from(self.loop_overruns));
        Ok(())
    }
}
