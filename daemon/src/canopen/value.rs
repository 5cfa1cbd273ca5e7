//! Values of the tools' `--type`: text to wire bytes and back.

use anyhow::{bail, Context, Result};
use firmware_model::canopen::od::{DataType, Value};
use serde_json::json;

use super::TypeName;

impl TypeName {
    /// The CiA 301 data type.
    pub(crate) fn data_type(self) -> DataType {
        match self {
            TypeName::Bool => DataType::Boolean,
            TypeName::U8 => DataType::Unsigned8,
            TypeName::U16 => DataType::Unsigned16,
            TypeName::U32 => DataType::Unsigned32,
            TypeName::I8 => DataType::Integer8,
            TypeName::I16 => DataType::Integer16,
            TypeName::I32 => DataType::Integer32,
            TypeName::F32 => DataType::Real32,
            TypeName::Str => DataType::VisibleString,
        }
    }

    fn name(self) -> &'static str {
        match self {
            TypeName::Bool => "bool",
            TypeName::U8 => "u8",
            TypeName::U16 => "u16",
            TypeName::U32 => "u32",
            TypeName::I8 => "i8",
            TypeName::I16 => "i16",
            TypeName::I32 => "i32",
            TypeName::F32 => "f32",
            TypeName::Str => "str",
        }
    }
}

/// The wire bytes of `text` as a value of `ty` (integers also in hex).
pub fn encode(text: &str, ty: TypeName) -> Result<Vec<u8>> {
    let out_of_range = || format!("value `{text}` does not fit --type {}", ty.name());
    let int = |text: &str| -> Result<i128> {
        let (negative, digits) = match text.strip_prefix('-') {
            Some(rest) => (true, rest),
            None => (false, text),
        };
        let magnitude = match digits
            .strip_prefix("0x")
            .or_else(|| digits.strip_prefix("0X"))
        {
            Some(hex) => i128::from_str_radix(hex, 16),
            None => digits.parse::<i128>(),
        }
        .with_context(|| format!("value `{text}` is not an integer (write 200 or 0xC8)"))?;
        Ok(if negative { -magnitude } else { magnitude })
    };
    let value = match ty {
        TypeName::Str => return Ok(text.as_bytes().to_vec()),
        TypeName::Bool => match text {
            "1" | "true" => Value::Boolean(true),
            "0" | "false" => Value::Boolean(false),
            _ => bail!("value `{text}` is not a boolean (true, false, 1 or 0)"),
        },
        TypeName::F32 => {
            let v: f32 = text
                .parse()
                .with_context(|| format!("value `{text}` is not a number"))?;
            if !v.is_finite() {
                bail!("value `{text}` is not finite");
            }
            Value::F32(v)
        }
        TypeName::U8 => Value::U8(u8::try_from(int(text)?).ok().with_context(out_of_range)?),
        TypeName::U16 => Value::U16(u16::try_from(int(text)?).ok().with_context(out_of_range)?),
        TypeName::U32 => Value::U32(u32::try_from(int(text)?).ok().with_context(out_of_range)?),
        TypeName::I8 => Value::I8(i8::try_from(int(text)?).ok().with_context(out_of_range)?),
        TypeName::I16 => Value::I16(i16::try_from(int(text)?).ok().with_context(out_of_range)?),
        TypeName::I32 => Value::I32(i32::try_from(int(text)?).ok().with_context(out_of_range)?),
    };
    let mut bytes = vec![0u8; value.wire_len()];
    let n = value.write_le(&mut bytes);
    bytes.truncate(n);
    Ok(bytes)
}

/// The uploaded `bytes` for people: as `ty` when given, else as the
/// unsigned number their length suggests and, when printable, as text.
pub fn describe(bytes: &[u8], ty: Option<TypeName>) -> Result<String> {
    match ty {
        Some(TypeName::Str) => Ok(String::from_utf8_lossy(bytes).into_owned()),
        Some(ty) => {
            let value = Value::from_le_bytes(ty.data_type(), bytes).with_context(|| {
                format!(
                    "the device sent {} bytes, which is no {} (it has {})",
                    bytes.len(),
                    ty.name(),
                    ty.data_type().size().unwrap_or(0)
                )
            })?;
            Ok(show(&value))
        }
        None => Ok(guess(bytes)),
    }
}

