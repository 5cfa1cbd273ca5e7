//! The rig file's plant sections under the `serde` feature: every section
//! and key is optional with the documented default, unknown keys are
//! rejected, and the fidelity is spelled `paper` / `compressible`.
//!
//! firmware-model parses no text, so the test feeds the derived
//! `Deserialize` impls through a minimal self-describing value tree (what a
//! TOML parser would hand them).
#![cfg(feature = "serde")]

use firmware_model::plant::{Fidelity, PilotConfig, PlantConfig, SensorConfig};
use firmware_model::rig_file::RigFile;
use serde::de::value::{Error, MapDeserializer, StrDeserializer};
use serde::de::{Deserialize, Deserializer, IntoDeserializer, Visitor};

#[derive(Debug, Clone)]
enum Value {
    F(f64),
    U(u64),
    S(&'static str),
    Map(Vec<(&'static str, Value)>),
}

impl<'de> IntoDeserializer<'de, Error> for Value {
    type Deserializer = Value;
    fn into_deserializer(self) -> Value {
        self
    }
}

impl<'de> Deserializer<'de> for Value {
    type Error = Error;

    fn deserialize_any<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value, Error> {
        match self {
            Value::F(x) => visitor.visit_f64(x),
            Value::U(x) => visitor.visit_u64(x),
            Value::S(s) => visitor.visit_str(s),
            Value::Map(entries) => visitor.visit_map(MapDeserializer::new(
                entries
                    .into_iter()
                    .map(|(k, v)| (StrDeserializer::<Error>::new(k), v)),
            )),
        }
    }

    fn deserialize_enum<V: Visitor<'de>>(
        self,
        _name: &'static str,
        _variants: &'static [&'static str],
        visitor: V,
    ) -> Result<V::Value, Error> {
        match self {
            Value::S(s) => visitor.visit_enum(s.into_deserializer()),
            other => other.deserialize_any(visitor),
        }
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string
        bytes byte_buf option unit unit_struct newtype_struct seq tuple
        tuple_struct map struct identifier ignored_any
    }
}

fn hydraulics() -> (&'static str, Value) {
    let r = firmware_model::rig::Rig::FIG11;
    (
        "hydraulics",
        Value::Map(vec![
            ("orifice_width_m", Value::F(r.orifice_width_m)),
            ("discharge_coefficient", Value::F(r.discharge_coefficient)),
            ("oil_density_kg_m3", Value::F(r.oil_density_kg_m3)),
            ("piston_area_m2", Value::F(r.piston_area_m2)),
            ("supply_pressure_pa", Value::F(r.supply_pressure_pa)),
            ("friction_n", Value::F(r.friction_n)),
            ("load_mass_kg", Value::F(r.load_mass_kg)),
            ("spool_stroke_m", Value::F(r.spool_stroke_m)),
        ]),
    )
}

#[test]
fn plant_sections_are_optional_with_documented_defaults() {
    let file = RigFile::deserialize(Value::Map(vec![hydraulics()])).unwrap();
    assert_eq!(file, RigFile::FIG11);
    file.validate().unwrap();
}

#[test]
fn partial_sections_keep_the_other_defaults() {
    let file = RigFile::deserialize(Value::Map(vec![
        hydraulics(),
        (
            "pilot",
            Value::Map(vec![("time_constant_s", Value::F(1.0e-3))]),
        ),
        (
            "plant",
            Value::Map(vec![
                ("fidelity", Value::S("compressible")),
                (
                    "compressible",
                    Value::Map(vec![("bulk_modulus_pa", Value::F(1.0e9))]),
                ),
            ]),
        ),
        (
            "sensors",
            Value::Map(vec![
                ("seed", Value::U(5)),
                ("spool", Value::Map(vec![("noise_std_m", Value::F(1.0e-6))])),
            ]),
        ),
    ]))
    .unwrap();
    assert_eq!(
        file.pilot,
        PilotConfig {
            time_constant_s: 1.0e-3,
            ..PilotConfig::DEFAULT
        }
    );
    assert_eq!(file.plant.fidelity, Fidelity::Compressible);
    assert_eq!(file.plant.compressible.bulk_modulus_pa, 1.0e9);
    assert_eq!(
        file.plant.compressible.line_volume_a_m3,
        PlantConfig::DEFAULT.compressible.line_volume_a_m3
    );
    assert_eq!(
        file.plant.internal_step_s,
        PlantConfig::DEFAULT.internal_step_s
    );
    assert_eq!(file.sensors.seed, 5);
    // Keys left out of a channel table are 0; other channels keep theirs.
    assert_eq!(file.sensors.spool.noise_std_m, 1.0e-6);
    assert_eq!(file.sensors.spool.resolution_m, 0.0);
    assert_eq!(file.sensors.piston, SensorConfig::DEFAULT.piston);
    file.validate().unwrap();
}

#[test]
fn unknown_keys_and_fidelities_are_rejected() {
    let misspelt = RigFile::deserialize(Value::Map(vec![
        hydraulics(),
        (
            "pilot",
            Value::Map(vec![("time_constant", Value::F(1.0e-3))]),
        ),
    ]));
    // (serde's in-memory error carries the key's name only when serde is
    // built with `std`; a format crate such as `toml` always names it.)
    assert!(misspelt.is_err());
    let unknown_section = RigFile::deserialize(Value::Map(vec![
        hydraulics(),
        ("pilots", Value::Map(vec![])),
    ]));
    assert!(unknown_section.is_err());
    let bad_fidelity = RigFile::deserialize(Value::Map(vec![
        hydraulics(),
        ("plant", Value::Map(vec![("fidelity", Value::S("exact"))])),
    ]));
    assert!(bad_fidelity.is_err());
    let nested = RigFile::deserialize(Value::Map(vec![
        hydraulics(),
        (
            "plant",
            Value::Map(vec![(
                "compressible",
                Value::Map(vec![("bulk_modulus", Value::F(1.0))]),
            )]),
        ),
    ]));
    assert!(nested.is_err());
}
