//! What servod writes to its devices at boot, derived from their tables.

use super::Write;
use crate::canopen::od::{Object, ObjectAddress, SubObject, Value};
use crate::canopen::NodeId;

/// them (the layouts the codec uses), in the CiA 301 order: for each PDO,
/// its COB-ID marked invalid (bit 31), the mapping count 0, the entries,
/// the count, the other communication parameters, then the COB-ID valid.
pub fn pdo_configuration(objects: &[Object], node: NodeId, mut emit: impl FnMut(Write)) {
    let writable = |o: &Object| {
        let subs: &'static [SubObject] = o.subs;
        subs.iter().filter(|s| s.access.writable())
    };
    let at = |index: u16, s: &SubObject| Write {
        address: ObjectAddress { index, sub: s.sub },
        value: default_for(s, node),
    };
    for comm in objects
        .iter()
        .filter(|o| matches!(o.index, 0x1400..=0x15FF | 0x1800..=0x19FF))
    {
        let cob_id = writable(comm)
            .find(|s| s.sub == 1)
            .map(|s| at(comm.index, s));
        if let Some(Write {
            address,
            value: Value::U32(id),
        }) = cob_id
        {
            emit(Write {
                address,
                value: Value::U32(id | 0x8000_0000),
            });
        }
        if let Some(mapping) = objects.iter().find(|o| o.index == comm.index + 0x200) {
            let count = writable(mapping).find(|s| s.sub == 0);
            if count.is_some() {
                emit(Write {
                    address: ObjectAddress {
                        index: mapping.index,
                        sub: 0,
                    },
                    value: Value::U8(0),
                });
            }
            for s in writable(mapping).filter(|s| s.sub > 0) {
                emit(at(mapping.index, s));
            }
            if let Some(count) = count {
                emit(at(mapping.index, count));
            }
        }
        for s in writable(comm).filter(|s| s.sub > 1) {
            emit(at(comm.index, s));
        }
        if let Some(w) = cob_id {
            emit(w);
        }
    }
}

/// What servod writes to a device of `objects` at boot: the producer
/// heartbeat time 0x1017, then its PDOs as the table has them
/// ([`pdo_configuration`]).
pub fn device_configuration(
    objects: &[Object],
    node: NodeId,
    heartbeat_ms: u16,
    mut emit: impl FnMut(Write),
) {
    emit(Write {
        address: ObjectAddress {
            index: 0x1017,
            sub: 0,
        },
        value: Value::U16(heartbeat_ms),
    });
    pdo_configuration(objects, node, &mut emit);
}

/// What servod writes to the valve at boot: [`device_configuration`],
/// then device mode 0x6042 (setpoint via bus), control mode 0x6043 (the
/// torque-motor current), and the receive (command) timeout 0x1400:05.
pub fn valve_configuration(
    node: NodeId,
    heartbeat_ms: u16,
    command_timeout_ms: u16,
    mut emit: impl FnMut(Write),
) {
    use crate::canopen::devices::valve;
    device_configuration(valve::OBJECTS, node, heartbeat_ms, &mut emit);
    let at = |index, sub| ObjectAddress { index, sub };
    emit(Write {
        address: at(0x6042, 0),
        value: Value::I8(valve::DEVICE_MODE_BUS),
    });
    emit(Write {
        address: at(0x6043, 0),
        value: Value::I8(valve::CONTROL_MODE_CURRENT),
    });
    emit(Write {
        address: at(0x1400, 5),
        value: Value::U16(command_timeout_ms),
    });
}

/// A sub-object's default on node `node` (`$NODEID+` added).
fn default_for(s: &SubObject, node: NodeId) -> Value {
    match (s.default, s.node_relative) {
        (Value::U32(v), true) => Value::U32(v.wrapping_add(u32::from(node.get()))),
        (Value::U16(v), true) => Value::U16(v.wrapping_add(u16::from(node.get()))),
        (v, _) => v,
    }
}
