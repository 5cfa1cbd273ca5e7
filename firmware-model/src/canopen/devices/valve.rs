//! The servo valve's object dictionary (CiA 301 + CiA 408, fluid power).
//!
//! # Profile objects, and why these
//!
//! * 0x1000 = 0x0000_0198: CiA 408 (0x198) in bits 0..=15, no
//!   profile-specific bits.
//! * 0x6040 control word / 0x6041 status word: the D, H, M, R bits the
//!   codec's `ControlWord` / `StatusWord` carry (bits 4 and 5 of the status
//!   word are this product's fault and limit bits).
//! * 0x6042 device mode = 1, "setpoint input via bus": the only source the
//!   valve has.
//! * 0x6043 control mode = −1, manufacturer specific (CiA 408 leaves the
//!   negative values to the manufacturer): torque-motor current control.
//!   CiA 408's "spool position control open loop" (1) scales a percentage
//!   setpoint to a current inside the valve; this product's controller
//!   commands the current itself (the Sawamura–Hanafusa analysis works in
//!   currents and dither), so the setpoint is a current, object 0x2000.
//! * 0x6300:01 / 0x6301:01 spool position setpoint / actual value,
//!   INTEGER16 with 16384 = 100 % of the stroke y_m, as CiA 408 has them.
//!   In current mode the setpoint has no effect (a node may refuse a write
//!   with 0x08000022, device state); the actual value is for tools.
//! * The PDOs carry the codec's SI-scaled fields, which CiA 408 does not
//!   define, so they map manufacturer objects: 0x2000 current setpoint
//!   (µA), 0x2001 command SYNC counter, 0x2010 spool position (0.1 µm),
//!   0x2011 feedback SYNC counter, 0x2020 pressures (1 kPa per count from
//!   −100 kPa gauge). The mappings 0x1600, 0x1A00, 0x1A01 describe
//!   `valve_command`, `valve_status` and `valve_pressures` bit for bit
//!   (`tests/canopen_tables.rs` checks them with the codec).
//! * Receive (command) timeout: 0x1400:05, the RPDO event timer, which
//!   CiA 301 uses for RPDO deadline monitoring: 20 ms, 0 = off.

use super::{device_table, device_type, tpdo_communication, var};
use crate::canopen::od::{
    mapping_entry, sub_object_count_of, Object, ObjectKind, SubObject, Value,
};

/// 0x1000: CiA 408.
pub const DEVICE_TYPE: u32 = device_type(408, 0);

/// 0x1008.
pub const DEVICE_NAME: &str = "servo-can valve (hil-sim)";

/// 0x1018:02.
pub const PRODUCT_CODE: u32 = 0x0000_0001;

/// 0x1018:04.
pub const SERIAL_NUMBER: u32 = 0x0000_0001;

/// Default receive timeout (0x1400:05), ms.
pub const COMMAND_TIMEOUT_MS: u16 = 20;

/// 0x6042 "setpoint input via bus".
pub const DEVICE_MODE_BUS: i8 = 1;

/// 0x6043: the manufacturer-specific torque-motor current control mode.
pub const CONTROL_MODE_CURRENT: i8 = -1;

/// The RPDO1 (`valve_command`) mapping: control word, current, counter.
pub const RPDO1_MAPPING: [u32; 3] = [
    mapping_entry(0x6040, 0, 16),
    mapping_entry(0x2000, 0, 32),
    mapping_entry(0x2001, 0, 8),
];

/// The TPDO1 (`valve_status`) mapping: status word, spool, counter.
pub const TPDO1_MAPPING: [u32; 3] = [
    mapping_entry(0x6041, 0, 16),
    mapping_entry(0x2010, 0, 32),
    mapping_entry(0x2011, 0, 8),
];

/// The TPDO2 (`valve_pressures`) mapping: supply, A, B.
pub const TPDO2_MAPPING: [u32; 3] = [
    mapping_entry(0x2020, 1, 16),
    mapping_entry(0x2020, 2, 16),
    mapping_entry(0x2020, 3, 16),
];

/// A PDO mapping record with three entries.
macro_rules! mapping {
    ($index:expr, $name:expr, $entries:expr) => {
        Object {
            index: $index,
            name: $name,
            kind: ObjectKind::Record,
            subs: &[
                SubObject::rw(0, "Number of mapped objects", Value::U8(3))
                    .limits(Value::U8(0), Value::U8(3)),
                SubObject::rw(1, "Mapped object 1", Value::U32($entries[0])),
                SubObject::rw(2, "Mapped object 2", Value::U32($entries[1])),
                SubObject::rw(3, "Mapped object 3", Value::U32($entries[2])),
            ],
        }
    };
}

