//! The object dictionary (CiA 301 §7.4): a static table of objects per
//! device ([`Object`], [`SubObject`]) and the value store an SDO server
//! reads and writes ([`Dictionary`]).
//!
//! The table is the single source of a device's dictionary: the store is
//! built from it, its EDS file is written from it
//! ([`eds`](crate::canopen::eds)), and the tests check both against it.
//!
//! Values of up to 32 bits are stored; VISIBLE_STRING and DOMAIN objects
//! are constants of the table (read-only), which is all the product's
//! devices need and keeps the store a fixed array of `u32`.

mod dictionary;

pub use dictionary::{
    sub_object_count as sub_object_count_of, validate, Dictionary, ObjectHooks, TableError,
};

/// A CiA 301 data type (the EDS `DataType` code).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DataType {
    /// 0x0001 BOOLEAN (one byte on the wire, 0 or 1).
    Boolean,
    /// 0x0002 INTEGER8.
    Integer8,
    /// 0x0003 INTEGER16.
    Integer16,
    /// 0x0004 INTEGER32.
    Integer32,
    /// 0x0005 UNSIGNED8.
    Unsigned8,
    /// 0x0006 UNSIGNED16.
    Unsigned16,
    /// 0x0007 UNSIGNED32.
    Unsigned32,
    /// 0x0008 REAL32 (IEEE 754 single).
    Real32,
    /// 0x0009 VISIBLE_STRING.
    VisibleString,
    /// 0x000F DOMAIN (bytes).
    Domain,
}

impl DataType {
    /// The CiA 301 data type index (EDS `DataType=`).
    pub const fn code(self) -> u16 {
        match self {
            DataType::Boolean => 0x0001,
            DataType::Integer8 => 0x0002,
            DataType::Integer16 => 0x0003,
            DataType::Integer32 => 0x0004,
            DataType::Unsigned8 => 0x0005,
            DataType::Unsigned16 => 0x0006,
            DataType::Unsigned32 => 0x0007,
            DataType::Real32 => 0x0008,
            DataType::VisibleString => 0x0009,
            DataType::Domain => 0x000F,
        }
    }

    /// The size on the wire in bytes; `None` for strings and domains.
    pub const fn size(self) -> Option<usize> {
        match self {
            DataType::Boolean | DataType::Integer8 | DataType::Unsigned8 => Some(1),
            DataType::Integer16 | DataType::Unsigned16 => Some(2),
            DataType::Integer32 | DataType::Unsigned32 | DataType::Real32 => Some(4),
            DataType::VisibleString | DataType::Domain => None,
        }
    }

    /// The CiA 301 name.
    pub const fn name(self) -> &'static str {
        match self {
            DataType::Boolean => "BOOLEAN",
            DataType::Integer8 => "INTEGER8",
            DataType::Integer16 => "INTEGER16",
            DataType::Integer32 => "INTEGER32",
            DataType::Unsigned8 => "UNSIGNED8",
            DataType::Unsigned16 => "UNSIGNED16",
            DataType::Unsigned32 => "UNSIGNED32",
            DataType::Real32 => "REAL32",
            DataType::VisibleString => "VISIBLE_STRING",
            DataType::Domain => "DOMAIN",
        }
    }
}

/// Access over SDO (EDS `AccessType=`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Access {
    /// `ro`: read only; the device may change it.
    ReadOnly,
    /// `wo`: write only.
    WriteOnly,
    /// `rw`: read and write.
    ReadWrite,
    /// `const`: read only and never changes.
    Const,
}

impl Access {
    /// The EDS spelling.
    pub const fn eds(self) -> &'static str {
        match self {
            Access::ReadOnly => "ro",
            Access::WriteOnly => "wo",
            Access::ReadWrite => "rw",
            Access::Const => "const",
        }
    }

    /// Whether an SDO upload may read it.
    pub const fn readable(self) -> bool {
        !matches!(self, Access::WriteOnly)
    }

    /// Whether an SDO download may write it.
    pub const fn writable(self) -> bool {
        matches!(self, Access::WriteOnly | Access::ReadWrite)
    }
}

