//! Why a node may not be used, and what the bus showed while the master
//! waited for one that never came.

use crate::canopen::od::{DataType, ObjectAddress, Value};
use crate::canopen::sdo::{SdoError, StartError};
use crate::canopen::{Duration, NodeId};

/// What the bus carried while the master waited for a node that never
/// came: the clue to why.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BusSeen {
    /// Frames received.
    pub frames: u32,
    /// Nodes whose heartbeat or boot-up came, one bit per id.
    pub nodes: u128,
    /// The controller reported that nobody acknowledges our frames.
    pub unacknowledged: bool,
}

impl BusSeen {
    /// The node ids that sent heartbeats or boot-ups, ascending.
    pub fn nodes(&self) -> impl Iterator<Item = u8> + '_ {
        (1..=127u8).filter(|n| self.nodes & (1u128 << n) != 0)
    }
}

impl core::fmt::Display for BusSeen {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        if self.unacknowledged {
            return f.write_str(
                "no other node acknowledges on the bus (nothing else is powered or connected)",
            );
        }
        if self.frames == 0 {
            return f.write_str("nothing at all was seen on the bus");
        }
        if self.nodes == 0 {
            return write!(
                f,
                "{} frames were seen, but no heartbeat or boot-up of any node",
                self.frames
            );
        }
        f.write_str("only other nodes were seen (heartbeat or boot-up of")?;
        for n in self.nodes() {
            write!(f, " {n:#04x}")?;
        }
        f.write_str(")")
    }
}

/// Which identity entry did not match.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IdentityField {
    /// 0x1018:01.
    VendorId,
    /// 0x1018:02.
    ProductCode,
}

impl IdentityField {
    fn describe(self) -> &'static str {
        match self {
            IdentityField::VendorId => "vendor id 0x1018:01",
            IdentityField::ProductCode => "product code 0x1018:02",
        }
    }
}

/// Why a node may not be used. Every variant names the node; those about
/// an object name it too.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum BootError {
    /// No boot-up and no heartbeat within the boot timeout.
    #[error("node {node} sent no boot-up message or heartbeat within {} ms: {seen}", waited.as_millis())]
    NeverBooted {
        /// The node.
        node: NodeId,
        /// How long the master waited.
        waited: Duration,
        /// What the bus carried meanwhile.
        seen: BusSeen,
    },
    /// 0x1000 is not the configured device type.
    #[error("node {node} is not the configured device: its device type 0x1000 is {found:#010x}, expected {expected:#010x}")]
    DeviceType {
        /// The node.
        node: NodeId,
        /// Configured.
        expected: u32,
        /// Read.
        found: u32,
    },
    /// A checked identity entry differs (or the node has none).
    #[error("node {node} is not the configured device: its {} is {}, expected {expected:#010x}", field.describe(), OrAbsent(*found))]
    Identity {
        /// The node.
        node: NodeId,
        /// Which entry.
        field: IdentityField,
        /// Configured.
        expected: u32,
        /// Read (`None`: the node has no such entry).
        found: Option<u32>,
    },
    /// An SDO transfer failed: the node, the object and the abort code.
    #[error(transparent)]
    Sdo(SdoError),
    /// An SDO transfer could not start (a value longer than the buffer).
    #[error("node {node} object {address}: {error}")]
    Unsendable {
        /// The node.
        node: NodeId,
        /// The object.
        address: ObjectAddress,
        /// Why.
        error: StartError,
    },
    /// A second response came to one request.
    #[error("node id {node} is answered by two devices: a second SDO response to {address} came")]
    AnsweredTwice {
        /// The node id.
        node: NodeId,
        /// The object of the request answered twice.
        address: ObjectAddress,
    },
    /// An upload's length does not fit the object's type.
    #[error("node {node} object {address}: {len} bytes read, expected a {}", data_type.name())]
    WrongLength {
        /// The node.
        node: NodeId,
        /// The object.
        address: ObjectAddress,
        /// Bytes read.
        len: usize,
        /// The type expected.
        data_type: DataType,
    },
    /// An object read back differs from what was written.
    #[error("node {node} object {address} reads back {read} after {wrote} was written: the device did not take the configuration")]
    ReadBack {
        /// The node.
        node: NodeId,
        /// The object.
        address: ObjectAddress,
        /// Written.
        wrote: Value,
        /// Read.
        read: Value,
    },
    /// Boot-up messages kept coming during the configuration.
    #[error(
        "node {node} sent {count} boot-up messages during its configuration: it keeps resetting"
    )]
    KeepsResetting {
        /// The node.
        node: NodeId,
        /// Boot-ups seen.
        count: u8,
    },
}

impl BootError {
    /// The node the error is about.
    pub fn node(&self) -> NodeId {
        match *self {
            BootError::NeverBooted { node, .. }
            | BootError::DeviceType { node, .. }
            | BootError::Identity { node, .. }
            | BootError::Unsendable { node, .. }
            | BootError::AnsweredTwice { node, .. }
            | BootError::WrongLength { node, .. }
            | BootError::ReadBack { node, .. }
            | BootError::KeepsResetting { node, .. } => node,
            BootError::Sdo(e) => e.node,
        }
    }
}

struct OrAbsent(Option<u32>);

impl core::fmt::Display for OrAbsent {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.0 {
            Some(v) => write!(f, "{v:#010x}"),
            None => f.write_str("absent"),
        }
    }
}
