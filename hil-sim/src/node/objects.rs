//! The device side of the two dictionaries: what an SDO read of a live
//! object returns, and what an SDO write changes in the node.
//!
//! Reads (the device's state now, or what its PDO last carried):
//!
//! | object | value |
//! |---|---|
//! | 0x6040 control word, 0x2000 current setpoint (µA), 0x2001 counter | the last applied `valve_command` |
//! | 0x6041 status word | the device state now (+ the limit bit of the last `valve_status`) |
//! | 0x2010 spool (0.1 µm), 0x2011 counter, 0x6301:01 spool (16384 = stroke) | the last `valve_status` |
//! | 0x2020:01..03 pressures | the last `valve_pressures` |
//! | sensor 0x6004 position, 0x2011 counter | the last `actuator_position` |
//! | 0x1400:05 command timeout | the receive timeout in force, whole ms |
//!
//! Writes (after the table's own checks, which refuse what is not mappable
//! with 0x06040041 and mappings over 64 bits with 0x06040042):
//!
//! * 0x1400:05 sets the valve's receive timeout (ms; 0 = off).
//! * A PDO's COB-ID (0x1400:01, 0x1800:01, 0x1801:01): only its own id
//!   (the codec's), with bit 31 set (PDO not valid: not sent, or for the
//!   RPDO not applied) or clear; another id is refused with 0x06090030.
//! * A mapping's count (sub-index 0): 0 disables the PDO; the full count
//!   enables it if the entries are the codec's layout. Any other mapping
//!   is refused with 0x06040041: the node sends and takes only the codec's
//!   frames.
//! * 0x6040, 0x2000, 0x2001 and 0x6300:01 are refused with 0x08000022:
//!   the valve takes its control word and current setpoint from RPDO1 only,
//!   and in current mode the spool setpoint has no effect.

use firmware_model::canopen::devices::{sensor, valve};
use firmware_model::canopen::od::{Dictionary, ObjectAddress, ObjectHooks, Value};
use firmware_model::canopen::sdo::SdoAbort;
use firmware_model::protocol::layout::{
    actuator_position as ap, valve_command as vc, valve_pressures as vp, valve_status as vs,
    SignalLayout,
};
use firmware_model::protocol::{NodeRole, StatusWord};

use super::{LastPdos, Valve};

/// The PDOs of both nodes, an index into [`NodeState::pdos`](super::NodeState::pdos).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pdo {
    /// The valve's RPDO1, `valve_command`.
    Command,
    /// The valve's TPDO1, `valve_status`.
    ValveStatus,
    /// The valve's TPDO2, `valve_pressures`.
    Pressures,
    /// The sensor's TPDO1, `actuator_position`.
    Position,
}

impl Pdo {
    /// How many.
    pub const COUNT: usize = 4;
}

/// Whether a PDO runs: its COB-ID valid (bit 31 clear) and its mapping
/// enabled (sub-index 0 the full count).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PdoState {
    /// COB-ID bit 31 clear.
    pub cob_id_valid: bool,
    /// Mapping count not 0.
    pub mapped: bool,
}

impl PdoState {
    /// As after a reset: valid and mapped.
    pub const DEFAULT: PdoState = PdoState {
        cob_id_valid: true,
        mapped: true,
    };

    /// Whether the PDO is sent (TPDO) or applied (RPDO).
    pub fn enabled(&self) -> bool {
        self.cob_id_valid && self.mapped
    }
}

/// One PDO's objects in a table: communication and mapping record, and
/// the codec's layout as mapping entries.
#[derive(Debug)]
pub(super) struct PdoSpec {
    pub(super) pdo: Pdo,
    comm: u16,
    mapping: u16,
    layout: &'static [u32],
}

/// The valve's PDOs.
pub(super) const PDOS_VALVE: [PdoSpec; 3] = [
    PdoSpec {
        pdo: Pdo::Command,
        comm: 0x1400,
        mapping: 0x1600,
        layout: &valve::RPDO1_MAPPING,
    },
    PdoSpec {
        pdo: Pdo::ValveStatus,
        comm: 0x1800,
        mapping: 0x1A00,
        layout: &valve::TPDO1_MAPPING,
    },
    PdoSpec {
        pdo: Pdo::Pressures,
        comm: 0x1801,
        mapping: 0x1A01,
        layout: &valve::TPDO2_MAPPING,
    },
];

/// The sensor's PDO.
pub(super) const PDOS_SENSOR: [PdoSpec; 1] = [PdoSpec {
    pdo: Pdo::Position,
    comm: 0x1800,
    mapping: 0x1A00,
    layout: &sensor::TPDO1_MAPPING,
}];

/// Most mapping entries of one PDO in the tables.
const MAX_ENTRIES: usize = 3;

/// The hooks of one node's stack for one received frame.
pub(super) struct Objects<'a> {
    role: NodeRole,
    specs: &'static [PdoSpec],
    /// Each spec's COB-ID default (node id added) and mapping entries as
    /// the dictionary holds them before this frame.
    cob_ids: [u32; 3],
    entries: [[u32; MAX_ENTRIES]; 3],
    pdos: &'a mut [PdoState; Pdo::COUNT],
    valve: &'a Valve,
    last: &'a LastPdos,
    stroke_m: f64,
    command_timeout_s: &'a mut Option<f64>,
}

