//! EDS files (CiA 306, electronic data sheet, version 4.0) written from
//! a device's object table, so that the shipped files
//! (`firmware-model/protocol/valve.eds`, `sensor.eds`) and the
//! dictionary cannot disagree (`tests/canopen_eds.rs` compares them, and
//! checks them with the python `canopen` package, an independent reader).
//!
//! Std only: it builds a `String`.

use core::fmt::Write as _;

use super::devices::{self, sensor, valve};
use super::od::{Object, ObjectKind, SubObject};

/// What an EDS says about the device beyond its objects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeviceFile {
    /// `[FileInfo] FileName`.
    pub file_name: &'static str,
    /// `[FileInfo] Description`.
    pub description: &'static str,
    /// `[DeviceInfo] ProductName` (also 0x1008).
    pub product_name: &'static str,
    /// `[DeviceInfo] ProductNumber` (0x1018:02).
    pub product_number: u32,
    /// The objects.
    pub objects: &'static [Object],
}

/// The valve's EDS.
pub const VALVE: DeviceFile = DeviceFile {
    file_name: "valve.eds",
    description: "servo-can servo valve, CiA 408 (simulated by hil-sim)",
    product_name: valve::DEVICE_NAME,
    product_number: valve::PRODUCT_CODE,
    objects: valve::OBJECTS,
};

/// The position sensor's EDS.
pub const SENSOR: DeviceFile = DeviceFile {
    file_name: "sensor.eds",
    description:
        "servo-can position sensor, CiA 406 absolute linear encoder (simulated by hil-sim)",
    product_name: sensor::DEVICE_NAME,
    product_number: sensor::PRODUCT_CODE,
    objects: sensor::OBJECTS,
};

/// The file's fixed dates: the files change only when a table does.
const DATE: &str = "12-16-2026";
const TIME: &str = "12:00PM";

impl DeviceFile {
    /// The EDS text.
    pub fn render(&self) -> String {
        let mut s = String::new();
        // Writing to a String cannot fail.
        self.write(&mut s).expect("writing to a String");
        s
    }

    fn write(&self, s: &mut String) -> core::fmt::Result {
        writeln!(s, "[FileInfo]")?;
        writeln!(s, "FileName={}", self.file_name)?;
        writeln!(s, "FileVersion=1")?;
        writeln!(s, "FileRevision=0")?;
        writeln!(s, "EDSVersion=4.0")?;
        writeln!(s, "Description={}", self.description)?;
        writeln!(s, "CreationTime={TIME}")?;
        writeln!(s, "CreationDate={DATE}")?;
        writeln!(s, "CreatedBy=firmware-model canopen::eds")?;
        writeln!(s, "ModificationTime={TIME}")?;
        writeln!(s, "ModificationDate={DATE}")?;
        writeln!(s, "ModifiedBy=firmware-model canopen::eds")?;
        writeln!(s)?;
        let count = |lo: u16, hi: u16| {
            self.objects
                .iter()
                .filter(|o| (lo..=hi).contains(&o.index))
                .count()
        };
        writeln!(s, "[DeviceInfo]")?;
        writeln!(s, "VendorName=servo-can")?;
        writeln!(s, "VendorNumber={:#010X}", devices::VENDOR_ID)?;
        writeln!(s, "ProductName={}", self.product_name)?;
        writeln!(s, "ProductNumber={:#010X}", self.product_number)?;
        writeln!(s, "RevisionNumber={:#010X}", devices::REVISION)?;
        writeln!(s, "OrderCode=")?;
        for (rate, supported) in [
            (10, 0),
            (20, 0),
            (50, 0),
            (125, 1),
            (250, 1),
            (500, 1),
            (800, 0),
            (1000, 1),
        ] {
            writeln!(s, "BaudRate_{rate}={supported}")?;
        }
        writeln!(s, "SimpleBootUpMaster=0")?;
        writeln!(s, "SimpleBootUpSlave=1")?;
        writeln!(s, "Granularity=8")?;
        writeln!(s, "DynamicChannelsSupported=0")?;
        writeln!(s, "GroupMessaging=0")?;
        writeln!(s, "NrOfRXPDO={}", count(0x1400, 0x15FF))?;
        writeln!(s, "NrOfTXPDO={}", count(0x1800, 0x19FF))?;
        writeln!(s, "LSS_Supported=0")?;
        writeln!(s)?;
        writeln!(s, "[DummyUsage]")?;
        for i in 1..=7 {
            writeln!(s, "Dummy{i:04}=0")?;
        }
        writeln!(s)?;
        let comments = [
            "Generated from the object table in firmware-model/src/canopen/devices.",
            "Do not edit: UPDATE_EDS=1 cargo test -p firmware-model --test canopen_eds rewrites it.",
        ];
        writeln!(s, "[Comments]")?;
        writeln!(s, "Lines={}", comments.len())?;
        for (i, line) in comments.iter().enumerate() {
            writeln!(s, "Line{}={line}", i + 1)?;
        }
        writeln!(s)?;
        let mandatory = |i: u16| matches!(i, 0x1000 | 0x1001 | 0x1018);
        let manufacturer = |i: u16| (0x2000..=0x5FFF).contains(&i);
        self.object_list(s, "MandatoryObjects", &mandatory)?;
        self.object_list(s, "OptionalObjects", &|i| !mandatory(i) && !manufacturer(i))?;
        self.object_list(s, "ManufacturerObjects", &manufacturer)?;
        for o in self.objects {
            write_object(s, o)?;
        }
        Ok(())
    }

