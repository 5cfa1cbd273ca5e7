//! A CAN data frame with an 11-bit id (classic, or CAN FD up to 64 bytes),
//! and its `embedded-can` impl.

use embedded_can::{Id, StandardId};

/// The largest payload of any frame: a CAN FD frame's 64 bytes.
pub const MAX_DATA_LEN: usize = 64;

/// A payload buffer long enough for any frame ([`MAX_DATA_LEN`] bytes);
/// bytes past a message's length are zero.
pub type Payload = [u8; MAX_DATA_LEN];

/// The data lengths a CAN FD frame can carry above 8 bytes (ISO
/// 11898-1:2015, Table 5: DLC 9..=15).
pub const FD_LENGTHS: [u8; 7] = [12, 16, 20, 24, 32, 48, 64];

/// Whether `len` is a data length some frame can carry: 0..=8 (classic or
/// FD) or one of [`FD_LENGTHS`].
pub const fn is_valid_len(len: usize) -> bool {
    if len <= 8 {
        return true;
    }
    let mut i = 0;
    while i < FD_LENGTHS.len() {
        if FD_LENGTHS[i] as usize == len {
            return true;
        }
        i += 1;
    }
    false
}

/// The length a CAN FD frame needs to carry `len` bytes: `len` up to 8,
/// else the next of [`FD_LENGTHS`] (the padding bytes are sent too);
/// `None` above 64.
pub const fn fd_padded_len(len: usize) -> Option<u8> {
    if len <= 8 {
        return Some(len as u8);
    }
    let mut i = 0;
    while i < FD_LENGTHS.len() {
        if FD_LENGTHS[i] as usize >= len {
            return Some(FD_LENGTHS[i]);
        }
        i += 1;
    }
    None
}

/// A CAN data frame with an 11-bit identifier: 0..=8 data bytes (classic
/// CAN or FD) or 12, 16, 20, 24, 32, 48 or 64 (CAN FD only).
///
/// [`Codec::emit`](super::Codec::emit) produces these; anything that
/// implements [`embedded_can::Frame`] can be parsed
/// ([`Codec::parse_frame`](super::Codec::parse_frame)). Bytes past `len`
/// are always zero, so `==` compares id and payload only. Whether a frame
/// goes on the wire in the classic or the FD format is the bus's choice
/// (`can.fd`); a frame longer than 8 bytes exists only in FD
/// ([`Frame::needs_fd`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Frame {
    id: StandardId,
    len: u8,
    data: Payload,
}

impl Frame {
    /// A frame with the 11-bit `id` and `data`, or `None` if `id > 0x7FF` or
    /// `data`'s length is not one a frame can carry ([`is_valid_len`]).
    pub fn new(id: u16, data: &[u8]) -> Option<Frame> {
        let id = StandardId::new(id)?;
        if !is_valid_len(data.len()) {
            return None;
        }
        let mut buf = [0u8; MAX_DATA_LEN];
        buf[..data.len()].copy_from_slice(data);
        Some(Frame {
            id,
            len: data.len() as u8,
            data: buf,
        })
    }

    /// Builds a frame from parts the codec has already checked
    /// (`len` valid, bytes past `len` zero).
    pub(crate) fn from_parts(id: StandardId, len: u8, data: Payload) -> Frame {
        Frame { id, len, data }
    }

    /// The 11-bit identifier.
    pub fn id(&self) -> u16 {
        self.id.as_raw()
    }

    /// The number of data bytes: 0..=8, or an FD length.
    pub fn len(&self) -> u8 {
        self.len
    }

    /// Whether the frame carries no data.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Whether only the CAN FD format can carry this frame (more than 8
    /// data bytes).
    pub fn needs_fd(&self) -> bool {
        self.len > 8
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lengths() {
        for len in 0..=80usize {
            let want = len <= 8 || FD_LENGTHS.contains(&(len as u8));
            assert_eq!(is_valid_len(len), want, "{len}");
            assert_eq!(
                Frame::new(0x123, &[0u8; 80][..len]).is_some(),
                want,
                "{len}"
            );
        }
        assert_eq!(fd_padded_len(7), Some(7));
        assert_eq!(fd_padded_len(9), Some(12));
        assert_eq!(fd_padded_len(13), Some(16));
        assert_eq!(fd_padded_len(33), Some(48));
        assert_eq!(fd_padded_len(64), Some(64));
        assert_eq!(fd_padded_len(65), None);
        let f = Frame::new(0x390, &[1u8; 16]).expect("FD length");
        assert!(f.needs_fd());
        assert!(!Frame::new(0x390, &[1u8; 8]).expect("classic").needs_fd());
    }
}
