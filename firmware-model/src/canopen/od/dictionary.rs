//! The value store of one device's dictionary, with the checks an SDO
//! download must pass before it changes anything.

use super::{split_mapping_entry, Object, ObjectAddress, ObjectKind, SubObject, Value};
use crate::canopen::sdo::SdoAbort;
use crate::canopen::NodeId;

/// What the device does when the dictionary is read or written over SDO:
/// live values (status word, actual values, error register) and the
/// effect of a write (a new heartbeat time restarts the producer, …).
///
/// A write is checked against the table first (existence, access, length,
/// limits, PDO mapping rules); [`ObjectHooks::on_write`] is then called
/// with the decoded value and may still refuse it with an abort code
/// (e.g. [`SdoAbort::DeviceState`]). Only when it accepts is the value
/// stored, so a refused write leaves the dictionary as it was.
pub trait ObjectHooks {
    /// The current value of a live object, or `None` for the stored one.
    fn on_read(&self, address: ObjectAddress) -> Option<Value> {
        let _ = address;
        None
    }

    /// Applies a checked write to the device, or refuses it.
    fn on_write(&mut self, address: ObjectAddress, value: Value) -> Result<(), SdoAbort> {
        let _ = (address, value);
        Ok(())
    }
}

/// No live values, every checked write accepted.
impl ObjectHooks for () {}

/// Why a table cannot back a [`Dictionary`] (a programming error in the
/// table, found by its tests).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum TableError {
    /// More sub-objects than the store's `N`.
    #[error("the table has {actual} sub-objects, the store holds {capacity}")]
    Capacity {
        /// Sub-objects in the table.
        actual: usize,
        /// `N`.
        capacity: usize,
    },
    /// Indices not strictly ascending, or sub-indices of one object not.
    #[error("object {0} is out of order or repeated")]
    Order(ObjectAddress),
    /// A VAR whose only sub-index is not 0, or an ARRAY/RECORD without a
    /// sub-index 0 of type UNSIGNED8.
    #[error("object {0} has the wrong shape for its kind")]
    Shape(ObjectAddress),
    /// A writable string or domain (the store keeps only numbers).
    #[error("object {0} is a writable string or domain")]
    WritableString(ObjectAddress),
    /// A default outside its limits, or limits of another type.
    #[error("object {0} has a default outside its limits or limits of another type")]
    Limits(ObjectAddress),
}

/// The value store of a device: one `u32` slot per sub-object of `objects`
/// (`N` at least their number), initialised from the defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct Dictionary<const N: usize> {
    objects: &'static [Object],
    node: NodeId,
    values: [u32; N],
}

/// The number of sub-objects of `objects` (the `N` a dictionary needs).
pub const fn sub_object_count(objects: &[Object]) -> usize {
    let mut n = 0;
    let mut i = 0;
    while i < objects.len() {
        n += objects[i].subs.len();
        i += 1;
    }
    n
}

impl<const N: usize> Dictionary<N> {
    /// A store for `objects` of node `node`, at the defaults.
    pub fn new(objects: &'static [Object], node: NodeId) -> Result<Self, TableError> {
        validate(objects, N)?;
        let mut d = Dictionary {
            objects,
            node,
            values: [0; N],
        };
        d.restore(|_| true);
        Ok(d)
    }

