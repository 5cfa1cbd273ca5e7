//! `valve_command` (RPDO1 of the valve).

use super::{MessageRepr, Payload, Reader, Writer};
use crate::protocol::layout::{
    function_code, sync_counter, unsigned, ByteOrder, CobId, FrameFormat, MessageKind,
    MessageLayout, Sender, SignalLayout,
};
use crate::protocol::{ControlWord, EmitError, NodeRole, ParseError, SyncCounter};

/// `control_word`: CiA 408-style bits, see
/// [`ControlWord`].
pub const CONTROL_WORD: SignalLayout = unsigned("control_word", 0, 16, 0, 0xFFFF);
/// `current_setpoint`: torque-motor current, 1 µA per count, ±1 A.
pub const CURRENT_SETPOINT: SignalLayout = SignalLayout {
    name: "current_setpoint",
    start_bit: 16,
    size: 32,
    byte_order: ByteOrder::LittleEndian,
    signed: true,
    factor: 1e-6,
    offset: 0.0,
    raw_min: -1_000_000,
    raw_max: 1_000_000,
    unit: "A",
};
/// `sync_counter` of the cycle the command belongs to.
pub const SYNC_COUNTER: SignalLayout = sync_counter(48);
/// The message.
pub const MESSAGE: MessageLayout = MessageLayout {
    kind: MessageKind::ValveCommand,
    name: "valve_command",
    cob_id: CobId::Node {
        function_code: function_code::RPDO1,
        node: NodeRole::Valve,
    },
    sender: Sender::Node(NodeRole::Controller),
    len: 7,
    format: FrameFormat::Classic,
    signals: &[CONTROL_WORD, CURRENT_SETPOINT, SYNC_COUNTER],
};

/// The control word's reserved bits, as a mask of the signal.
pub(super) const RESERVED: u64 = ControlWord::RESERVED_MASK as u64;

/// `valve_command`: the controller's command to the valve for one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveCommand {
    /// Device control word.
    pub control_word: ControlWord,
    /// Torque-motor current setpoint, A (1 µA resolution, ±1 A).
    pub current_setpoint_a: f64,
    /// Counter of the SYNC of this cycle.
    pub sync_counter: SyncCounter,
}

impl MessageRepr for ValveCommand {
    const LAYOUT: &'static MessageLayout = &MESSAGE;
    type EmitError = EmitError;

    fn decode(_node: NodeRole, data: &Payload) -> Result<Self, ParseError> {
        ValveCommand::read(&Reader::new(&MESSAGE, data))
    }

    fn encode(&self, data: &mut Payload) -> Result<(), EmitError> {
        self.write(&mut Writer::new(&MESSAGE, data))
    }
}

impl ValveCommand {
    /// This command as the message of the bus's mode: `valve_command`, or
    /// with `fd` `valve_command_fd` carrying no dither (a test tool's or
    /// an open-loop master's command; the controller sends its dither in
    /// it, `control::cycle`).
    pub fn into_message(self, fd: bool) -> super::Message {
        if fd {
            super::Message::ValveCommandFd(super::ValveCommandFd {
                command: self,
                dither_current_a: 0.0,
                dither_half_period_cycles: 0,
            })
        } else {
            super::Message::ValveCommand(self)
        }
    }

    /// The three signals, from bytes 0..7 of `valve_command` or of
    /// `valve_command_fd`, which starts with them.
    pub(super) fn read(r: &Reader<'_>) -> Result<Self, ParseError> {
        Ok(ValveCommand {
            control_word: ControlWord(r.word(&CONTROL_WORD, RESERVED)?),
            current_setpoint_a: r.physical(&CURRENT_SETPOINT)?,
            sync_counter: r.counter(&SYNC_COUNTER)?,
        })
    }

    /// The three signals into bytes 0..7.
    pub(super) fn write(&self, w: &mut Writer<'_>) -> Result<(), EmitError> {
        w.word(&CONTROL_WORD, u64::from(self.control_word.0), RESERVED)?;
        w.physical(&CURRENT_SETPOINT, self.current_setpoint_a)?;
        w.exact(&SYNC_COUNTER, u64::from(self.sync_counter.get()));
        Ok(())
    }
}
