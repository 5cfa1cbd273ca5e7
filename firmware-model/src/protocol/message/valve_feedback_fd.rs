//! `valve_feedback_fd` (TPDO3 of the valve, CAN FD only): the valve's whole
//! answer to a SYNC in one frame.
//!
//! In FD mode (`can.fd = true`) it takes the place of `valve_status` and
//! `valve_pressures`: their signals in that order (bytes 0–6 are
//! `valve_status`'s, bytes 7–12 the three pressures), 13 bytes padded to
//! the FD length 16. The padding is sent as zeros and ignored on receipt.

use super::{valve_status, MessageRepr, Payload, Reader, Writer};
use crate::protocol::layout::{
    function_code, pressure_pa, CobId, FrameFormat, MessageKind, MessageLayout, Sender,
    SignalLayout,
};
use crate::protocol::{EmitError, NodeRole, ParseError, StatusWord, ValvePressures, ValveStatus};

/// `status_word`: as in `valve_status`.
pub const STATUS_WORD: SignalLayout = valve_status::STATUS_WORD;
/// `spool_position`: as in `valve_status`.
pub const SPOOL_POSITION: SignalLayout = valve_status::SPOOL_POSITION;
/// `sync_counter` of the SYNC answered.
pub const SYNC_COUNTER: SignalLayout = valve_status::SYNC_COUNTER;
/// `supply_pressure`.
pub const SUPPLY_PRESSURE: SignalLayout = pressure_pa("supply_pressure", 56);
/// `pressure_a`: chamber A.
pub const PRESSURE_A: SignalLayout = pressure_pa("pressure_a", 72);
/// `pressure_b`: chamber B.
pub const PRESSURE_B: SignalLayout = pressure_pa("pressure_b", 88);
/// The message.
pub const MESSAGE: MessageLayout = MessageLayout {
    kind: MessageKind::ValveFeedbackFd,
    name: "valve_feedback_fd",
    cob_id: CobId::Node {
        function_code: function_code::TPDO3,
        node: NodeRole::Valve,
    },
    sender: Sender::Node(NodeRole::Valve),
    len: 16,
    format: FrameFormat::Fd,
    signals: &[
        STATUS_WORD,
        SPOOL_POSITION,
        SYNC_COUNTER,
        SUPPLY_PRESSURE,
        PRESSURE_A,
        PRESSURE_B,
    ],
};

/// `valve_feedback_fd`: [`ValveStatus`] and [`ValvePressures`] of one SYNC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveFeedbackFd {
    /// Status word, spool position and the SYNC counter answered.
    pub status: ValveStatus,
    /// The three pressures.
    pub pressures: ValvePressures,
}

impl MessageRepr for ValveFeedbackFd {
    const LAYOUT: &'static MessageLayout = &MESSAGE;
    type EmitError = EmitError;

    fn decode(_node: NodeRole, data: &Payload) -> Result<Self, ParseError> {
        let r = Reader::new(&MESSAGE, data);
        Ok(ValveFeedbackFd {
            status: ValveStatus {
                status_word: StatusWord(r.word(&STATUS_WORD, valve_status::RESERVED)?),
                spool_position_m: r.physical(&SPOOL_POSITION)?,
                sync_counter: r.counter(&SYNC_COUNTER)?,
            },
            pressures: ValvePressures {
                supply_pressure_pa: r.physical(&SUPPLY_PRESSURE)?,
                pressure_a_pa: r.physical(&PRESSURE_A)?,
                pressure_b_pa: r.physical(&PRESSURE_B)?,
            },
        })
    }

    fn encode(&self, data: &mut Payload) -> Result<(), EmitError> {
        let (s, p) = (&self.status, &self.pressures);
        let mut w = Writer::new(&MESSAGE, data);
        w.word(
            &STATUS_WORD,
            u64::from(s.status_word.0),
            valve_status::RESERVED,
        )?;
        w.physical(&SPOOL_POSITION, s.spool_position_m)?;
        w.exact(&SYNC_COUNTER, u64::from(s.sync_counter.get()));
        w.physical(&SUPPLY_PRESSURE, p.supply_pressure_pa)?;
        w.physical(&PRESSURE_A, p.pressure_a_pa)?;
        w.physical(&PRESSURE_B, p.pressure_b_pa)
    }
}
