//! `valve_command_fd` (RPDO3 of the valve, CAN FD only): the command of one
//! cycle with the dither it contains.
//!
//! In FD mode (`can.fd = true`) it takes the place of `valve_command`. The
//! first 7 bytes are `valve_command`'s; the dither's part of the current
//! and its half period follow, so that the valve (or a monitor) can tell
//! the mean current from the dither without knowing the controller's
//! schedule. 12 bytes: the FD length 12 itself, no padding.

use super::{valve_command, MessageRepr, Payload, Reader, Writer};
use crate::protocol::layout::{
    function_code, unsigned, ByteOrder, CobId, FrameFormat, MessageKind, MessageLayout, Sender,
    SignalLayout,
};
use crate::protocol::{EmitError, NodeRole, ParseError, ValveCommand};

/// `control_word`: as in `valve_command`.
pub const CONTROL_WORD: SignalLayout = valve_command::CONTROL_WORD;
/// `current_setpoint`: the whole current, dither included, as in
/// `valve_command`.
pub const CURRENT_SETPOINT: SignalLayout = valve_command::CURRENT_SETPOINT;
/// `sync_counter` of the cycle the command belongs to.
pub const SYNC_COUNTER: SignalLayout = valve_command::SYNC_COUNTER;
/// `dither_current`: the dither's part of `current_setpoint` in this
/// cycle (+amplitude, −amplitude, or 0 without dither), 1 µA per count,
/// ±1 A.
pub const DITHER_CURRENT: SignalLayout = SignalLayout {
    name: "dither_current",
    start_bit: 56,
    size: 24,
    byte_order: ByteOrder::LittleEndian,
    signed: true,
    factor: 1e-6,
    offset: 0.0,
    raw_min: -1_000_000,
    raw_max: 1_000_000,
    unit: "A",
};
/// `dither_half_period`: control cycles per half period of the
/// rectangular dither, 0 without dither.
pub const DITHER_HALF_PERIOD: SignalLayout = unsigned("dither_half_period", 80, 16, 0, 0xFFFF);
/// The message.
pub const MESSAGE: MessageLayout = MessageLayout {
    kind: MessageKind::ValveCommandFd,
    name: "valve_command_fd",
    cob_id: CobId::Node {
        function_code: function_code::RPDO3,
        node: NodeRole::Valve,
    },
    sender: Sender::Node(NodeRole::Controller),
    len: 12,
    format: FrameFormat::Fd,
    signals: &[
        CONTROL_WORD,
        CURRENT_SETPOINT,
        SYNC_COUNTER,
        DITHER_CURRENT,
        DITHER_HALF_PERIOD,
    ],
};

/// `valve_command_fd`: [`ValveCommand`] and the dither in it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveCommandFd {
    /// Control word, whole current (dither included) and SYNC counter.
    pub command: ValveCommand,
    /// The dither's part of `command.current_setpoint_a` this cycle, A
    /// (1 µA resolution, ±1 A): +amplitude, −amplitude, or 0.
    pub dither_current_a: f64,
    /// Control cycles per half period of the dither; 0 without dither.
    pub dither_half_period_cycles: u16,
}

impl MessageRepr for ValveCommandFd {
    const LAYOUT: &'static MessageLayout = &MESSAGE;
    type EmitError = EmitError;

    fn decode(_node: NodeRole, data: &Payload) -> Result<Self, ParseError> {
        let r = Reader::new(&MESSAGE, data);
        Ok(ValveCommandFd {
            command: ValveCommand::read(&r)?,
            dither_current_a: r.physical(&DITHER_CURRENT)?,
            dither_half_period_cycles: r.unsigned(&DITHER_HALF_PERIOD)?,
        })
    }

    fn encode(&self, data: &mut Payload) -> Result<(), EmitError> {
        let mut w = Writer::new(&MESSAGE, data);
        self.command.write(&mut w)?;
        w.physical(&DITHER_CURRENT, self.dither_current_a)?;
        w.exact(
            &DITHER_HALF_PERIOD,
            u64::from(self.dither_half_period_cycles),
        );
        Ok(())
    }
}
