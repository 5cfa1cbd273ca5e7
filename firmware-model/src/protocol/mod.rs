//! The servo CAN protocol: CANopen-style (CiA 301) framing over classic CAN
//! with 11-bit ids, and a typed, allocation-free codec for it.
//!
//! # Source of truth
//!
//! `firmware-model/protocol/servo.dbc` describes every frame the product
//! sends or receives, scaled so that any DBC tool (cantools, SavvyCAN,
//! Vector tools) decodes straight into SI units. `docs/protocol.md` has the
//! frame table generated from it.
//!
//! # Why a hand-written table rather than generated code
//!
//! The layouts are written once, in Rust, in the `const` table of
//! [`layout`]; `tests/protocol_dbc.rs` parses the DBC with `can-dbc` and
//! proves that every message and signal there (id, length, transmitter,
//! start bit, size, byte order, sign, factor, offset, minimum, maximum,
//! unit, value tables) matches the table, and that the table has nothing the
//! DBC lacks. That was chosen over generating the codec with `dbc-codegen`
//! in `build.rs` because:
//!
//! * **Node ids are configurable.** A DBC has fixed ids; the codec must
//!   compute COB-ID = function code + node id at run time ([`NodeIds`]).
//!   Generated code matches on fixed ids and would have to be wrapped and
//!   re-addressed anyway; the table states the CiA 301 rule
//!   ([`layout::CobId`]) directly.
//! * **One layout for many ids.** Heartbeat and EMCY have one layout for
//!   every node; the DBC must repeat it per id, the table does not.
//! * **No build-time dependencies** for the firmware build: no `build.rs`,
//!   no generated file to review, `can-dbc` is only a dev-dependency.
//! * **The error model the control loop needs**: distinct errors for wrong
//!   length, unknown id, out-of-range raw values and reserved bits, and
//!   emit-side errors that name the signal.
//!
//! The DBC's ids are those of the default node ids ([`NodeIds::DEFAULT`]);
//! with other node ids, each node-addressed id moves with its node.
//!
//! # Framing
//!
//! | object | COB-ID | sender |
//! |---|---|---|
//! | `sync` | 0x080 | controller (SYNC producer), once per cycle |
//! | `emcy_{node}` | 0x080 + node | each node |
//! | `controller_status` | 0x180 + controller (TPDO1) | controller |
//! | `valve_status` | 0x180 + valve (TPDO1) | valve, on SYNC |
//! | `actuator_position` | 0x180 + sensor (TPDO1) | sensor, on SYNC |
//! | `valve_command` | 0x200 + valve (RPDO1) | controller, after SYNC |
//! | `valve_pressures` | 0x280 + valve (TPDO2) | valve, on SYNC |
//! | `position_setpoint` | 0x300 + controller (RPDO2) | test automation |
//! | `heartbeat_{node}` | 0x700 + node | each node |
//!
//! # Using it
//!
//! ```
//! use firmware_model::protocol::*;
//!
//! let codec = Codec::new(NodeIds::DEFAULT);
//! let cmd = Message::ValveCommand(ValveCommand {
//!     control_word: ControlWord::ACTIVE,
//!     current_setpoint_a: 0.0125,
//!     sync_counter: SyncCounter::FIRST,
//! });
//! let frame = codec.emit(&cmd)?;
//! assert_eq!(frame.id(), 0x210);
//! assert_eq!(codec.parse(frame.id(), frame.data())?, cmd);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod bus_load;
mod frame;
pub mod layout;
mod messages;
pub mod sequence;

pub use frame::Frame;
pub use layout::{MessageKind, MessageLayout, SignalLayout};
pub use messages::{
    ActuatorPosition, ControlWord, ControllerState, ControllerStatus, Emcy, EmcyCode,
    ErrorRegister, Heartbeat, Message, NmtState, PositionSetpoint, StatusWord, SyncObject,
    ValveCommand, ValvePressures, ValveState, ValveStatus,
};
pub use sequence::{classify, Freshness, FreshnessTracker, SyncCounter};

use embedded_can::{Id, StandardId};
use thiserror::Error;

/// The three CANopen nodes of the product.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NodeRole {
    /// servod: SYNC producer and position controller.
    Controller,
    /// The servo valve.
    Valve,
    /// The actuator position sensor.
    Sensor,
}

impl NodeRole {
    /// Every role.
    pub const ALL: [NodeRole; 3] = [NodeRole::Controller, NodeRole::Valve, NodeRole::Sensor];