/// A value of one of the [`DataType`]s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// BOOLEAN.
    Boolean(bool),
    /// INTEGER8.
    I8(i8),
    /// INTEGER16.
    I16(i16),
    /// INTEGER32.
    I32(i32),
    /// UNSIGNED8.
    U8(u8),
    /// UNSIGNED16.
    U16(u16),
    /// UNSIGNED32.
    U32(u32),
    /// REAL32.
    F32(f32),
    /// VISIBLE_STRING (a constant of the table).
    Str(&'static str),
    /// DOMAIN (a constant of the table).
    Domain(&'static [u8]),
}

impl Value {
    /// Its data type.
    pub const fn data_type(&self) -> DataType {
        match self {
            Value::Boolean(_) => DataType::Boolean,
            Value::I8(_) => DataType::Integer8,
            Value::I16(_) => DataType::Integer16,
            Value::I32(_) => DataType::Integer32,
            Value::U8(_) => DataType::Unsigned8,
            Value::U16(_) => DataType::Unsigned16,
            Value::U32(_) => DataType::Unsigned32,
            Value::F32(_) => DataType::Real32,
            Value::Str(_) => DataType::VisibleString,
            Value::Domain(_) => DataType::Domain,
        }
    }

    /// The value's little-endian wire bytes zero-extended into a `u32`
    /// (the store's slot); `None` for strings and domains.
    pub fn to_bits(&self) -> Option<u32> {
        Some(match *self {
            Value::Boolean(b) => u32::from(b),
            Value::I8(v) => u32::from(v as u8),
            Value::I16(v) => u32::from(v as u16),
            Value::I32(v) => v as u32,
            Value::U8(v) => u32::from(v),
            Value::U16(v) => u32::from(v),
            Value::U32(v) => v,
            Value::F32(v) => v.to_bits(),
            Value::Str(_) | Value::Domain(_) => return None,
        })
    }

    /// The value of a numeric `data_type` from its slot bits (truncated
    /// to the type's width); `None` for strings and domains.
    pub fn from_bits(data_type: DataType, bits: u32) -> Option<Value> {
        Some(match data_type {
            DataType::Boolean => Value::Boolean(bits & 1 != 0),
            DataType::Integer8 => Value::I8(bits as u8 as i8),
            DataType::Integer16 => Value::I16(bits as u16 as i16),
            DataType::Integer32 => Value::I32(bits as i32),
            DataType::Unsigned8 => Value::U8(bits as u8),
            DataType::Unsigned16 => Value::U16(bits as u16),
            DataType::Unsigned32 => Value::U32(bits),
            DataType::Real32 => Value::F32(f32::from_bits(bits)),
            DataType::VisibleString | DataType::Domain => return None,
        })
    }

    /// The value of a numeric `data_type` from exactly its wire bytes.
    pub fn from_le_bytes(data_type: DataType, bytes: &[u8]) -> Option<Value> {
        if Some(bytes.len()) != data_type.size() {
            return None;
        }
        let mut word = [0u8; 4];
        word[..bytes.len()].copy_from_slice(bytes);
        Value::from_bits(data_type, u32::from_le_bytes(word))
    }

    /// Writes the wire bytes into `out` and returns how many; strings and
    /// domains longer than `out` are cut (callers size `out` from
    /// [`Value::wire_len`]).
    pub fn write_le(&self, out: &mut [u8]) -> usize {
        let bytes: &[u8] = match self {
            Value::Str(s) => s.as_bytes(),
            Value::Domain(d) => d,
            v => {
                let n = v.data_type().size().unwrap_or(0).min(out.len());
                let bits = v.to_bits().unwrap_or(0).to_le_bytes();
                out[..n].copy_from_slice(&bits[..n]);
                return n;
            }
        };
        let n = bytes.len().min(out.len());
        out[..n].copy_from_slice(&bytes[..n]);
        n
    }

    /// The number of bytes on the wire.
    pub fn wire_len(&self) -> usize {
        match self {
            Value::Str(s) => s.len(),
            Value::Domain(d) => d.len(),
            v => v.data_type().size().unwrap_or(0),
        }
    }

    /// An integer value (or boolean) as `i64`, for limit checks.
    pub fn as_i64(&self) -> Option<i64> {
        Some(match *self {
            Value::Boolean(b) => i64::from(b),
            Value::I8(v) => i64::from(v),
            Value::I16(v) => i64::from(v),
            Value::I32(v) => i64::from(v),
            Value::U8(v) => i64::from(v),
            Value::U16(v) => i64::from(v),
            Value::U32(v) => i64::from(v),
            Value::F32(_) | Value::Str(_) | Value::Domain(_) => return None,
        })
    }
}

impl core::fmt::Display for Value {
    /// As CiA 306 writes values: unsigned in zero-padded hex (`0x0198` for
    /// an UNSIGNED16), signed and BOOLEAN in decimal, strings as they are,
    /// domains as hex bytes.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            Value::Boolean(b) => write!(f, "{}", u8::from(b)),
            Value::U8(x) => write!(f, "{x:#04X}"),
            Value::U16(x) => write!(f, "{x:#06X}"),
            Value::U32(x) => write!(f, "{x:#010X}"),
            Value::I8(x) => write!(f, "{x}"),
            Value::I16(x) => write!(f, "{x}"),
            Value::I32(x) => write!(f, "{x}"),
            Value::F32(x) => write!(f, "{x:?}"),
            Value::Str(t) => f.write_str(t),
            Value::Domain(d) => d.iter().try_for_each(|b| write!(f, "{b:02X}")),
        }
    }
}

/// How an object is organised (EDS `ObjectType=`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ObjectKind {
    /// 0x7 VAR: one value at sub-index 0.
    Var,
    /// 0x8 ARRAY: sub-index 0 is the count, the rest share one type.
    Array,
    /// 0x9 RECORD: sub-index 0 is the highest sub-index, fields of any type.
    Record,
}

impl ObjectKind {
    /// The EDS object code.
    pub const fn code(self) -> u8 {
        match self {
            ObjectKind::Var => 0x7,
            ObjectKind::Array => 0x8,
            ObjectKind::Record => 0x9,
        }
    }
}

