//! `emcy_{node}` (0x080 + node id), CiA 301 layout.

use super::{MessageRepr, Payload, Reader, Writer};
use crate::protocol::layout::{
    function_code, unsigned, CobId, FrameFormat, MessageKind, MessageLayout, Sender, SignalLayout,
};
use crate::protocol::{EmcyCode, EmitError, ErrorRegister, NodeRole, ParseError};

/// `error_code`: [`EmcyCode`].
pub const ERROR_CODE: SignalLayout = unsigned("error_code", 0, 16, 0, 0xFFFF);
/// `error_register`: [`ErrorRegister`].
pub const ERROR_REGISTER: SignalLayout = unsigned("error_register", 16, 8, 0, 0xFF);
/// `vendor_data`: five manufacturer-specific bytes.
pub const VENDOR_DATA: SignalLayout = unsigned("vendor_data", 24, 40, 0, 0xFF_FFFF_FFFF);
/// The message.
pub const MESSAGE: MessageLayout = MessageLayout {
    kind: MessageKind::Emcy,
    name: "emcy",
    cob_id: CobId::EveryNode {
        function_code: function_code::SYNC_EMCY,
    },
    sender: Sender::AddressedNode,
    len: 8,
    format: FrameFormat::Classic,
    signals: &[ERROR_CODE, ERROR_REGISTER, VENDOR_DATA],
};

/// `emcy_{node}`: CiA 301 emergency object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Emcy {
    /// The producer.
    pub node: NodeRole,
    /// Emergency error code.
    pub error_code: EmcyCode,
    /// Error register (object 0x1001).
    pub error_register: ErrorRegister,
    /// Manufacturer-specific bytes 3..=7 of the frame.
    pub vendor_data: [u8; 5],
}

impl MessageRepr for Emcy {
    const LAYOUT: &'static MessageLayout = &MESSAGE;
    type EmitError = EmitError;

    fn node(&self) -> NodeRole {
        self.node
    }

    fn decode(node: NodeRole, data: &Payload) -> Result<Self, ParseError> {
        let r = Reader::new(&MESSAGE, data);
        let error_code = EmcyCode(r.unsigned(&ERROR_CODE)?);
        let error_register =
            ErrorRegister(r.word(&ERROR_REGISTER, u64::from(ErrorRegister::RESERVED_MASK))?);
        let v = r.raw(&VENDOR_DATA)?.to_le_bytes();
        Ok(Emcy {
            node,
            error_code,
            error_register,
            vendor_data: [v[0], v[1], v[2], v[3], v[4]],
        })
    }

    fn encode(&self, data: &mut Payload) -> Result<(), EmitError> {
        let mut w = Writer::new(&MESSAGE, data);
        w.exact(&ERROR_CODE, u64::from(self.error_code.0));
        w.word(
            &ERROR_REGISTER,
            u64::from(self.error_register.0),
            u64::from(ErrorRegister::RESERVED_MASK),
        )?;
        let v = self.vendor_data;
        w.exact(
            &VENDOR_DATA,
            u64::from_le_bytes([v[0], v[1], v[2], v[3], v[4], 0, 0, 0]),
        );
        Ok(())
    }
}
