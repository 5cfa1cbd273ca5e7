//! The position sensor's object dictionary (CiA 301 + CiA 406, encoders).
//!
//! # Why CiA 406 and not CiA 404
//!
//! The sensor measures the piston position as a signed count of fixed
//! steps, like the magnetostrictive linear transducers such rigs use, and
//! those are CiA 406 devices: an absolute linear encoder (encoder type 8
//! in bits 16..=31 of 0x1000) with its position in 0x6004 and the step in
//! 0x6005. CiA 404 (measuring devices) describes analogue inputs with
//! scaling and limits, none of which the sensor has.
//!
//! * 0x6004 position value: INTEGER32, one count per 0.1 µm, as the codec's
//!   `actuator_position.position` (±10 m).
//! * 0x6005:01 position measuring step: 100 nm (CiA 406 counts it in nm).
//! * TPDO1 (0x1800/0x1A00) maps 0x6004 and the manufacturer object 0x2011,
//!   the SYNC counter the answer carries.

use super::{device_table, device_type, tpdo_communication, var};
use crate::canopen::od::{
    mapping_entry, sub_object_count_of, Object, ObjectKind, SubObject, Value,
};

/// CiA 406 encoder type: absolute linear encoder.
pub const ENCODER_TYPE_ABSOLUTE_LINEAR: u16 = 0x0008;

/// 0x1000: CiA 406, absolute linear encoder.
pub const DEVICE_TYPE: u32 = device_type(406, ENCODER_TYPE_ABSOLUTE_LINEAR);

/// 0x1008.
pub const DEVICE_NAME: &str = "servo-can position sensor (hil-sim)";

/// 0x1018:02.
pub const PRODUCT_CODE: u32 = 0x0000_0002;

/// 0x1018:04.
pub const SERIAL_NUMBER: u32 = 0x0000_0001;

/// 0x6005:01, nm per count of 0x6004.
pub const POSITION_STEP_NM: u32 = 100;

/// The TPDO1 (`actuator_position`) mapping: position, counter.
pub const TPDO1_MAPPING: [u32; 2] = [mapping_entry(0x6004, 0, 32), mapping_entry(0x2011, 0, 8)];

/// The table, in index order.
pub const OBJECTS: &[Object] = device_table! {
    device_type: DEVICE_TYPE,
    name: DEVICE_NAME,
    product_code: PRODUCT_CODE,
    serial_number: SERIAL_NUMBER;
    tpdo_communication!(0x1800, 0x180),
    Object {
        index: 0x1A00,
        name: "TPDO mapping parameter",
        kind: ObjectKind::Record,
        subs: &[
            SubObject::rw(0, "Number of mapped objects", Value::U8(2))
                .limits(Value::U8(0), Value::U8(2)),
            SubObject::rw(1, "Mapped object 1", Value::U32(TPDO1_MAPPING[0])),
            SubObject::rw(2, "Mapped object 2", Value::U32(TPDO1_MAPPING[1])),
        ],
    },
    var!(
        0x2011,
        SubObject::ro(0, "Feedback SYNC counter", Value::U8(1))
            .mappable()
            .limits(Value::U8(1), Value::U8(240))
    ),
    var!(
        0x6004,
        SubObject::ro(0, "Position value", Value::I32(0))
            .mappable()
            .limits(Value::I32(-100_000_000), Value::I32(100_000_000))
    ),
    Object {
        index: 0x6005,
        name: "Linear encoder measuring step settings",
        kind: ObjectKind::Array,
        subs: &[
            SubObject::ro(0, "Highest sub-index supported", Value::U8(1)),
            SubObject::constant(1, "Position step setting", Value::U32(POSITION_STEP_NM)),
        ],
    },
};

/// The number of sub-objects: the `N` of the sensor's
/// [`Dictionary`](crate::canopen::od::Dictionary).
pub const LEN: usize = sub_object_count_of(OBJECTS);
