//! A classic CAN data frame with an 11-bit id, and its `embedded-can` impl.

use embedded_can::{Id, StandardId};

/// A classic CAN data frame with an 11-bit identifier and 0..=8 data bytes.
///
/// [`Codec::emit`](super::Codec::emit) produces these; anything that
/// implements [`embedded_can::Frame`] can be parsed
/// ([`Codec::parse_frame`](super::Codec::parse_frame)). Bytes past `len`
/// are always zero, so `==` compares id and payload only.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Frame {
    id: StandardId,
    len: u8,
    data: [u8; 8],
}

impl Frame {
    /// A frame with the 11-bit `id` and `data`, or `None` if `id > 0x7FF` or
    /// `data` is longer than 8 bytes.
    pub fn new(id: u16, data: &[u8]) -> Option<Frame> {
        let id = StandardId::new(id)?;
        if data.len() > 8 {
            return None;
        }
        let mut buf = [0u8; 8];
        buf[..data.len()].copy_from_slice(data);
        Some(Frame {
            id,
            len: data.len() as u8,
            data: buf,
        })
    }

    /// Builds a frame from parts the codec has already checked
    /// (`len <= 8`, bytes past `len` zero).
    pub(crate) fn from_parts(id: StandardId, len: u8, data: [u8; 8]) -> Frame {
        Frame { id, len, data }
    }

    /// The 11-bit identifier.
    pub fn id(&self) -> u16 {
        self.id.as_raw()
    }

    /// The number of data bytes, 0..=8.
    pub fn len(&self) -> u8 {
        self.len
    }

    /// Whether the frame carries no data.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The data bytes.
    pub fn data(&self) -> &[u8] {
        &self.data[..usize::from(self.len)]
    }
}

impl embedded_can::Frame for Frame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        match id.into() {
            Id::Standard(id) => Frame::new(id.as_raw(), data),
            Id::Extended(_) => None,
        }
    }

    /// Remote frames are not part of the protocol: always `None`.
    fn new_remote(_id: impl Into<Id>, _dlc: usize) -> Option<Self> {
        None
    }

    fn is_extended(&self) -> bool {
        false
    }

    fn is_remote_frame(&self) -> bool {
        false
    }

    fn id(&self) -> Id {
        Id::Standard(self.id)
    }

    fn dlc(&self) -> usize {
        usize::from(self.len)
    }

    fn data(&self) -> &[u8] {
        Frame::data(self)
    }
}
