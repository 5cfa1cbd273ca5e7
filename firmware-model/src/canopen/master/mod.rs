//! The NMT master's boot sequence for one node, sans-IO: fed received
//! frames and `now`, it returns the frames to send and, at the end, the
//! node's identity or the reason it may not be used.
//!
//! ```text
//! NodeBoot::new(config, now)
//!   wait for boot-up (0x700+n [00]) or a heartbeat ── boot_timeout ──► NeverBooted { what the bus showed }
//!     (a heartbeat in operational or stopped: NMT enter pre-operational first)
//!   SDO upload 0x1000            ─► DeviceType unless = the configured device type
//!   SDO upload 0x1018:01..=04    ─► Identity unless vendor / product are as configured
//!   SDO download each write      (index:sub = value, in order)
//!   SDO upload each written object, once, its last value ─► ReadBack unless equal
//!   NMT start (0x000 [01 n])     ─► Ok(Booted)
//! ```
//!
//! A boot-up message in the middle starts the sequence again (the node
//! reset and lost what was written); a second response to one request
//! means two devices answer to the node id ([`BootError::AnsweredTwice`]).
//! One [`NodeBoot`] per node: the shell feeds every frame to each.
//!
//! One concept per module: `boot` the sequence ([`NodeBoot`]), `error`
//! why a node may not be used ([`BootError`], [`BusSeen`]),
//! `configuration` what servod writes to its devices
//! ([`valve_configuration`]).

use super::nmt::NmtState;
use super::od::{ObjectAddress, Value};
use super::{Duration, NodeId};

mod boot;
mod configuration;
mod error;

pub use boot::{BootOutput, NodeBoot};
pub use configuration::{device_configuration, pdo_configuration, valve_configuration};
pub use error::{BootError, BusSeen, IdentityField};

/// Bytes one transfer of the boot sequence carries (numeric objects, and
/// short strings).
pub const BOOT_SDO_BYTES: usize = 8;

/// Boot-up messages during one node's configuration before it counts as
/// resetting without end.
pub const MAX_RESTARTS: u8 = 3;

/// 0x1000.
const DEVICE_TYPE: ObjectAddress = ObjectAddress {
    index: 0x1000,
    sub: 0,
};

/// Sub-indices of 0x1018 read: vendor id, product code, revision, serial.
const IDENTITY_SUBS: u8 = 4;

/// One write of the configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Write {
    /// The object.
    pub address: ObjectAddress,
    /// Its new value (the variant is the data type on the wire).
    pub value: Value,
}

/// What the master expects of one node and writes to it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeConfig<'a> {
    /// Its node id.
    pub node: NodeId,
    /// The expected 0x1000 (all 32 bits).
    pub device_type: u32,
    /// The expected 0x1018:01, if checked.
    pub vendor_id: Option<u32>,
    /// The expected 0x1018:02, if checked.
    pub product_code: Option<u32>,
    /// How long to wait for its boot-up or heartbeat.
    pub boot_timeout: Duration,
    /// How long the node may take to answer each SDO request.
    pub sdo_timeout: Duration,
    /// Written in order, then read back.
    pub writes: &'a [Write],
}

/// How the node showed it was there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrival {
    /// Its boot-up message.
    BootUp,
    /// A heartbeat in this state (it had booted before the master came).
    Heartbeat(NmtState),
}

/// 0x1018 as read; the sub-indices after the vendor id are optional in
/// CiA 301 (`None`: the node has no such sub-index).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Identity {
    /// 0x1018:01.
    pub vendor_id: u32,
    /// 0x1018:02.
    pub product_code: Option<u32>,
    /// 0x1018:03.
    pub revision: Option<u32>,
    /// 0x1018:04.
    pub serial_number: Option<u32>,
}

/// A node configured and started.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Booted {
    /// Its node id.
    pub node: NodeId,
    /// How it arrived.
    pub arrival: Arrival,
    /// 0x1000.
    pub device_type: u32,
    /// 0x1018.
    pub identity: Identity,
    /// Objects written (and read back).
    pub written: usize,
}

#[cfg(test)]
mod tests;