    /// The node's name in the DBC (`BU_`), also the suffix of its heartbeat
    /// and EMCY messages.
    pub const fn dbc_name(self) -> &'static str {
        match self {
            NodeRole::Controller => "controller",
            NodeRole::Valve => "valve",
            NodeRole::Sensor => "sensor",
        }
    }
}

/// CANopen node ids (1..=127, pairwise distinct) of the three nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct NodeIds {
    controller: u8,
    valve: u8,
    sensor: u8,
}

/// Why a [`NodeIds`] was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum NodeIdError {
    /// A node id outside CANopen's 1..=127.
    #[error("{} node id {id} is outside 1..=127", role.dbc_name())]
    OutOfRange {
        /// Whose id.
        role: NodeRole,
        /// The rejected id.
        id: u8,
    },
    /// Two nodes share an id, so their PDOs, EMCYs and heartbeats collide.
    #[error("{} and {} share node id {id}", a.dbc_name(), b.dbc_name())]
    Duplicate {
        /// One node.
        a: NodeRole,
        /// The other.
        b: NodeRole,
        /// The shared id.
        id: u8,
    },
}

impl NodeIds {
    /// The defaults, shared by servod and hil-sim so that they work together
    /// unconfigured, and used for the ids in `servo.dbc`: controller 0x01,
    /// valve 0x10, sensor 0x20.
    pub const DEFAULT: NodeIds = NodeIds {
        controller: 0x01,
        valve: 0x10,
        sensor: 0x20,
    };

    /// Checks and bundles the three node ids.
    pub const fn new(controller: u8, valve: u8, sensor: u8) -> Result<NodeIds, NodeIdError> {
        let ids = NodeIds {
            controller,
            valve,
            sensor,
        };
        match ids.validate() {
            Ok(()) => Ok(ids),
            Err(e) => Err(e),
        }
    }

    /// Checks the invariants (for a deserialized value).
    pub const fn validate(&self) -> Result<(), NodeIdError> {
        let all = [
            (NodeRole::Controller, self.controller),
            (NodeRole::Valve, self.valve),
            (NodeRole::Sensor, self.sensor),
        ];
        let mut i = 0;
        while i < all.len() {
            let (role, id) = all[i];
            if id == 0 || id > 127 {
                return Err(NodeIdError::OutOfRange { role, id });
            }
            let mut j = 0;
            while j < i {
                if all[j].1 == id {
                    return Err(NodeIdError::Duplicate {
                        a: all[j].0,
                        b: role,
                        id,
                    });
                }
                j += 1;
            }
            i += 1;
        }
        Ok(())
    }

    /// The id of `role`.
    pub const fn get(&self, role: NodeRole) -> u8 {
        match role {
            NodeRole::Controller => self.controller,
            NodeRole::Valve => self.valve,
            NodeRole::Sensor => self.sensor,
        }
    }

    /// The controller's node id.
    pub const fn controller(&self) -> u8 {
        self.controller
    }

    /// The valve's node id.
    pub const fn valve(&self) -> u8 {
        self.valve
    }

    /// The position sensor's node id.
    pub const fn sensor(&self) -> u8 {
        self.sensor
    }

    /// The role whose node id is `id`, if any.
    pub fn role_of(&self, id: u8) -> Option<NodeRole> {
        NodeRole::ALL.into_iter().find(|r| self.get(*r) == id)
    }
}

impl Default for NodeIds {
    fn default() -> Self {
        NodeIds::DEFAULT
    }
}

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

/// The codec: parses frames into [`Message`]s and emits them, for one set
/// of [`NodeIds`]. It holds no state and never allocates or panics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Codec {
    nodes: NodeIds,
}

/// Raw value as the unsigned integer type of an in-range field.
///
/// Only used on values that `SignalLayout::decode_raw` range-checked
/// against a layout whose `raw_min..=raw_max` fits the target type, so the
/// conversion is exact; the fallback is never taken.
fn narrow<T: TryFrom<i64> + Default>(raw: i64) -> T {
    T::try_from(raw).unwrap_or_default()
}

impl Codec {
    /// A codec for `nodes`.
    pub const fn new(nodes: NodeIds) -> Codec {
        Codec { nodes }
    }

    /// The node ids in use.
    pub const fn nodes(&self) -> NodeIds {
        self.nodes
    }

