//! SDO abort codes (CiA 301 §7.2.4.3.17, Table 22) with their meanings.

/// An SDO abort code. The codes of CiA 301 have a variant each; any other
/// 32-bit code a device sends is kept as [`SdoAbort::Other`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SdoAbort {
    /// 0x05030000: toggle bit not alternated.
    ToggleBit,
    /// 0x05040000: SDO protocol timed out.
    Timeout,
    /// 0x05040001: client/server command specifier not valid or unknown.
    CommandSpecifier,
    /// 0x05040002: invalid block size (block mode only).
    BlockSize,
    /// 0x05040003: invalid sequence number (block mode only).
    SequenceNumber,
    /// 0x05040004: CRC error (block mode only).
    Crc,
    /// 0x05040005: out of memory.
    OutOfMemory,
    /// 0x06010000: unsupported access to an object.
    UnsupportedAccess,
    /// 0x06010001: attempt to read a write only object.
    WriteOnly,
    /// 0x06010002: attempt to write a read only object.
    ReadOnly,
    /// 0x06020000: object does not exist in the object dictionary.
    ObjectDoesNotExist,
    /// 0x06040041: object cannot be mapped to the PDO.
    NotMappable,
    /// 0x06040042: the number and length of the objects to be mapped would exceed the PDO length.
    PdoLength,
    /// 0x06040043: general parameter incompatibility reason.
    ParameterIncompatible,
    /// 0x06040047: general internal incompatibility in the device.
    InternalIncompatible,
    /// 0x06060000: access failed due to a hardware error.
    HardwareError,
    /// 0x06070010: data type does not match, length of service parameter does not match.
    LengthMismatch,
    /// 0x06070012: data type does not match, length of service parameter too high.
    LengthTooHigh,
    /// 0x06070013: data type does not match, length of service parameter too low.
    LengthTooLow,
    /// 0x06090011: sub-index does not exist.
    SubIndexDoesNotExist,
    /// 0x06090030: invalid value for parameter (download only).
    InvalidValue,
    /// 0x06090031: value of parameter written too high (download only).
    ValueTooHigh,
    /// 0x06090032: value of parameter written too low (download only).
    ValueTooLow,
    /// 0x06090036: maximum value is less than minimum value.
    MaxBelowMin,
    /// 0x060a0023: resource not available: SDO connection.
    NoSdoConnection,
    /// 0x08000000: general error.
    General,
    /// 0x08000020: data cannot be transferred or stored to the application.
    CannotStore,
    /// 0x08000021: data cannot be transferred or stored to the application because of local control.
    LocalControl,
    /// 0x08000022: data cannot be transferred or stored to the application because of the present device state.
    DeviceState,
    /// 0x08000023: object dictionary dynamic generation fails or no object dictionary is present.
    NoDictionary,
    /// 0x08000024: no data available.
    NoData,
    /// A code CiA 301 does not define (manufacturer specific or wrong).
    Other(u32),
}

impl SdoAbort {
    /// Every code CiA 301 defines.
    pub const KNOWN: [SdoAbort; 31] = [
        SdoAbort::ToggleBit,
        SdoAbort::Timeout,
        SdoAbort::CommandSpecifier,
        SdoAbort::BlockSize,
        SdoAbort::SequenceNumber,
        SdoAbort::Crc,
        SdoAbort::OutOfMemory,
        SdoAbort::UnsupportedAccess,
        SdoAbort::WriteOnly,
        SdoAbort::ReadOnly,
        SdoAbort::ObjectDoesNotExist,
        SdoAbort::NotMappable,
        SdoAbort::PdoLength,
        SdoAbort::ParameterIncompatible,
        SdoAbort::InternalIncompatible,
        SdoAbort::HardwareError,
        SdoAbort::LengthMismatch,
        SdoAbort::LengthTooHigh,
        SdoAbort::LengthTooLow,
        SdoAbort::SubIndexDoesNotExist,
        SdoAbort::InvalidValue,
        SdoAbort::ValueTooHigh,
        SdoAbort::ValueTooLow,
        SdoAbort::MaxBelowMin,
        SdoAbort::NoSdoConnection,
        SdoAbort::General,
        SdoAbort::CannotStore,
        SdoAbort::LocalControl,
        SdoAbort::DeviceState,
        SdoAbort::NoDictionary,
        SdoAbort::NoData,
    ];

