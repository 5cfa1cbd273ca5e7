//! Sans-IO CANopen (CiA 301) for the product's nodes and for an NMT
//! master: network management, heartbeats, SDO, EMCY and the object
//! dictionary, with the device tables of the simulated valve (CiA 408) and
//! position sensor (CiA 406).
//!
//! Like the rest of the crate nothing here allocates, reads a clock or does
//! I/O: each state machine takes the time as `now` (a [`Duration`] since any
//! fixed epoch, monotonic) and the received [`Frame`], and returns the
//! frames to send. The shell sends them.
//!
//! ```text
//!  NMT slave     nmt::NmtSlave        boot() → boot-up; on_frame(NMT) → state, reset requests
//!  heartbeat     heartbeat::Producer  poll(now, state) → 0x700+n every 0x1017 ms
//!                heartbeat::Consumer  on_frame(now, 0x700+n) / poll(now) → BootUp, Seen, Changed, Lost
//!  SDO server    sdo::SdoServer       on_frame(now, 0x600+n, &mut dictionary, &mut hooks) → 0x580+n
//!  SDO client    sdo::SdoClient       start_upload / start_download → 0x600+n; on_frame / poll → Completed
//!  EMCY          emcy::EmcyProducer   raise / reset → 0x080+n, error register 0x1001, history 0x1003
//!  dictionary    od::Dictionary       one static table per device (devices::valve, devices::sensor)
//!  node stack    slave::Slave         all of the node's side in one: NMT + heartbeat + SDO + EMCY + dictionary
//! ```
//!
//! Frames are the protocol module's [`Frame`] (11-bit id, 0..=8 bytes) and
//! heartbeat states its `NmtState`; nothing else of the codec is used, so
//! the codec of the product's PDOs and this layer stay independent. The PDO layouts the
//! dictionaries describe (0x1600, 0x1A00, 0x1A01) are the codec's, and
//! `tests/canopen_tables.rs` checks them against `protocol::layout`.

pub mod devices;
#[cfg(feature = "std")]
pub mod eds;
pub mod emcy;
pub mod heartbeat;
pub mod master;
pub mod nmt;
pub mod od;
pub mod sdo;
pub mod slave;

pub use crate::protocol::Frame;
pub use core::time::Duration;

use thiserror::Error;

/// A CANopen node id, 1..=127.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct NodeId(u8);

/// A node id outside 1..=127.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[error("CANopen node id {0} is outside 1..=127")]
pub struct InvalidNodeId(pub u8);

impl NodeId {
    /// The node id `id`, if it is in 1..=127.
    pub const fn new(id: u8) -> Result<NodeId, InvalidNodeId> {
        if id >= 1 && id <= 127 {
            Ok(NodeId(id))
        } else {
            Err(InvalidNodeId(id))
        }
    }

    /// The raw id.
    pub const fn get(self) -> u8 {
        self.0
    }

    /// `function_code + id`: the COB-ID of this node's object with that
    /// function code (CiA 301 pre-defined connection set).
    pub const fn cob_id(self, function_code: u16) -> u16 {
        function_code + self.0 as u16
    }
}

impl core::fmt::Display for NodeId {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:#04x}", self.0)
    }
}

/// CiA 301 function codes of the pre-defined connection set (the COB-ID is
/// the function code plus the node id, except NMT and SYNC).
pub mod function_code {
    /// NMT node control, COB-ID 0x000 (master to all).
    pub const NMT: u16 = 0x000;
    /// SYNC (COB-ID 0x080 itself) and EMCY (0x080 + node id).
    pub const EMCY: u16 = 0x080;
    /// Transmit PDO 1..=4 (producer's node id).
    pub const TPDO: [u16; 4] = [0x180, 0x280, 0x380, 0x480];
    /// Receive PDO 1..=4 (consumer's node id).
    pub const RPDO: [u16; 4] = [0x200, 0x300, 0x400, 0x500];
    /// SDO server to client (0x580 + server's node id).
    pub const SDO_TX: u16 = 0x580;
    /// SDO client to server (0x600 + server's node id).
    pub const SDO_RX: u16 = 0x600;
    /// NMT error control: boot-up and heartbeat (0x700 + node id).
    pub const HEARTBEAT: u16 = 0x700;
}

/// The node whose `function_code` object a frame with `cob_id` is, if
/// `cob_id` is `function_code + 1..=127`.
pub fn node_of(cob_id: u16, function_code: u16) -> Option<NodeId> {
    let offset = cob_id.checked_sub(function_code)?;
    u8::try_from(offset).ok().and_then(|n| NodeId::new(n).ok())
}

/// The frame of any `embedded_can` driver (socketcan's, …) as this layer's
/// [`Frame`]; `None` for extended-id and remote frames, which the
/// pre-defined connection set never uses.
pub fn standard_frame<F: embedded_can::Frame>(frame: &F) -> Option<Frame> {
    match frame.id() {
        embedded_can::Id::Standard(id) if !frame.is_remote_frame() => {
            Frame::new(id.as_raw(), frame.data())
        }
        _ => None,
    }
}

/// A frame with the 11-bit `id` and at most 8 bytes of `data`.
pub(crate) fn frame(id: u16, data: &[u8]) -> Frame {
    // Invariant: masked to 11 bits and cut to 8 bytes, `Frame::new` cannot
    // refuse it (callers pass function code + node id and ≤ 8 bytes anyway).
    Frame::new(id & 0x7FF, &data[..data.len().min(8)]).expect("11-bit id, at most 8 bytes")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_ids() {
        assert_eq!(NodeId::new(0), Err(InvalidNodeId(0)));
        assert_eq!(NodeId::new(128), Err(InvalidNodeId(128)));
        assert_eq!(NodeId::new(127).map(NodeId::get), Ok(127));
        let n = NodeId::new(0x10).unwrap();
        assert_eq!(n.cob_id(function_code::SDO_RX), 0x610);
        assert_eq!(node_of(0x610, function_code::SDO_RX), Some(n));
        assert_eq!(node_of(0x600, function_code::SDO_RX), None);
        assert_eq!(node_of(0x680, function_code::SDO_RX), None);
        assert_eq!(node_of(0x5FF, function_code::SDO_RX), None);
        assert_eq!(n.to_string(), "0x10");
        let f = Frame::new(0x610, &[0x40, 0x00, 0x10, 0]).unwrap();
        assert_eq!(standard_frame(&f), Some(f));
    }
}