/// One sub-index of an object: one value with its type, access and limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubObject {
    /// Sub-index.
    pub sub: u8,
    /// Parameter name (EDS `ParameterName=`).
    pub name: &'static str,
    /// Access over SDO.
    pub access: Access,
    /// Whether a PDO may map it (EDS `PDOMapping=`).
    pub pdo_mappable: bool,
    /// Value after power-on and reset; its variant is the data type.
    pub default: Value,
    /// Whether the node id is added to `default` (EDS `$NODEID+…`), as for
    /// COB-IDs of the pre-defined connection set.
    pub node_relative: bool,
    /// Smallest value a write may set (EDS `LowLimit=`).
    pub low: Option<Value>,
    /// Largest value a write may set (EDS `HighLimit=`).
    pub high: Option<Value>,
}

impl SubObject {
    /// A read-only sub-object, not mappable, no limits.
    pub const fn ro(sub: u8, name: &'static str, default: Value) -> SubObject {
        SubObject {
            sub,
            name,
            access: Access::ReadOnly,
            pdo_mappable: false,
            default,
            node_relative: false,
            low: None,
            high: None,
        }
    }

    /// A `const` sub-object.
    pub const fn constant(sub: u8, name: &'static str, default: Value) -> SubObject {
        SubObject::ro(sub, name, default).access(Access::Const)
    }

    /// A read-write sub-object.
    pub const fn rw(sub: u8, name: &'static str, default: Value) -> SubObject {
        SubObject::ro(sub, name, default).access(Access::ReadWrite)
    }

    /// With another access.
    pub const fn access(mut self, access: Access) -> SubObject {
        self.access = access;
        self
    }

    /// PDO mappable.
    pub const fn mappable(mut self) -> SubObject {
        self.pdo_mappable = true;
        self
    }

    /// With write limits.
    pub const fn limits(mut self, low: Value, high: Value) -> SubObject {
        self.low = Some(low);
        self.high = Some(high);
        self
    }

    /// Default plus the node id.
    pub const fn plus_node_id(mut self) -> SubObject {
        self.node_relative = true;
        self
    }

    /// Its data type.
    pub const fn data_type(&self) -> DataType {
        self.default.data_type()
    }
}

/// One object of the dictionary: an index and its sub-objects, in
/// ascending sub-index order (a VAR has exactly sub-index 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Object {
    /// Index.
    pub index: u16,
    /// Object name (EDS `ParameterName=` of the object).
    pub name: &'static str,
    /// VAR, ARRAY or RECORD.
    pub kind: ObjectKind,
    /// Its sub-objects.
    pub subs: &'static [SubObject],
}

/// `(index, sub)` written `0x1017:00`, as errors and tools name objects.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ObjectAddress {
    /// Index.
    pub index: u16,
    /// Sub-index.
    pub sub: u8,
}

impl core::fmt::Display for ObjectAddress {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:#06x}:{:02x}", self.index, self.sub)
    }
}

/// A PDO mapping entry (0x1600.., 0x1A00..): index in bits 16..=31,
/// sub-index in 8..=15, length in bits in 0..=7.
pub const fn mapping_entry(index: u16, sub: u8, bits: u8) -> u32 {
    ((index as u32) << 16) | ((sub as u32) << 8) | bits as u32
}

/// The (index, sub, bits) of a mapping entry.
pub const fn split_mapping_entry(entry: u32) -> (u16, u8, u8) {
    ((entry >> 16) as u16, (entry >> 8) as u8, entry as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_round_trip_through_slots_and_bytes() {
        let samples = [
            Value::Boolean(true),
            Value::I8(-5),
            Value::I16(-30_000),
            Value::I32(i32::MIN),
            Value::U8(200),
            Value::U16(0xBEEF),
            Value::U32(0xDEAD_BEEF),
            Value::F32(-1.5),
        ];
        for v in samples {
            let dt = v.data_type();
            assert_eq!(Value::from_bits(dt, v.to_bits().unwrap()), Some(v));
            let mut buf = [0u8; 8];
            let n = v.write_le(&mut buf);
            assert_eq!(Some(n), dt.size());
            assert_eq!(Value::from_le_bytes(dt, &buf[..n]), Some(v));
            assert_eq!(Value::from_le_bytes(dt, &buf[..n + 1]), None);
        }
        // INTEGER16 −2 is FE FF on the wire (little-endian two's complement).
        let mut buf = [0u8; 2];
        Value::I16(-2).write_le(&mut buf);
        assert_eq!(buf, [0xFE, 0xFF]);
        let mut s = [0u8; 3];
        assert_eq!(Value::Str("valve").write_le(&mut s), 3);
        assert_eq!(&s, b"val");
        assert_eq!(Value::Str("valve").wire_len(), 5);
    }

    #[test]
    fn mapping_entries() {
        assert_eq!(mapping_entry(0x6040, 0, 16), 0x6040_0010);
        assert_eq!(split_mapping_entry(0x6301_0110), (0x6301, 1, 16));
        let a = ObjectAddress {
            index: 0x1017,
            sub: 0,
        };
        assert_eq!(a.to_string(), "0x1017:00");
    }
}