/// A CiA 408 value record: value, unit, prefix.
macro_rules! vpoc {
    ($index:expr, $name:expr, $value:expr) => {
        Object {
            index: $index,
            name: $name,
            kind: ObjectKind::Record,
            subs: &[
                SubObject::ro(0, "Highest sub-index supported", Value::U8(3)),
                $value,
                SubObject::ro(2, "Unit", Value::U8(0)),
                SubObject::ro(3, "Prefix", Value::I8(0)),
            ],
        }
    };
}

/// The table, in index order.
pub const OBJECTS: &[Object] = device_table! {
    device_type: DEVICE_TYPE,
    name: DEVICE_NAME,
    product_code: PRODUCT_CODE,
    serial_number: SERIAL_NUMBER;
    Object {
        index: 0x1400,
        name: "RPDO communication parameter",
        kind: ObjectKind::Record,
        subs: &[
            SubObject::ro(0, "Highest sub-index supported", Value::U8(5)),
            SubObject::rw(1, "COB-ID used by RPDO", Value::U32(0x200)).plus_node_id(),
            // Applied on arrival (event-driven), the only way the valve
            // applies a command.
            SubObject::rw(2, "Transmission type", Value::U8(0xFF))
                .limits(Value::U8(0xFE), Value::U8(0xFF)),
            SubObject::rw(5, "Event timer", Value::U16(COMMAND_TIMEOUT_MS)),
        ],
    },
    mapping!(0x1600, "RPDO mapping parameter", RPDO1_MAPPING),
    tpdo_communication!(0x1800, 0x180),
    tpdo_communication!(0x1801, 0x280),
    mapping!(0x1A00, "TPDO mapping parameter", TPDO1_MAPPING),
    mapping!(0x1A01, "TPDO mapping parameter", TPDO2_MAPPING),
    var!(
        0x2000,
        SubObject::rw(0, "Torque-motor current setpoint", Value::I32(0))
            .mappable()
            .limits(Value::I32(-1_000_000), Value::I32(1_000_000))
    ),
    var!(
        0x2001,
        SubObject::rw(0, "Command SYNC counter", Value::U8(1))
            .mappable()
            .limits(Value::U8(1), Value::U8(240))
    ),
    var!(
        0x2010,
        SubObject::ro(0, "Spool position actual value", Value::I32(0))
            .mappable()
            .limits(Value::I32(-100_000), Value::I32(100_000))
    ),
    var!(
        0x2011,
        SubObject::ro(0, "Feedback SYNC counter", Value::U8(1))
            .mappable()
            .limits(Value::U8(1), Value::U8(240))
    ),
    Object {
        index: 0x2020,
        name: "Pressures",
        kind: ObjectKind::Array,
        subs: &[
            SubObject::ro(0, "Number of pressures", Value::U8(3)),
            SubObject::ro(1, "Supply pressure", Value::U16(100)).mappable(),
            SubObject::ro(2, "Pressure A", Value::U16(100)).mappable(),
            SubObject::ro(3, "Pressure B", Value::U16(100)).mappable(),
        ],
    },
    var!(
        0x6040,
        SubObject::rw(0, "Control word", Value::U16(0))
            .mappable()
            .limits(Value::U16(0), Value::U16(0x000F))
    ),
    var!(
        0x6041,
        SubObject::ro(0, "Status word", Value::U16(0)).mappable()
    ),
    var!(
        0x6042,
        SubObject::rw(0, "Device mode", Value::I8(DEVICE_MODE_BUS))
            .limits(Value::I8(DEVICE_MODE_BUS), Value::I8(DEVICE_MODE_BUS))
    ),
    var!(
        0x6043,
        SubObject::rw(0, "Control mode", Value::I8(CONTROL_MODE_CURRENT)).limits(
            Value::I8(CONTROL_MODE_CURRENT),
            Value::I8(CONTROL_MODE_CURRENT)
        )
    ),
    vpoc!(
        0x6300,
        "Spool position setpoint",
        SubObject::rw(1, "Setpoint", Value::I16(0)).mappable()
    ),
    vpoc!(
        0x6301,
        "Spool position actual value",
        SubObject::ro(1, "Actual value", Value::I16(0)).mappable()
    ),
};

/// The number of sub-objects: the `N` of the valve's
/// [`Dictionary`](crate::canopen::od::Dictionary).
pub const LEN: usize = sub_object_count_of(OBJECTS);