    /// The table.
    pub fn objects(&self) -> &'static [Object] {
        self.objects
    }

    /// The node id (the `$NODEID` of node-relative defaults).
    pub fn node(&self) -> NodeId {
        self.node
    }

    /// The sub-object at `address` and its slot, or the abort an SDO
    /// access to it gets.
    pub fn find(&self, address: ObjectAddress) -> Result<(usize, &'static SubObject), SdoAbort> {
        let mut slot = 0;
        for o in self.objects {
            if o.index == address.index {
                for s in o.subs {
                    if s.sub == address.sub {
                        return Ok((slot, s));
                    }
                    slot += 1;
                }
                return Err(SdoAbort::SubIndexDoesNotExist);
            }
            slot += o.subs.len();
        }
        Err(SdoAbort::ObjectDoesNotExist)
    }

    /// The stored value (no access check, no hooks).
    pub fn get(&self, address: ObjectAddress) -> Result<Value, SdoAbort> {
        let (slot, s) = self.find(address)?;
        Ok(match s.default {
            v @ (Value::Str(_) | Value::Domain(_)) => v,
            _ => Value::from_bits(s.data_type(), self.values[slot]).unwrap_or(s.default),
        })
    }

    /// An SDO upload's value: access checked, live values from `hooks`.
    pub fn read(
        &self,
        address: ObjectAddress,
        hooks: &impl ObjectHooks,
    ) -> Result<Value, SdoAbort> {
        let (_, s) = self.find(address)?;
        if !s.access.readable() {
            return Err(SdoAbort::WriteOnly);
        }
        match hooks.on_read(address) {
            Some(v) if v.data_type() == s.data_type() => Ok(v),
            Some(_) => Err(SdoAbort::General),
            None => self.get(address),
        }
    }

    /// The device itself sets a value (an actual value, its status): no
    /// access or limit check, only the type.
    pub fn set(&mut self, address: ObjectAddress, value: Value) -> Result<(), SdoAbort> {
        let (slot, s) = self.find(address)?;
        if value.data_type() != s.data_type() {
            return Err(SdoAbort::LengthMismatch);
        }
        self.values[slot] = value.to_bits().ok_or(SdoAbort::ReadOnly)?;
        Ok(())
    }

    /// An SDO download of `bytes` to `address`: checked against the table,
    /// then offered to `hooks`, then stored. Any error leaves the
    /// dictionary unchanged.
    pub fn write(
        &mut self,
        address: ObjectAddress,
        bytes: &[u8],
        hooks: &mut impl ObjectHooks,
    ) -> Result<(), SdoAbort> {
        let (slot, s) = self.find(address)?;
        if !s.access.writable() {
            return Err(SdoAbort::ReadOnly);
        }
        let size = s.data_type().size().ok_or(SdoAbort::ReadOnly)?;
        if bytes.len() > size {
            return Err(SdoAbort::LengthTooHigh);
        }
        if bytes.len() < size {
            return Err(SdoAbort::LengthTooLow);
        }
        let value = Value::from_le_bytes(s.data_type(), bytes).ok_or(SdoAbort::LengthMismatch)?;
        check_value(s, value, bytes)?;
        self.check_pdo_mapping(address, value)?;
        hooks.on_write(address, value)?;
        self.values[slot] = value.to_bits().ok_or(SdoAbort::ReadOnly)?;
        Ok(())
    }

    /// Restores the defaults of every object whose index `which` selects.
    pub fn restore(&mut self, which: impl Fn(u16) -> bool) {
        let mut slot = 0;
        for o in self.objects {
            for s in o.subs {
                if which(o.index) {
                    self.values[slot] = default_bits(s, self.node);
                }
                slot += 1;
            }
        }
    }

    /// NMT reset communication: 0x1000..=0x1FFF back to their defaults.
    pub fn reset_communication(&mut self) {
        self.restore(|i| (0x1000..=0x1FFF).contains(&i));
    }

    /// NMT reset node: every object back to its default.
    pub fn reset_node(&mut self) {
        self.restore(|_| true);
    }

    /// CiA 301 §7.5.2.36: mapping entries may change only while
    /// sub-index 0 is 0, must name a mappable object of the right length,
    /// and sub-index 0 may enable only entries that fit 64 bits.
    fn check_pdo_mapping(&self, address: ObjectAddress, value: Value) -> Result<(), SdoAbort> {
        let receive = (0x1600..=0x17FF).contains(&address.index);
        let transmit = (0x1A00..=0x1BFF).contains(&address.index);
        if !(receive || transmit) {
            return Ok(());
        }
        let entry_ok = |entry: u32| -> Result<u32, SdoAbort> {
            let (index, sub, bits) = split_mapping_entry(entry);
            let (_, s) = self
                .find(ObjectAddress { index, sub })
                .map_err(|_| SdoAbort::NotMappable)?;
            let size_bits = s.data_type().size().map_or(0, |b| 8 * b as u32);
            let direction_ok = if receive {
                s.access.writable()
            } else {
                s.access.readable()
            };
            if !s.pdo_mappable || !direction_ok || u32::from(bits) != size_bits {
                return Err(SdoAbort::NotMappable);
            }
            Ok(size_bits)
        };
        let count = |index| {
            self.get(ObjectAddress { index, sub: 0 })
                .ok()
                .and_then(|v| v.as_i64())
                .unwrap_or(0)
        };
        match (address.sub, value) {
            (0, Value::U8(n)) => {
                let mut total = 0u32;
                for sub in 1..=n {
                    let entry = match self.get(ObjectAddress {
                        index: address.index,
                        sub,
                    }) {
                        Ok(Value::U32(e)) => e,
                        _ => return Err(SdoAbort::PdoLength),
                    };
                    total += entry_ok(entry)?;
                }
                if total > 64 {
                    return Err(SdoAbort::PdoLength);
                }
                Ok(())
            }
            (_, Value::U32(entry)) => {
                if count(address.index) != 0 {
                    return Err(SdoAbort::UnsupportedAccess);
                }
                if entry != 0 {
                    entry_ok(entry)?;
                }
                Ok(())
            }
            _ => Err(SdoAbort::LengthMismatch),
        }
    }
}

