//! EMCY (CiA 301 §7.2.7): the emergency producer of a node with its error
//! register (object 0x1001) and pre-defined error field (object 0x1003,
//! the error history, newest first), and the consumer side's parser.
//!
//! An EMCY frame (0x080 + node id, 8 bytes): error code (UNSIGNED16, LE),
//! error register, five manufacturer-specific bytes. Code 0x0000 is "error
//! reset or no error".

use super::{frame, function_code, node_of, Frame, NodeId};

/// Bit 0 of the error register: generic error, set while any error is.
pub const GENERIC: u8 = 1 << 0;

/// One emergency message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct EmcyMessage {
    /// The producer.
    pub node: NodeId,
    /// The emergency error code (0 = error reset).
    pub error_code: u16,
    /// The error register (0x1001) when it was sent.
    pub error_register: u8,
    /// Manufacturer-specific bytes 3..=7.
    pub vendor: [u8; 5],
}

impl EmcyMessage {
    /// The EMCY frame, or `None` if `frame` is not 8 bytes on
    /// 0x081..=0x0FF.
    pub fn parse(frame: &Frame) -> Option<EmcyMessage> {
        let node = node_of(frame.id(), function_code::EMCY)?;
        let d: [u8; 8] = frame.data().try_into().ok()?;
        Some(EmcyMessage {
            node,
            error_code: u16::from_le_bytes([d[0], d[1]]),
            error_register: d[2],
            vendor: [d[3], d[4], d[5], d[6], d[7]],
        })
    }

    /// Its frame.
    #[must_use = "the EMCY must be sent"]
    pub fn emit(&self) -> Frame {
        let [lo, hi] = self.error_code.to_le_bytes();
        let v = self.vendor;
        frame(
            self.node.cob_id(function_code::EMCY),
            &[lo, hi, self.error_register, v[0], v[1], v[2], v[3], v[4]],
        )
    }

    /// Whether it reports the end of all errors (code 0x0000).
    pub fn is_reset(&self) -> bool {
        self.error_code == 0
    }
}

/// The emergency producer of one node with an error history of `H`
/// entries (0x1003 sub-indices 1..=H).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EmcyProducer<const H: usize> {
    node: NodeId,
    register: u8,
    /// Newest first; `count` of them valid.
    history: [u32; H],
    count: usize,
}

impl<const H: usize> EmcyProducer<H> {
    /// A producer with no error.
    pub fn new(node: NodeId) -> Self {
        EmcyProducer {
            node,
            register: 0,
            history: [0; H],
            count: 0,
        }
    }

    /// The error register (object 0x1001).
    pub fn error_register(&self) -> u8 {
        self.register
    }

    /// The number of errors in the history (0x1003 sub-index 0).
    pub fn history_len(&self) -> u8 {
        u8::try_from(self.count).unwrap_or(u8::MAX)
    }

    /// History entry `sub` (0x1003 sub-index 1 = newest): error code in
    /// bits 0..=15, manufacturer information (the first two vendor bytes)
    /// in bits 16..=31. `None` past the recorded errors.
    pub fn history(&self, sub: u8) -> Option<u32> {
        let i = usize::from(sub).checked_sub(1)?;
        (i < self.count).then(|| self.history[i])
    }

    /// Records an error: sets `register_bits` and the generic bit, pushes
    /// it onto the history (dropping the oldest when full), and returns the
    /// EMCY to send.
    #[must_use = "the EMCY must be sent"]
    pub fn raise(&mut self, error_code: u16, register_bits: u8, vendor: [u8; 5]) -> Frame {
        self.register |= register_bits | GENERIC;
        if H > 0 {
            self.history.copy_within(0..H - 1, 1);
            self.history[0] = u32::from(error_code)
                | (u32::from(u16::from_le_bytes([vendor[0], vendor[1]])) << 16);
            self.count = (self.count + 1).min(H);
        }
        EmcyMessage {
            node: self.node,
            error_code,
            error_register: self.register,
            vendor,
        }
        .emit()
    }

    /// All errors are gone: clears the register and returns the EMCY
    /// "error reset" (code 0x0000). The history is kept.
    #[must_use = "the EMCY must be sent"]
    pub fn reset(&mut self) -> Frame {
        self.register = 0;
        EmcyMessage {
            node: self.node,
            error_code: 0,
            error_register: 0,
            vendor: [0; 5],
        }
        .emit()
    }

    /// A write to 0x1003 sub-index 0: 0 clears the history; any other
    /// value is refused (CiA 301: abort 0x06090030).
    pub fn write_history_len(&mut self, value: u8) -> Result<(), crate::canopen::sdo::SdoAbort> {
        if value != 0 {
            return Err(crate::canopen::sdo::SdoAbort::InvalidValue);
        }
        self.history = [0; H];
        self.count = 0;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raise_reset_and_history() {
        let n = NodeId::new(0x10).unwrap();
        let mut p = EmcyProducer::<2>::new(n);
        let f = p.raise(0x8130, 1 << 4, [0xAA, 0xBB, 0, 0, 1]);
        assert_eq!(f.id(), 0x090);
        assert_eq!(f.data(), &[0x30, 0x81, 0x11, 0xAA, 0xBB, 0, 0, 1]);
        assert_eq!(p.error_register(), 0x11);
        assert_eq!(p.history(1), Some(0xBBAA_8130));
        assert_eq!(p.history(0), None);
        let _ = p.raise(0x2310, 1 << 1, [0; 5]);
        let _ = p.raise(0x1000, 0, [0; 5]);
        assert_eq!(p.history_len(), 2, "capacity 2: the oldest was dropped");
        assert_eq!(
            (p.history(1), p.history(2), p.history(3)),
            (Some(0x1000), Some(0x2310), None)
        );
        let r = EmcyMessage::parse(&p.reset()).unwrap();
        assert!(r.is_reset());
        assert_eq!((r.node, r.error_register, p.error_register()), (n, 0, 0));
        assert_eq!(p.history_len(), 2, "reset keeps the history");
        assert!(p.write_history_len(1).is_err());
        assert_eq!(p.history_len(), 2);
        p.write_history_len(0).unwrap();
        assert_eq!((p.history_len(), p.history(1)), (0, None));
        let parsed = EmcyMessage::parse(&f).unwrap();
        assert_eq!(parsed.emit(), f);
        assert_eq!(
            EmcyMessage::parse(&Frame::new(0x080, &[0; 8]).unwrap()),
            None,
            "SYNC"
        );
        assert_eq!(
            EmcyMessage::parse(&Frame::new(0x090, &[0; 7]).unwrap()),
            None
        );
    }
}
