//! The device tables against the rest of the product: the PDO mappings
//! describe the frames the codec emits bit for bit, the PDO COB-IDs are the
//! codec's ids, the device types carry the profiles, and each table builds
//! a dictionary whose mapping records pass the dictionary's own PDO rules.

use firmware_model::canopen::devices::{sensor, valve};
use firmware_model::canopen::od::{
    split_mapping_entry, validate, Dictionary, Object, ObjectAddress, Value,
};
use firmware_model::canopen::NodeId;
use firmware_model::protocol::{
    ActuatorPosition, Codec, ControlWord, Message, NodeIds, StatusWord, SyncCounter, ValveCommand,
    ValvePressures, ValveStatus,
};

fn at(index: u16, sub: u8) -> ObjectAddress {
    ObjectAddress { index, sub }
}

fn find(objects: &[Object], index: u16, sub: u8) -> Value {
    let o = objects.iter().find(|o| o.index == index).expect("object");
    o.subs
        .iter()
        .find(|s| s.sub == sub)
        .expect("sub-object")
        .default
}

/// The values a frame carries, read field by field as the mapping record
/// `mapping` of `objects` lays them out.
fn decode(objects: &[Object], mapping: u16, data: &[u8]) -> Vec<Value> {
    let Value::U8(count) = find(objects, mapping, 0) else {
        panic!("mapping count is UNSIGNED8")
    };
    let mut offset = 0;
    let mut out = Vec::new();
    for sub in 1..=count {
        let Value::U32(entry) = find(objects, mapping, sub) else {
            panic!("mapping entry is UNSIGNED32")
        };
        let (index, sub, bits) = split_mapping_entry(entry);
        assert_eq!(bits % 8, 0, "{index:#x}: byte-aligned objects only");
        let data_type = find(objects, index, sub).data_type();
        let n = usize::from(bits / 8);
        assert_eq!(Some(n), data_type.size(), "{index:#x}:{sub} length");
        out.push(Value::from_le_bytes(data_type, &data[offset..offset + n]).unwrap());
        offset += n;
    }
    assert_eq!(offset, data.len(), "the mapping covers the whole frame");
    out
}

fn counter(n: u8) -> SyncCounter {
    SyncCounter::new(n).unwrap()
}

#[test]
fn valve_pdo_mappings_are_the_codec_frames() {
    let codec = Codec::new(NodeIds::DEFAULT);
    let o = valve::OBJECTS;
    let command = codec
        .emit(&Message::ValveCommand(ValveCommand {
            control_word: ControlWord::ACTIVE,
            current_setpoint_a: -0.0125,
            sync_counter: counter(17),
        }))
        .unwrap();
    assert_eq!(
        decode(o, 0x1600, command.data()),
        [Value::U16(0x0007), Value::I32(-12_500), Value::U8(17)]
    );
    let status = codec
        .emit(&Message::ValveStatus(ValveStatus {
            status_word: StatusWord(0x002F),
            spool_position_m: 0.001,
            sync_counter: counter(42),
        }))
        .unwrap();
    assert_eq!(
        decode(o, 0x1A00, status.data()),
        [Value::U16(0x002F), Value::I32(10_000), Value::U8(42)]
    );
    let pressures = codec
        .emit(&Message::ValvePressures(ValvePressures {
            supply_pressure_pa: 21.0e6,
            pressure_a_pa: 10.0e6,
            pressure_b_pa: -100.0e3,
        }))
        .unwrap();
    // 1 kPa per count from −100 kPa.
    assert_eq!(
        decode(o, 0x1A01, pressures.data()),
        [Value::U16(21_100), Value::U16(10_100), Value::U16(0)]
    );
    // COB-IDs: the codec's ids at the default node ids (bit 30 = no RTR).
    let node = u32::from(NodeIds::DEFAULT.valve());
    for (comm, frame) in [(0x1400, command), (0x1800, status), (0x1801, pressures)] {
        let Value::U32(cob) = find(o, comm, 1) else {
            panic!()
        };
        assert_eq!((cob + node) & 0x7FF, u32::from(frame.id()), "{comm:#x}");
    }
}

#[test]
fn sensor_pdo_mapping_is_the_codec_frame() {
    let codec = Codec::new(NodeIds::DEFAULT);
    let position = codec
        .emit(&Message::ActuatorPosition(ActuatorPosition {
            position_m: -0.25,
            sync_counter: counter(240),
        }))
        .unwrap();
    assert_eq!(
        decode(sensor::OBJECTS, 0x1A00, position.data()),
        [Value::I32(-2_500_000), Value::U8(240)]
    );
    let Value::U32(cob) = find(sensor::OBJECTS, 0x1800, 1) else {
        panic!()
    };
    assert_eq!(
        (cob + u32::from(NodeIds::DEFAULT.sensor())) & 0x7FF,
        u32::from(position.id())
    );
    // 0x6005:01 in nm is the codec's 0.1 µm count.
    assert_eq!(
        find(sensor::OBJECTS, 0x6005, 1),
        Value::U32((1e-7f64 / 1e-9).round() as u32)
    );
}

#[test]
fn device_types_name_their_profiles() {
    assert_eq!(valve::DEVICE_TYPE & 0xFFFF, 408);
    assert_eq!(sensor::DEVICE_TYPE & 0xFFFF, 406);
    assert_eq!(
        sensor::DEVICE_TYPE >> 16,
        8,
        "CiA 406 absolute linear encoder"
    );
    assert_eq!(find(valve::OBJECTS, 0x1000, 0), Value::U32(0x0000_0198));
    assert_eq!(find(sensor::OBJECTS, 0x1000, 0), Value::U32(0x0008_0196));
}

#[test]
fn tables_build_dictionaries_and_their_mappings_pass_the_pdo_rules() {
    for (objects, len, id) in [
        (valve::OBJECTS, valve::LEN, 0x10u8),
        (sensor::OBJECTS, sensor::LEN, 0x20),
    ] {
        validate(objects, len).unwrap();
        let node = NodeId::new(id).unwrap();
        let mut od = Dictionary::<80>::new(objects, node).unwrap();
        assert_eq!(
            od.get(at(0x1014, 0)),
            Ok(Value::U32(0x80 + u32::from(id))),
            "EMCY COB-ID follows the node id"
        );
        for o in objects
            .iter()
            .filter(|o| matches!(o.index, 0x1600..=0x17FF | 0x1A00..=0x1BFF))
        {
            let Ok(Value::U8(n)) = od.get(at(o.index, 0)) else {
                panic!()
            };
            // Re-enabling the default mapping is accepted: every entry names
            // a mappable object of its length, and they fit 64 bits.
            od.write(at(o.index, 0), &[0], &mut ()).unwrap();
            od.write(at(o.index, 0), &[n], &mut ()).unwrap();
        }
    }
    assert!(Dictionary::<10>::new(valve::OBJECTS, NodeId::new(1).unwrap()).is_err());
}