/// Boolean 0/1, REAL32 finite, and the table's limits.
fn check_value(s: &SubObject, value: Value, bytes: &[u8]) -> Result<(), SdoAbort> {
    match value {
        Value::Boolean(_) if bytes[0] > 1 => return Err(SdoAbort::InvalidValue),
        Value::F32(f) if !f.is_finite() => return Err(SdoAbort::InvalidValue),
        _ => {}
    }
    let below = |limit: Option<Value>| match (value, limit) {
        (Value::F32(v), Some(Value::F32(l))) => v < l,
        (v, Some(l)) => matches!((v.as_i64(), l.as_i64()), (Some(v), Some(l)) if v < l),
        (_, None) => false,
    };
    let above = |limit: Option<Value>| match (value, limit) {
        (Value::F32(v), Some(Value::F32(l))) => v > l,
        (v, Some(l)) => matches!((v.as_i64(), l.as_i64()), (Some(v), Some(l)) if v > l),
        (_, None) => false,
    };
    if above(s.high) {
        return Err(SdoAbort::ValueTooHigh);
    }
    if below(s.low) {
        return Err(SdoAbort::ValueTooLow);
    }
    Ok(())
}

/// The slot bits of `s`'s default on node `node`.
fn default_bits(s: &SubObject, node: NodeId) -> u32 {
    let bits = s.default.to_bits().unwrap_or(0);
    if s.node_relative {
        bits.wrapping_add(u32::from(node.get()))
    } else {
        bits
    }
}

/// Checks the invariants a table must keep (see [`TableError`]).
pub fn validate(objects: &[Object], capacity: usize) -> Result<(), TableError> {
    let actual = sub_object_count(objects);
    if actual > capacity {
        return Err(TableError::Capacity { actual, capacity });
    }
    let mut last_index: Option<u16> = None;
    for o in objects {
        let at = |sub| ObjectAddress {
            index: o.index,
            sub,
        };
        if last_index.is_some_and(|l| l >= o.index) {
            return Err(TableError::Order(at(0)));
        }
        last_index = Some(o.index);
        let shape_ok = match o.kind {
            ObjectKind::Var => o.subs.len() == 1 && o.subs[0].sub == 0,
            ObjectKind::Array | ObjectKind::Record => {
                matches!(o.subs.first(), Some(s) if s.sub == 0 && matches!(s.default, Value::U8(_)))
            }
        };
        if !shape_ok {
            return Err(TableError::Shape(at(0)));
        }
        let mut last_sub: Option<u8> = None;
        for s in o.subs {
            if last_sub.is_some_and(|l| l >= s.sub) {
                return Err(TableError::Order(at(s.sub)));
            }
            last_sub = Some(s.sub);
            if s.data_type().size().is_none() && s.access.writable() {
                return Err(TableError::WritableString(at(s.sub)));
            }
            let typed = |l: Option<Value>| l.map_or(true, |l| l.data_type() == s.data_type());
            if !typed(s.low) || !typed(s.high) {
                return Err(TableError::Limits(at(s.sub)));
            }
            if let Some(size) = s.data_type().size() {
                let mut bytes = [0u8; 4];
                s.default.write_le(&mut bytes);
                if !s.node_relative && check_value(s, s.default, &bytes[..size]).is_err() {
                    return Err(TableError::Limits(at(s.sub)));
                }
            }
        }
    }
    Ok(())
}
