//! SDO (CiA 301 §7.2.4): expedited and segmented upload and download
//! between a client ([`SdoClient`], the NMT master's side) and the server
//! of each node ([`SdoServer`]), with the abort codes of [`SdoAbort`].
//!
//! Every SDO frame has 8 bytes: the command specifier in byte 0, the
//! multiplexer (index little-endian, sub-index) in bytes 1..=3 of
//! initiate and abort frames, data or size in bytes 4..=7; segments carry
//! up to 7 data bytes in bytes 1..=7 and a toggle bit that alternates from
//! 0. Block transfer is not implemented (the largest object of the
//! product's devices, a device name, is a few segments long): a server
//! answers a block request with [`SdoAbort::CommandSpecifier`], as CiA 301
//! allows.

mod abort;
mod client;
mod server;

pub use abort::SdoAbort;
pub use client::{
    ClientOutput, Completed, Direction, DownloadMode, Response, SdoClient, SdoData, SdoError, Side,
    StartError,
};
pub use server::{SdoServer, ServerCounters};

use super::frame;
use super::od::ObjectAddress;
use super::Frame;

/// Client command specifiers (bits 7..=5 of byte 0, client to server).
pub(crate) mod ccs {
    /// Download segment.
    pub(crate) const DOWNLOAD_SEGMENT: u8 = 0;
    /// Initiate download.
    pub(crate) const INITIATE_DOWNLOAD: u8 = 1;
    /// Initiate upload.
    pub(crate) const INITIATE_UPLOAD: u8 = 2;
    /// Upload segment.
    pub(crate) const UPLOAD_SEGMENT: u8 = 3;
    /// Abort transfer (same value both ways).
    pub(crate) const ABORT: u8 = 4;
}

/// Server command specifiers (bits 7..=5 of byte 0, server to client).
pub(crate) mod scs {
    /// Upload segment.
    pub(crate) const UPLOAD_SEGMENT: u8 = 0;
    /// Download segment.
    pub(crate) const DOWNLOAD_SEGMENT: u8 = 1;
    /// Initiate upload.
    pub(crate) const INITIATE_UPLOAD: u8 = 2;
    /// Initiate download.
    pub(crate) const INITIATE_DOWNLOAD: u8 = 3;
}

/// Bit 4 of a segment's byte 0: the toggle bit.
pub(crate) const TOGGLE: u8 = 0x10;

/// The command specifier of byte 0.
pub(crate) const fn specifier(byte0: u8) -> u8 {
    byte0 >> 5
}

/// The multiplexer of an initiate or abort frame.
pub(crate) fn address_of(data: &[u8; 8]) -> ObjectAddress {
    ObjectAddress {
        index: u16::from_le_bytes([data[1], data[2]]),
        sub: data[3],
    }
}

/// An initiate or abort frame: byte 0, the multiplexer, 4 bytes.
pub(crate) fn initiate_frame(id: u16, byte0: u8, address: ObjectAddress, tail: [u8; 4]) -> Frame {
    let [lo, hi] = address.index.to_le_bytes();
    let [a, b, c, d] = tail;
    frame(id, &[byte0, lo, hi, address.sub, a, b, c, d])
}

/// An abort frame (same layout both ways).
pub(crate) fn abort_frame(id: u16, address: ObjectAddress, abort: SdoAbort) -> Frame {
    initiate_frame(id, ccs::ABORT << 5, address, abort.code().to_le_bytes())
}

/// A segment frame: byte 0 and up to 7 data bytes, zero-padded to 8.
pub(crate) fn segment_frame(id: u16, byte0: u8, data: &[u8]) -> Frame {
    let mut d = [0u8; 8];
    d[0] = byte0;
    let n = data.len().min(7);
    d[1..=n].copy_from_slice(&data[..n]);
    frame(id, &d)
}

/// Byte 0 of a segment: toggle, the number of unused bytes (7 − `len`),
/// and c (last segment).
pub(crate) const fn segment_byte0(specifier: u8, toggle: bool, len: usize, last: bool) -> u8 {
    let unused = (7 - if len > 7 { 7 } else { len }) as u8;
    (specifier << 5) | if toggle { TOGGLE } else { 0 } | (unused << 1) | last as u8
}

/// The 8 data bytes of an SDO frame, or `None` if it has another length.
pub(crate) fn sdo_bytes(frame: &Frame) -> Option<[u8; 8]> {
    frame.data().try_into().ok()
}
