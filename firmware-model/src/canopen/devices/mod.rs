//! The object dictionaries of the product's CANopen devices, one table per
//! node: [`valve`] (CiA 408 fluid power) and [`sensor`] (CiA 406 linear
//! encoder). Each table is the source of the node's [`Dictionary`], of its
//! EDS file (`firmware-model/protocol/*.eds`) and of the tests; the
//! CiA 301 communication objects both share are here.
//!
//! [`Dictionary`]: crate::canopen::od::Dictionary

pub mod sensor;
pub mod valve;

/// Capacity of the error history 0x1003 (sub-indices 1..=8).
pub const ERROR_HISTORY_LEN: usize = 8;

/// Vendor id in 0x1018:01. 0: the simulated devices have no CiA-assigned
/// vendor id, and claim none.
pub const VENDOR_ID: u32 = 0;

/// Revision number in 0x1018:03: major 1 (this dictionary layout), minor 0.
pub const REVISION: u32 = 0x0001_0000;

/// 0x1009 manufacturer hardware version.
pub const HARDWARE_VERSION: &str = "simulated";

/// 0x100A manufacturer software version (the dictionary's revision, so that
/// the EDS files change only when a table does).
pub const SOFTWARE_VERSION: &str = "servo-can 1.0";

/// Default 0x1017 producer heartbeat time, ms.
pub const HEARTBEAT_TIME_MS: u16 = 100;

/// A VAR object whose name is its sub-object's.
macro_rules! var {
    ($index:expr, $sub:expr) => {
        $crate::canopen::od::Object {
            index: $index,
            name: $sub.name,
            kind: $crate::canopen::od::ObjectKind::Var,
            subs: &[$sub],
        }
    };
}
pub(crate) use var;

/// 0x1000 device type: profile number in bits 0..=15, profile-specific
/// information in bits 16..=31.
pub(crate) const fn device_type(profile: u16, additional: u16) -> u32 {
    ((additional as u32) << 16) | profile as u32
}

/// A device's table: the CiA 301 objects 0x1000..=0x1018 both nodes have
/// (device type, error register, error history, SYNC and EMCY COB-IDs,
/// name and versions, heartbeat time, identity), then `$rest`, the
/// objects from 0x1400 on in index order. Callers import `Object`,
/// `ObjectKind`, `SubObject`, `Value` and `var`.
///
/// * 0x1003: writing 0 to sub-index 0 clears the history.
/// * 0x1005: the node consumes SYNC on 0x080.
/// * 0x1014: EMCY on 0x080 + node id.
/// * 0x1017: producer heartbeat time, ms (0 = off); a write restarts the
///   heartbeat at the new period.
macro_rules! device_table {
    (
        device_type: $device_type:expr,
        name: $name:expr,
        product_code: $product_code:expr,
        serial_number: $serial_number:expr;
        $($rest:expr),* $(,)?
    ) => {
        &[
            var!(0x1000, SubObject::ro(0, "Device type", Value::U32($device_type))),
            var!(0x1001, SubObject::ro(0, "Error register", Value::U8(0))),
            Object {
                index: 0x1003,
                name: "Pre-defined error field",
                kind: ObjectKind::Array,
                subs: &[
                    SubObject::rw(0, "Number of errors", Value::U8(0)),
                    SubObject::ro(1, "Standard error field 1", Value::U32(0)),
                    SubObject::ro(2, "Standard error field 2", Value::U32(0)),
                    SubObject::ro(3, "Standard error field 3", Value::U32(0)),
                    SubObject::ro(4, "Standard error field 4", Value::U32(0)),
                    SubObject::ro(5, "Standard error field 5", Value::U32(0)),
                    SubObject::ro(6, "Standard error field 6", Value::U32(0)),
                    SubObject::ro(7, "Standard error field 7", Value::U32(0)),
                    SubObject::ro(8, "Standard error field 8", Value::U32(0)),
                ],
            },
            var!(0x1005, SubObject::ro(0, "COB-ID SYNC message", Value::U32(0x80))),
            var!(0x1008, SubObject::constant(0, "Manufacturer device name", Value::Str($name))),
            var!(
                0x1009,
                SubObject::constant(
                    0,
                    "Manufacturer hardware version",
                    Value::Str($crate::canopen::devices::HARDWARE_VERSION)
                )
            ),
            var!(
                0x100A,
                SubObject::constant(
                    0,
                    "Manufacturer software version",
                    Value::Str($crate::canopen::devices::SOFTWARE_VERSION)
                )
            ),
            var!(0x1014, SubObject::ro(0, "COB-ID EMCY", Value::U32(0x80)).plus_node_id()),
            var!(
                0x1017,
                SubObject::rw(
                    0,
                    "Producer heartbeat time",
                    Value::U16($crate::canopen::devices::HEARTBEAT_TIME_MS)
                )
            ),
            Object {
                index: 0x1018,
                name: "Identity object",
                kind: ObjectKind::Record,
                subs: &[
                    SubObject::ro(0, "Highest sub-index supported", Value::U8(4)),
                    SubObject::ro(1, "Vendor-ID", Value::U32($crate::canopen::devices::VENDOR_ID)),
                    SubObject::ro(2, "Product code", Value::U32($product_code)),
                    SubObject::ro(3, "Revision number", Value::U32($crate::canopen::devices::REVISION)),
                    SubObject::ro(4, "Serial number", Value::U32($serial_number)),
                ],
            },
            $($rest),*
        ]
    };
}
pub(crate) use device_table;

/// A TPDO communication parameter record (0x1800 + n): COB-ID
/// `function_code` + node id (bit 30: no RTR), synchronous on every SYNC
/// (transmission type 1, the only one the nodes implement), no inhibit
/// time, no event timer.
macro_rules! tpdo_communication {
    ($index:expr, $function_code:expr) => {
        $crate::canopen::od::Object {
            index: $index,
            name: "TPDO communication parameter",
            kind: $crate::canopen::od::ObjectKind::Record,
            subs: &[
                SubObject::ro(0, "Highest sub-index supported", Value::U8(5)),
                SubObject::rw(
                    1,
                    "COB-ID used by TPDO",
                    Value::U32(0x4000_0000 + $function_code),
                )
                .plus_node_id(),
                SubObject::rw(2, "Transmission type", Value::U8(1))
                    .limits(Value::U8(1), Value::U8(1)),
                SubObject::rw(3, "Inhibit time", Value::U16(0)),
                SubObject::rw(5, "Event timer", Value::U16(0)),
            ],
        }
    };
}
pub(crate) use tpdo_communication;
