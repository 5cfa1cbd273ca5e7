//! What the codec reports: why a frame was rejected, why a message could not
//! be put into a frame.

use thiserror::Error;

/// Why a received frame was rejected. Each cause has its own variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum ParseError {
    /// No message of the protocol has this 11-bit id (with the configured
    /// node ids); also any id above 0x7FF.
    #[error("unknown CAN id {id:#05x}")]
    UnknownId {
        /// The id received.
        id: u16,
    },
    /// A 29-bit id: the protocol uses 11-bit ids only.
    #[error("extended CAN id {id:#010x}: the protocol uses 11-bit ids")]
    ExtendedId {
        /// The id received.
        id: u32,
    },
    /// A remote (RTR) frame: the protocol uses none.
    #[error("remote frame on id {id:#05x}")]
    RemoteFrame {
        /// The id received (standard ids as is, extended ids too).
        id: u32,
    },
    /// A known id with the wrong number of data bytes.
    #[error("`{message}` has {expected} data bytes, got {actual}")]
    WrongLength {
        /// The message the id belongs to.
        message: &'static str,
        /// Its length.
        expected: u8,
        /// The length received.
        actual: usize,
    },
    /// A raw value outside the signal's range (or not one of its
    /// enumerated values).
    #[error("`{message}.{signal}` has out-of-range raw value {raw}")]
    OutOfRange {
        /// The message.
        message: &'static str,
        /// The signal.
        signal: &'static str,
        /// The raw value received.
        raw: i64,
    },
    /// Reserved bits of a bit-field signal are set.
    #[error("`{message}.{signal}` has reserved bits {bits:#x} set")]
    ReservedBits {
        /// The message.
        message: &'static str,
        /// The signal.
        signal: &'static str,
        /// The reserved bits that were set.
        bits: u64,
    },
}

/// Why a message could not be put into a frame. Each names the signal.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum EmitError {
    /// The value is NaN or infinite.
    #[error("`{message}.{signal}` must be finite")]
    NotFinite {
        /// The message.
        message: &'static str,
        /// The signal.
        signal: &'static str,
    },
    /// The value is outside the signal's range.
    #[error("`{message}.{signal}` value {value} is out of range")]
    OutOfRange {
        /// The message.
        message: &'static str,
        /// The signal.
        signal: &'static str,
        /// The rejected value (physical units).
        value: f64,
    },
    /// Reserved bits of a bit-field signal are set.
    #[error("`{message}.{signal}` has reserved bits {bits:#x} set")]
    ReservedBits {
        /// The message.
        message: &'static str,
        /// The signal.
        signal: &'static str,
        /// The reserved bits that were set.
        bits: u64,
    },
}

/// A message whose types hold only encodable values ([`SyncObject`],
/// [`Heartbeat`]) cannot fail to emit: its error type is `Infallible`,
/// which converts into any [`EmitError`].
///
/// [`SyncObject`]: super::SyncObject
/// [`Heartbeat`]: super::Heartbeat
impl From<core::convert::Infallible> for EmitError {
    fn from(never: core::convert::Infallible) -> Self {
        match never {}
    }
}