    /// The 32-bit code on the wire.
    pub const fn code(self) -> u32 {
        match self {
            SdoAbort::ToggleBit => 0x05030000,
            SdoAbort::Timeout => 0x05040000,
            SdoAbort::CommandSpecifier => 0x05040001,
            SdoAbort::BlockSize => 0x05040002,
            SdoAbort::SequenceNumber => 0x05040003,
            SdoAbort::Crc => 0x05040004,
            SdoAbort::OutOfMemory => 0x05040005,
            SdoAbort::UnsupportedAccess => 0x06010000,
            SdoAbort::WriteOnly => 0x06010001,
            SdoAbort::ReadOnly => 0x06010002,
            SdoAbort::ObjectDoesNotExist => 0x06020000,
            SdoAbort::NotMappable => 0x06040041,
            SdoAbort::PdoLength => 0x06040042,
            SdoAbort::ParameterIncompatible => 0x06040043,
            SdoAbort::InternalIncompatible => 0x06040047,
            SdoAbort::HardwareError => 0x06060000,
            SdoAbort::LengthMismatch => 0x06070010,
            SdoAbort::LengthTooHigh => 0x06070012,
            SdoAbort::LengthTooLow => 0x06070013,
            SdoAbort::SubIndexDoesNotExist => 0x06090011,
            SdoAbort::InvalidValue => 0x06090030,
            SdoAbort::ValueTooHigh => 0x06090031,
            SdoAbort::ValueTooLow => 0x06090032,
            SdoAbort::MaxBelowMin => 0x06090036,
            SdoAbort::NoSdoConnection => 0x060a0023,
            SdoAbort::General => 0x08000000,
            SdoAbort::CannotStore => 0x08000020,
            SdoAbort::LocalControl => 0x08000021,
            SdoAbort::DeviceState => 0x08000022,
            SdoAbort::NoDictionary => 0x08000023,
            SdoAbort::NoData => 0x08000024,
            SdoAbort::Other(code) => code,
        }
    }

    /// The abort for a wire code.
    pub const fn from_code(code: u32) -> SdoAbort {
        match code {
            0x05030000 => SdoAbort::ToggleBit,
            0x05040000 => SdoAbort::Timeout,
            0x05040001 => SdoAbort::CommandSpecifier,
            0x05040002 => SdoAbort::BlockSize,
            0x05040003 => SdoAbort::SequenceNumber,
            0x05040004 => SdoAbort::Crc,
            0x05040005 => SdoAbort::OutOfMemory,
            0x06010000 => SdoAbort::UnsupportedAccess,
            0x06010001 => SdoAbort::WriteOnly,
            0x06010002 => SdoAbort::ReadOnly,
            0x06020000 => SdoAbort::ObjectDoesNotExist,
            0x06040041 => SdoAbort::NotMappable,
            0x06040042 => SdoAbort::PdoLength,
            0x06040043 => SdoAbort::ParameterIncompatible,
            0x06040047 => SdoAbort::InternalIncompatible,
            0x06060000 => SdoAbort::HardwareError,
            0x06070010 => SdoAbort::LengthMismatch,
            0x06070012 => SdoAbort::LengthTooHigh,
            0x06070013 => SdoAbort::LengthTooLow,
            0x06090011 => SdoAbort::SubIndexDoesNotExist,
            0x06090030 => SdoAbort::InvalidValue,
            0x06090031 => SdoAbort::ValueTooHigh,
            0x06090032 => SdoAbort::ValueTooLow,
            0x06090036 => SdoAbort::MaxBelowMin,
            0x060a0023 => SdoAbort::NoSdoConnection,
            0x08000000 => SdoAbort::General,
            0x08000020 => SdoAbort::CannotStore,
            0x08000021 => SdoAbort::LocalControl,
            0x08000022 => SdoAbort::DeviceState,
            0x08000023 => SdoAbort::NoDictionary,
            0x08000024 => SdoAbort::NoData,
            other => SdoAbort::Other(other),
        }
    }