    /// The layout and the addressed node of the message on `id`.
    pub fn lookup(&self, id: u16) -> Option<(&'static MessageLayout, NodeRole)> {
        for m in layout::MESSAGES {
            match m.cob_id {
                layout::CobId::Fixed(fixed) => {
                    if fixed == id {
                        return Some((m, NodeRole::Controller));
                    }
                }
                layout::CobId::Node { node, .. } => {
                    if m.id(&self.nodes, node) == id {
                        return Some((m, node));
                    }
                }
                layout::CobId::EveryNode { .. } => {
                    for node in NodeRole::ALL {
                        if m.id(&self.nodes, node) == id {
                            return Some((m, node));
                        }
                    }
                }
            }
        }
        None
    }

    /// Parses any `embedded_can` frame.
    pub fn parse_frame<F: embedded_can::Frame>(&self, frame: &F) -> Result<Message, ParseError> {
        let id = match frame.id() {
            Id::Standard(id) => id.as_raw(),
            Id::Extended(id) => {
                return Err(if frame.is_remote_frame() {
                    ParseError::RemoteFrame { id: id.as_raw() }
                } else {
                    ParseError::ExtendedId { id: id.as_raw() }
                })
            }
        };
        if frame.is_remote_frame() {
            return Err(ParseError::RemoteFrame { id: u32::from(id) });
        }
        self.parse(id, frame.data())
    }

    /// Parses the data frame with 11-bit `id` and payload `data`.
    pub fn parse(&self, id: u16, data: &[u8]) -> Result<Message, ParseError> {
        let (m, node) = self.lookup(id).ok_or(ParseError::UnknownId { id })?;
        if data.len() != usize::from(m.len) {
            return Err(ParseError::WrongLength {
                message: m.name,
                expected: m.len,
                actual: data.len(),
            });
        }
        let mut d = [0u8; 8];
        d[..data.len()].copy_from_slice(data);
        let name = m.name;
        let counter = |s: &SignalLayout| -> Result<SyncCounter, ParseError> {
            let raw = s.decode_raw(name, &d)?;
            SyncCounter::new(narrow(raw)).ok_or(ParseError::OutOfRange {
                message: name,
                signal: s.name,
                raw,
            })
        };
        let reserved = |s: &SignalLayout, bits: u64| -> Result<(), ParseError> {
            if bits != 0 {
                Err(ParseError::ReservedBits {
                    message: name,
                    signal: s.name,
                    bits,
                })
            } else {
                Ok(())
            }
        };
        Ok(match m.kind {
            MessageKind::Sync => {
                use layout::sync::*;
                Message::Sync(SyncObject {
                    counter: counter(&SYNC_COUNTER)?,
                })
            }
            MessageKind::ValveCommand => {
                use layout::valve_command::*;
                let cw = ControlWord(narrow(CONTROL_WORD.decode_raw(name, &d)?));
                reserved(&CONTROL_WORD, u64::from(cw.reserved_bits()))?;
                Message::ValveCommand(ValveCommand {
                    control_word: cw,
                    current_setpoint_a: CURRENT_SETPOINT.decode(name, &d)?,
                    sync_counter: counter(&SYNC_COUNTER)?,
                })
            }
            MessageKind::ValveStatus => {
                use layout::valve_status::*;
                let sw = StatusWord(narrow(STATUS_WORD.decode_raw(name, &d)?));
                reserved(&STATUS_WORD, u64::from(sw.reserved_bits()))?;
                Message::ValveStatus(ValveStatus {
                    status_word: sw,
                    spool_position_m: SPOOL_POSITION.decode(name, &d)?,
                    sync_counter: counter(&SYNC_COUNTER)?,
                })
            }
            MessageKind::ActuatorPosition => {
                use layout::actuator_position::*;
                Message::ActuatorPosition(ActuatorPosition {
                    position_m: POSITION.decode(name, &d)?,
                    sync_counter: counter(&SYNC_COUNTER)?,
                })
            }
            MessageKind::ValvePressures => {
                use layout::valve_pressures::*;
                Message::ValvePressures(ValvePressures {
                    supply_pressure_pa: SUPPLY_PRESSURE.decode(name, &d)?,
                    pressure_a_pa: PRESSURE_A.decode(name, &d)?,
                    pressure_b_pa: PRESSURE_B.decode(name, &d)?,
                })
            }
            MessageKind::PositionSetpoint => {
                use layout::position_setpoint::*;
                Message::PositionSetpoint(PositionSetpoint {
                    position_m: POSITION.decode(name, &d)?,
                })
            }
            MessageKind::ControllerStatus => {
                use layout::controller_status::*;
                let raw = STATE.decode_raw(name, &d)?;
                let state =
                    ControllerState::from_raw(narrow(raw)).ok_or(ParseError::OutOfRange {
                        message: name,
                        signal: STATE.name,
                        raw,
                    })?;
                Message::ControllerStatus(ControllerStatus {
                    state,
                    fault_code: EmcyCode(narrow(FAULT_CODE.decode_raw(name, &d)?)),
                    scheduled_gain_a_per_m: SCHEDULED_GAIN.decode(name, &d)?,
                    dither_m_omega: DITHER_M_OMEGA.decode(name, &d)?,
                    loop_overruns: narrow(LOOP_OVERRUNS.decode_raw(name, &d)?),
                })
            }
            MessageKind::Heartbeat => {
                use layout::heartbeat::*;
                let raw = NMT_STATE.decode_raw(name, &d)?;
                let state = NmtState::from_raw(narrow(raw)).ok_or(ParseError::OutOfRange {
                    message: name,
                    signal: NMT_STATE.name,
                    raw,
                })?;
                Message::Heartbeat(Heartbeat { node, state })
            }
            MessageKind::Emcy => {
                use layout::emcy::*;
                let register = ErrorRegister(narrow(ERROR_REGISTER.decode_raw(name, &d)?));
                reserved(
                    &ERROR_REGISTER,
                    u64::from(register.0 & ErrorRegister::RESERVED_MASK),
                )?;
                let vendor = VENDOR_DATA.decode_raw(name, &d)?.to_le_bytes();
                Message::Emcy(Emcy {
                    node,
                    error_code: EmcyCode(narrow(ERROR_CODE.decode_raw(name, &d)?)),
                    error_register: register,
                    vendor_data: [vendor[0], vendor[1], vendor[2], vendor[3], vendor[4]],
                })
            }
        })
    }

