//! What the real-time cycle needs of a CAN bus: send a frame, and receive
//! frames until an absolute deadline. Two implementations: SocketCAN
//! ([`crate::run::socketcan_bus`]) and an in-process loopback to a simulated
//! rig ([`crate::run::loopback`]), so that `servod bench loop` runs the same
//! cycle on a machine without CAN.

use firmware_model::protocol::{Frame, Payload, MAX_DATA_LEN};

use crate::run::rt_sys::Nanos;

/// A received frame: raw 11-bit id (or a marker for error/extended/remote
/// frames) and up to 64 data bytes (8 for a classic frame).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RxFrame {
    /// The 11-bit id.
    pub id: u16,
    /// The raw id word as the socket gave it (`CAN_*_FLAG` bits included):
    /// for an error frame, `CAN_ERR_FLAG` and its classes.
    pub id_word: u32,
    /// Data length.
    pub len: u8,
    /// Data bytes (past `len`: zero).
    pub data: Payload,
    /// What kind of frame it was.
    pub kind: RxKind,
}

/// Frames other than 11-bit data frames (classic or FD) are counted, not
/// parsed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RxKind {
    /// A data frame (classic or FD) with an 11-bit id.
    Data,
    /// A CAN error frame (bus error, controller problem, bus-off …).
    Error,
    /// An extended-id or remote frame: not of this protocol.
    Foreign,
}

impl RxFrame {
    /// The data bytes.
    pub fn data(&self) -> &[u8] {
        &self.data[..usize::from(self.len).min(MAX_DATA_LEN)]
    }
}

/// Result of a send.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SendOutcome {
    /// Queued to the interface.
    Sent,
    /// The interface's transmit queue was full (ENOBUFS) or the bus
    /// unavailable: the frame is dropped and counted.
    Dropped,
}

/// A CAN bus as the real-time cycle sees it. Implementations must not
/// allocate, lock or block beyond the given deadline.
pub trait Bus {
    /// Sends one frame without blocking.
    fn send(&mut self, frame: &Frame) -> SendOutcome;
    /// The next received frame, waiting at most until `deadline_ns`
    /// (CLOCK_MONOTONIC); `None` when the deadline passes first.
    fn recv_until(&mut self, deadline_ns: Nanos) -> Option<RxFrame>;
    /// Frames the kernel dropped because our socket's receive queue was
    /// full, since the socket opened (`SO_RXQ_OVFL`); 0 where none can be.
    fn rx_dropped(&self) -> u32 {
        0
    }
    /// The interface's name, for messages.
    fn iface(&self) -> &str {
        "the loopback bus"
    }
    /// The CAN interface, for a socket of the supervisor's own on it (the
    /// MCAP record's frame channel); `None` for the loopback bus.
    fn can_interface(&self) -> Option<&str> {
        None
    }
}

/// An error frame as the real-time thread hands it to the supervisor,
/// unparsed: fixed size, no allocation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RawErrorFrame {
    /// The id word (`CAN_ERR_FLAG` and the classes).
    pub id_word: u32,
    /// The eight data bytes.
    pub data: [u8; 8],
}