/// The uploaded `bytes` as JSON: the raw hex, and the value when typed.
pub fn json(bytes: &[u8], ty: Option<TypeName>) -> Result<serde_json::Value> {
    let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
    let value = match ty {
        Some(TypeName::Str) => json!(String::from_utf8_lossy(bytes)),
        Some(ty) => {
            let v = Value::from_le_bytes(ty.data_type(), bytes).with_context(|| {
                format!(
                    "the device sent {} bytes, which is no {}",
                    bytes.len(),
                    ty.name()
                )
            })?;
            match v {
                Value::Boolean(b) => json!(b),
                Value::F32(f) => json!(f),
                other => json!(other.as_i64()),
            }
        }
        None => serde_json::Value::Null,
    };
    Ok(json!({ "bytes_hex": hex, "length": bytes.len(), "value": value }))
}

fn show(value: &Value) -> String {
    match *value {
        Value::Boolean(b) => b.to_string(),
        Value::F32(f) => f.to_string(),
        Value::U8(v) => format!("{v} (0x{v:02x})"),
        Value::U16(v) => format!("{v} (0x{v:04x})"),
        Value::U32(v) => format!("{v} (0x{v:08x})"),
        Value::I8(v) => v.to_string(),
        Value::I16(v) => v.to_string(),
        Value::I32(v) => v.to_string(),
        Value::Str(s) => s.to_string(),
        Value::Domain(d) => format!("{d:02x?}"),
    }
}

fn guess(bytes: &[u8]) -> String {
    let hex: Vec<String> = bytes.iter().map(|b| format!("{b:02x}")).collect();
    let hex = hex.join(" ");
    let number = match bytes.len() {
        1 => Some(u32::from(bytes[0])),
        2 => Some(u32::from(u16::from_le_bytes([bytes[0], bytes[1]]))),
        4 => Some(u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]])),
        _ => None,
    };
    let printable = !bytes.is_empty() && bytes.iter().all(|b| (0x20..0x7F).contains(b));
    match (number, printable) {
        (Some(n), _) if !printable || bytes.len() < 3 => format!("{n} (0x{n:x}; bytes {hex})"),
        (_, true) => format!("\"{}\" (bytes {hex})", String::from_utf8_lossy(bytes)),
        _ => format!("bytes {hex}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_encode_little_endian_in_range() {
        assert_eq!(encode("200", TypeName::U16).unwrap(), vec![200, 0]);
        assert_eq!(encode("0x1234", TypeName::U16).unwrap(), vec![0x34, 0x12]);
        assert_eq!(encode("-1", TypeName::I8).unwrap(), vec![0xFF]);
        assert_eq!(encode("-0x10", TypeName::I16).unwrap(), vec![0xF0, 0xFF]);
        assert_eq!(
            encode("1.5", TypeName::F32).unwrap(),
            1.5f32.to_le_bytes().to_vec()
        );
        assert_eq!(encode("name", TypeName::Str).unwrap(), b"name".to_vec());
        assert!(encode("256", TypeName::U8)
            .unwrap_err()
            .to_string()
            .contains("does not fit"));
        assert!(encode("-1", TypeName::U32)
            .unwrap_err()
            .to_string()
            .contains("does not fit"));
        assert!(encode("NaN", TypeName::F32).is_err());
        assert!(encode("yes", TypeName::Bool).is_err());
    }

    #[test]
    fn uploads_read_as_people_expect() {
        assert_eq!(
            describe(&[0x98, 0x01, 0, 0], Some(TypeName::U32)).unwrap(),
            "408 (0x00000198)"
        );
        assert_eq!(
            describe(&[0x98, 0x01, 0, 0], None).unwrap(),
            "408 (0x198; bytes 98 01 00 00)"
        );
        assert_eq!(
            describe(b"valve", None).unwrap(),
            "\"valve\" (bytes 76 61 6c 76 65)"
        );
        assert!(describe(&[1, 2, 3], Some(TypeName::U32)).is_err());
    }
}