    /// Puts `message` into a frame with the configured node ids.
    pub fn emit(&self, message: &Message) -> Result<Frame, EmitError> {
        let mut d = [0u8; 8];
        let (m, node): (&MessageLayout, NodeRole) = match message {
            Message::Sync(s) => {
                use layout::sync::*;
                SYNC_COUNTER.encode_raw(MESSAGE.name, i64::from(s.counter.get()), &mut d)?;
                (&MESSAGE, NodeRole::Controller)
            }
            Message::ValveCommand(c) => {
                use layout::valve_command::*;
                let name = MESSAGE.name;
                let reserved = c.control_word.reserved_bits();
                if reserved != 0 {
                    return Err(EmitError::ReservedBits {
                        message: name,
                        signal: CONTROL_WORD.name,
                        bits: u64::from(reserved),
                    });
                }
                CONTROL_WORD.encode_raw(name, i64::from(c.control_word.0), &mut d)?;
                CURRENT_SETPOINT.encode(name, c.current_setpoint_a, &mut d)?;
                SYNC_COUNTER.encode_raw(name, i64::from(c.sync_counter.get()), &mut d)?;
                (&MESSAGE, NodeRole::Valve)
            }
            Message::ValveStatus(s) => {
                use layout::valve_status::*;
                let name = MESSAGE.name;
                let reserved = s.status_word.reserved_bits();
                if reserved != 0 {
                    return Err(EmitError::ReservedBits {
                        message: name,
                        signal: STATUS_WORD.name,
                        bits: u64::from(reserved),
                    });
                }
                STATUS_WORD.encode_raw(name, i64::from(s.status_word.0), &mut d)?;
                SPOOL_POSITION.encode(name, s.spool_position_m, &mut d)?;
                SYNC_COUNTER.encode_raw(name, i64::from(s.sync_counter.get()), &mut d)?;
                (&MESSAGE, NodeRole::Valve)
            }
            Message::ActuatorPosition(p) => {
                use layout::actuator_position::*;
                POSITION.encode(MESSAGE.name, p.position_m, &mut d)?;
                SYNC_COUNTER.encode_raw(MESSAGE.name, i64::from(p.sync_counter.get()), &mut d)?;
                (&MESSAGE, NodeRole::Sensor)
            }
            Message::ValvePressures(p) => {
                use layout::valve_pressures::*;
                SUPPLY_PRESSURE.encode(MESSAGE.name, p.supply_pressure_pa, &mut d)?;
                PRESSURE_A.encode(MESSAGE.name, p.pressure_a_pa, &mut d)?;
                PRESSURE_B.encode(MESSAGE.name, p.pressure_b_pa, &mut d)?;
                (&MESSAGE, NodeRole::Valve)
            }
            Message::PositionSetpoint(p) => {
                use layout::position_setpoint::*;
                POSITION.encode(MESSAGE.name, p.position_m, &mut d)?;
                (&MESSAGE, NodeRole::Controller)
            }
            Message::ControllerStatus(s) => {
                use layout::controller_status::*;
                let name = MESSAGE.name;
                STATE.encode_raw(name, i64::from(s.state.raw()), &mut d)?;
                FAULT_CODE.encode_raw(name, i64::from(s.fault_code.0), &mut d)?;
                SCHEDULED_GAIN.encode(name, s.scheduled_gain_a_per_m, &mut d)?;
                DITHER_M_OMEGA.encode(name, s.dither_m_omega, &mut d)?;
                LOOP_OVERRUNS.encode_raw(name, i64::from(s.loop_overruns), &mut d)?;
                (&MESSAGE, NodeRole::Controller)
            }
            Message::Heartbeat(h) => {
                use layout::heartbeat::*;
                NMT_STATE.encode_raw(MESSAGE.name, i64::from(h.state.raw()), &mut d)?;
                (&MESSAGE, h.node)
            }
            Message::Emcy(e) => {
                use layout::emcy::*;
                let name = MESSAGE.name;
                let reserved = e.error_register.0 & ErrorRegister::RESERVED_MASK;
                if reserved != 0 {
                    return Err(EmitError::ReservedBits {
                        message: name,
                        signal: ERROR_REGISTER.name,
                        bits: u64::from(reserved),
                    });
                }
                ERROR_CODE.encode_raw(name, i64::from(e.error_code.0), &mut d)?;
                ERROR_REGISTER.encode_raw(name, i64::from(e.error_register.0), &mut d)?;
                let v = e.vendor_data;
                let vendor = i64::from_le_bytes([v[0], v[1], v[2], v[3], v[4], 0, 0, 0]);
                VENDOR_DATA.encode_raw(name, vendor, &mut d)?;
                (&MESSAGE, e.node)
            }
        };
        let id = m.id(&self.nodes, node);
        // NodeIds keeps every node id in 1..=127, and the largest function
        // code is 0x700, so every id is at most 0x77F and fits 11 bits.
        let id = StandardId::new(id).unwrap_or(StandardId::MAX);
        Ok(Frame::from_parts(id, m.len, d))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_ids_validate() {
        assert_eq!(NodeIds::new(1, 0x10, 0x20), Ok(NodeIds::DEFAULT));
        assert_eq!(
            NodeIds::new(0, 2, 3),
            Err(NodeIdError::OutOfRange {
                role: NodeRole::Controller,
                id: 0
            })
        );
        assert_eq!(
            NodeIds::new(1, 2, 128),
            Err(NodeIdError::OutOfRange {
                role: NodeRole::Sensor,
                id: 128
            })
        );
        assert_eq!(
            NodeIds::new(5, 7, 5),
            Err(NodeIdError::Duplicate {
                a: NodeRole::Controller,
                b: NodeRole::Sensor,
                id: 5
            })
        );
    }

    #[test]
    fn no_two_messages_share_an_id() {
        for nodes in [
            NodeIds::DEFAULT,
            NodeIds::new(127, 1, 2).expect("valid"),
            NodeIds::new(3, 127, 64).expect("valid"),
        ] {
            let codec = Codec::new(nodes);
            let mut seen = 0usize;
            for id in 0..=0x7FFu16 {
                if let Some((m, node)) = codec.lookup(id) {
                    seen += 1;
                    assert_eq!(m.id(&nodes, node), id);
                }
            }
            // 7 single messages + 2 per-node messages × 3 nodes.
            assert_eq!(seen, 13);
        }
    }

    #[test]
    fn default_ids() {
        let c = Codec::new(NodeIds::DEFAULT);
        let ids: [(u16, MessageKind); 13] = [
            (0x080, MessageKind::Sync),
            (0x081, MessageKind::Emcy),
            (0x090, MessageKind::Emcy),
            (0x0A0, MessageKind::Emcy),
            (0x181, MessageKind::ControllerStatus),
            (0x190, MessageKind::ValveStatus),
            (0x1A0, MessageKind::ActuatorPosition),
            (0x210, MessageKind::ValveCommand),
            (0x290, MessageKind::ValvePressures),
            (0x301, MessageKind::PositionSetpoint),
            (0x701, MessageKind::Heartbeat),
            (0x710, MessageKind::Heartbeat),
            (0x720, MessageKind::Heartbeat),
        ];
        for (id, kind) in ids {
            assert_eq!(c.lookup(id).map(|(m, _)| m.kind), Some(kind), "{id:#x}");
        }
    }
}