impl<'a> Objects<'a> {
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new<const N: usize>(
        role: NodeRole,
        dictionary: &Dictionary<N>,
        specs: &'static [PdoSpec],
        pdos: &'a mut [PdoState; Pdo::COUNT],
        valve: &'a Valve,
        last: &'a LastPdos,
        stroke_m: f64,
        command_timeout_s: &'a mut Option<f64>,
    ) -> Self {
        let mut cob_ids = [0; 3];
        let mut entries = [[0; MAX_ENTRIES]; 3];
        let node = u32::from(dictionary.node().get());
        for (i, spec) in specs.iter().enumerate() {
            let at = |index, sub| ObjectAddress { index, sub };
            if let Ok((_, s)) = dictionary.find(at(spec.comm, 1)) {
                let bits = s.default.to_bits().unwrap_or(0);
                cob_ids[i] = if s.node_relative { bits + node } else { bits };
            }
            for (sub, entry) in (1..).zip(entries[i].iter_mut()) {
                if let Ok(Value::U32(e)) = dictionary.get(at(spec.mapping, sub)) {
                    *entry = e;
                }
            }
        }
        Objects {
            role,
            specs,
            cob_ids,
            entries,
            pdos,
            valve,
            last,
            stroke_m,
            command_timeout_s,
        }
    }

    fn valve_read(&self, address: ObjectAddress) -> Option<Value> {
        let last = self.last;
        let raw = |signal: &SignalLayout, message, value| signal.raw_from_physical(message, value);
        Some(match (address.index, address.sub) {
            (0x1400, 5) => Value::U16(self.command_timeout_s.map_or(0, |t| {
                (t * 1e3).round().clamp(0.0, f64::from(u16::MAX)) as u16
            })),
            (0x6040, 0) => Value::U16(last.command?.control_word.0),
            (0x2000, 0) => {
                let c = last.command?;
                Value::I32(
                    raw(&vc::CURRENT_SETPOINT, "valve_command", c.current_setpoint_a).ok()? as i32,
                )
            }
            (0x2001, 0) => Value::U8(last.command?.sync_counter.get()),
            (0x6041, 0) => {
                let limit = last
                    .status
                    .map_or(0, |s| s.status_word.0 & StatusWord::LIMIT);
                Value::U16(self.valve.status_bits() | limit)
            }
            (0x2010, 0) => {
                let s = last.status?;
                Value::I32(
                    raw(&vs::SPOOL_POSITION, "valve_status", s.spool_position_m).ok()? as i32,
                )
            }
            (0x6301, 1) => {
                let fraction = last.status?.spool_position_m / self.stroke_m;
                Value::I16((fraction * 16384.0).round().clamp(-32768.0, 32767.0) as i16)
            }
            (0x2011, 0) => Value::U8(last.status?.sync_counter.get()),
            (0x2020, sub @ 1..=3) => {
                let p = last.pressures?;
                let (signal, value) = match sub {
                    1 => (&vp::SUPPLY_PRESSURE, p.supply_pressure_pa),
                    2 => (&vp::PRESSURE_A, p.pressure_a_pa),
                    _ => (&vp::PRESSURE_B, p.pressure_b_pa),
                };
                Value::U16(raw(signal, "valve_pressures", value).ok()? as u16)
            }
            _ => return None,
        })
    }

    fn sensor_read(&self, address: ObjectAddress) -> Option<Value> {
        let p = self.last.position?;
        Some(match (address.index, address.sub) {
            (0x6004, 0) => Value::I32(
                ap::POSITION
                    .raw_from_physical("actuator_position", p.position_m)
                    .ok()? as i32,
            ),
            (0x2011, 0) => Value::U8(p.sync_counter.get()),
            _ => return None,
        })
    }

    /// A write to a PDO's COB-ID or mapping count.
    fn pdo_write(&mut self, address: ObjectAddress, value: Value) -> Option<Result<(), SdoAbort>> {
        let (i, spec) = self.specs.iter().enumerate().find(|(_, s)| {
            (s.comm == address.index && address.sub == 1)
                || (s.mapping == address.index && address.sub == 0)
        })?;
        let state = &mut self.pdos[spec.pdo as usize];
        Some(match (address.index == spec.comm, address.sub, value) {
            (true, 1, Value::U32(id)) => {
                // Bits 0..=29: the id and frame format; bit 30 (RTR) is free.
                if id & 0x3FFF_FFFF != self.cob_ids[i] & 0x3FFF_FFFF {
                    Err(SdoAbort::InvalidValue)
                } else {
                    state.cob_id_valid = id & 0x8000_0000 == 0;
                    Ok(())
                }
            }
            (false, 0, Value::U8(0)) => {
                state.mapped = false;
                Ok(())
            }
            (false, 0, Value::U8(n)) => {
                let n = usize::from(n);
                if n == spec.layout.len() && self.entries[i][..n] == *spec.layout {
                    state.mapped = true;
                    Ok(())
                } else {
                    Err(SdoAbort::NotMappable)
                }
            }
            _ => Ok(()),
        })
    }
}

impl ObjectHooks for Objects<'_> {
    fn on_read(&self, address: ObjectAddress) -> Option<Value> {
        match self.role {
            NodeRole::Valve => self.valve_read(address),
            _ => self.sensor_read(address),
        }
    }

    fn on_write(&mut self, address: ObjectAddress, value: Value) -> Result<(), SdoAbort> {
        if let Some(result) = self.pdo_write(address, value) {
            return result;
        }
        if self.role != NodeRole::Valve {
            return Ok(());
        }
        match (address.index, address.sub, value) {
            (0x1400, 5, Value::U16(ms)) => {
                *self.command_timeout_s = (ms > 0).then(|| f64::from(ms) * 1e-3);
                tracing::info!(ms, "valve: receive timeout (0x1400:05) set over SDO");
                Ok(())
            }
            (0x6040 | 0x2000 | 0x2001, 0, _) | (0x6300, 1, _) => Err(SdoAbort::DeviceState),
            _ => Ok(()),
        }
    }
}