    /// Its meaning as CiA 301 words it.
    pub const fn meaning(self) -> &'static str {
        match self {
            SdoAbort::ToggleBit => "toggle bit not alternated",
            SdoAbort::Timeout => "SDO protocol timed out",
            SdoAbort::CommandSpecifier => "client/server command specifier not valid or unknown",
            SdoAbort::BlockSize => "invalid block size (block mode only)",
            SdoAbort::SequenceNumber => "invalid sequence number (block mode only)",
            SdoAbort::Crc => "CRC error (block mode only)",
            SdoAbort::OutOfMemory => "out of memory",
            SdoAbort::UnsupportedAccess => "unsupported access to an object",
            SdoAbort::WriteOnly => "attempt to read a write only object",
            SdoAbort::ReadOnly => "attempt to write a read only object",
            SdoAbort::ObjectDoesNotExist => "object does not exist in the object dictionary",
            SdoAbort::NotMappable => "object cannot be mapped to the PDO",
            SdoAbort::PdoLength => "the number and length of the objects to be mapped would exceed the PDO length",
            SdoAbort::ParameterIncompatible => "general parameter incompatibility reason",
            SdoAbort::InternalIncompatible => "general internal incompatibility in the device",
            SdoAbort::HardwareError => "access failed due to a hardware error",
            SdoAbort::LengthMismatch => "data type does not match, length of service parameter does not match",
            SdoAbort::LengthTooHigh => "data type does not match, length of service parameter too high",
            SdoAbort::LengthTooLow => "data type does not match, length of service parameter too low",
            SdoAbort::SubIndexDoesNotExist => "sub-index does not exist",
            SdoAbort::InvalidValue => "invalid value for parameter (download only)",
            SdoAbort::ValueTooHigh => "value of parameter written too high (download only)",
            SdoAbort::ValueTooLow => "value of parameter written too low (download only)",
            SdoAbort::MaxBelowMin => "maximum value is less than minimum value",
            SdoAbort::NoSdoConnection => "resource not available: SDO connection",
            SdoAbort::General => "general error",
            SdoAbort::CannotStore => "data cannot be transferred or stored to the application",
            SdoAbort::LocalControl => "data cannot be transferred or stored to the application because of local control",
            SdoAbort::DeviceState => "data cannot be transferred or stored to the application because of the present device state",
            SdoAbort::NoDictionary => "object dictionary dynamic generation fails or no object dictionary is present",
            SdoAbort::NoData => "no data available",
            SdoAbort::Other(_) => "abort code not defined by CiA 301",
        }
    }
}

impl core::fmt::Display for SdoAbort {
    /// `0x06020000 (object does not exist in the object dictionary)`.
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:#010x} ({})", self.code(), self.meaning())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip_and_are_distinct() {
        for (i, a) in SdoAbort::KNOWN.iter().enumerate() {
            assert_eq!(SdoAbort::from_code(a.code()), *a);
            assert!(SdoAbort::KNOWN[..i].iter().all(|b| b.code() != a.code()));
        }
        assert_eq!(
            SdoAbort::from_code(0x1234_5678),
            SdoAbort::Other(0x1234_5678)
        );
        assert_eq!(
            SdoAbort::ObjectDoesNotExist.to_string(),
            "0x06020000 (object does not exist in the object dictionary)"
        );
        assert_eq!(SdoAbort::Timeout.code(), 0x0504_0000);
        assert_eq!(SdoAbort::DeviceState.code(), 0x0800_0022);
    }
}