    fn object_list(
        &self,
        s: &mut String,
        section: &str,
        which: &dyn Fn(u16) -> bool,
    ) -> core::fmt::Result {
        writeln!(s, "[{section}]")?;
        let selected: Vec<u16> = self
            .objects
            .iter()
            .map(|o| o.index)
            .filter(|i| which(*i))
            .collect();
        writeln!(s, "SupportedObjects={}", selected.len())?;
        for (n, index) in selected.iter().enumerate() {
            writeln!(s, "{}={index:#06X}", n + 1)?;
        }
        writeln!(s)
    }
}

fn write_object(s: &mut String, o: &Object) -> core::fmt::Result {
    match o.kind {
        ObjectKind::Var => {
            writeln!(s, "[{:04X}]", o.index)?;
            // A VAR has exactly one sub-object (checked by `od::validate`).
            if let Some(sub) = o.subs.first() {
                write_variable(s, o.name, sub)?;
            }
        }
        ObjectKind::Array | ObjectKind::Record => {
            writeln!(s, "[{:04X}]", o.index)?;
            writeln!(s, "ParameterName={}", o.name)?;
            writeln!(s, "ObjectType={:#X}", o.kind.code())?;
            writeln!(s, "SubNumber={}", o.subs.len())?;
            writeln!(s)?;
            for sub in o.subs {
                writeln!(s, "[{:04X}sub{:X}]", o.index, sub.sub)?;
                write_variable(s, sub.name, sub)?;
            }
        }
    }
    Ok(())
}

fn write_variable(s: &mut String, name: &str, sub: &SubObject) -> core::fmt::Result {
    writeln!(s, "ParameterName={name}")?;
    writeln!(s, "ObjectType={:#X}", ObjectKind::Var.code())?;
    writeln!(s, "DataType={:#06X}", sub.data_type().code())?;
    writeln!(s, "AccessType={}", sub.access.eds())?;
    if let Some(low) = sub.low {
        writeln!(s, "LowLimit={}", low)?;
    }
    if let Some(high) = sub.high {
        writeln!(s, "HighLimit={}", high)?;
    }
    if sub.node_relative {
        writeln!(s, "DefaultValue=$NODEID+{}", sub.default)?;
    } else {
        writeln!(s, "DefaultValue={}", sub.default)?;
    }
    writeln!(s, "PDOMapping={}", u8::from(sub.pdo_mappable))?;
    writeln!(s)
}
