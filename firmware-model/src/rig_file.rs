//! The shared rig file: one TOML document that describes a rig to `servod`,
//! `hil-sim` and the analysis commands alike.
//!
//! ```toml
//! [hydraulics]            # the valve + actuator of Eq. 1, see `Rig`
//! orifice_width_m = 2.0e-3
//! discharge_coefficient = 0.61
//! oil_density_kg_m3 = 870.0
//! piston_area_m2 = 1.374e-4
//! supply_pressure_pa = 1.96133e6
//! friction_n = 58.8399
//! load_mass_kg = 10.0
//! spool_stroke_m = 0.6e-3
//! static_load_n = 0.0     # optional
//! ```
//!
//! The plant model's sections `[pilot]`, `[plant]` (with
//! `[plant.compressible]`) and `[sensors]` are optional tables with
//! documented defaults, listed in full in [`crate::plant`]'s configuration
//! types ([`PilotConfig`], [`PlantConfig`], [`SensorConfig`]); this module
//! gathers them into one document and builds the [`Plant`] from it.
//!
//! The optional `[faults]` section belongs to `hil-sim` (the faults it
//! injects between its simulated nodes and the bus; hil-sim's
//! `fault_config` module reads and checks it). [`RigFile`] accepts it
//! unread ([`ForeignSection`]), so one rig file serves every tool; every
//! other unknown section or key is rejected, so a misspelt key is an
//! error, not a silently ignored default.
//!
//! With the `serde` feature [`RigFile`] derives `Deserialize`; the text
//! itself is parsed by the binaries (`servod` and `hil-sim` each have a
//! `rig_load` module that reads the file with `toml` and calls
//! [`RigFile::validate`]): this crate does no I/O and never allocates.

use thiserror::Error;

use crate::plant::{PilotConfig, Plant, PlantConfig, PlantConfigError, SensorConfig};
use crate::rig::{Rig, RigError};

/// A rig-file value out of its range (every section's range checks,
/// hil-sim's `[faults]` included).
pub use crate::rig::KeyError;

/// Why a [`RigFile`] was rejected: the section and the key.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum RigFileError {
    /// The `[hydraulics]` section (a [`Rig`]) is invalid; the error names
    /// the key as `hydraulics.key`.
    #[error(transparent)]
    Hydraulics(#[from] RigError),
    /// A plant section (`[pilot]`, `[plant]`, `[sensors]`) is invalid; the
    /// error names the key as `section.key`.
    #[error(transparent)]
    Plant(#[from] PlantConfigError),
}

/// A section of the rig file that another tool reads (`[faults]`, read by
/// `hil-sim`): [`RigFile`] accepts any content there and keeps nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ForeignSection;

#[cfg(feature = "serde")]
impl<'de> serde::Deserialize<'de> for ForeignSection {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        serde::de::IgnoredAny::deserialize(deserializer)?;
        Ok(ForeignSection)
    }
}

/// The whole rig file.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct RigFile {
    /// The valve and actuator of Eq. 1 / Eq. 43.
    pub hydraulics: Rig,
    /// The torque motor and pilot stage. Optional, default
    /// [`PilotConfig::DEFAULT`].
    #[cfg_attr(feature = "serde", serde(default))]
    pub pilot: PilotConfig,
    /// Plant fidelity, integrator step, piston stroke and the compressible
    /// model's parameters. Optional, default [`PlantConfig::DEFAULT`].
    #[cfg_attr(feature = "serde", serde(default))]
    pub plant: PlantConfig,
    /// Sensor resolution, noise and offsets. Optional, default
    /// [`SensorConfig::DEFAULT`].
    #[cfg_attr(feature = "serde", serde(default))]
    pub sensors: SensorConfig,
    /// `[faults]`, `hil-sim`'s section: accepted and skipped here.
    #[cfg_attr(feature = "serde", serde(default, skip_serializing))]
    pub faults: ForeignSection,
}

impl RigFile {
    /// The paper's Fig. 11 rig with every optional section at its default.
    pub const FIG11: RigFile = RigFile {
        hydraulics: Rig::FIG11,
        pilot: PilotConfig::DEFAULT,
        plant: PlantConfig::DEFAULT,
        sensors: SensorConfig::DEFAULT,
        faults: ForeignSection,
    };

    /// Checks every section, `[hydraulics]` first; the error names the
    /// section and key.
    pub fn validate(&self) -> Result<(), RigFileError> {
        self.hydraulics.validate()?;
        self.pilot.validate()?;
        self.plant.validate(&self.hydraulics)?;
        self.sensors.validate()?;
        Ok(())
    }
}

impl Default for RigFile {
    fn default() -> Self {
        RigFile::FIG11
    }
}

impl TryFrom<&RigFile> for Plant {
    type Error = RigFileError;

    /// Validates `file` ([`RigFile::validate`]) and builds its plant at
    /// rest ([`Plant::new`]).
    fn try_from(file: &RigFile) -> Result<Plant, RigFileError> {
        file.hydraulics.validate()?;
        Ok(Plant::new(
            &file.hydraulics,
            &file.pilot,
            &file.plant,
            &file.sensors,
        )?)
    }
}

/// The `[hydraulics]` section of the Fig. 11 rig as rig-file TOML: the
/// documented example, and what the binaries' tests start from.
pub const FIG11_TOML: &str = r#"[hydraulics]
orifice_width_m = 2.0e-3
discharge_coefficient = 0.61
oil_density_kg_m3 = 870.0
piston_area_m2 = 1.374e-4
supply_pressure_pa = 1.96133e6
friction_n = 58.8399
load_mass_kg = 10.0
spool_stroke_m = 0.6e-3
"#;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fig11_is_valid() {
        RigFile::FIG11.validate().unwrap();
        assert_eq!(RigFile::default(), RigFile::FIG11);
        Plant::try_from(&RigFile::FIG11).unwrap();
    }

    #[test]
    fn errors_name_section_and_key() {
        let mut file = RigFile::FIG11;
        file.hydraulics.load_mass_kg = -1.0;
        let err = file.validate().unwrap_err();
        assert_eq!(
            err,
            RigFileError::Hydraulics(RigError::Key(KeyError::NotPositive {
                key: "hydraulics.load_mass_kg",
                value: -1.0
            }))
        );
        assert_eq!(Plant::try_from(&file).unwrap_err(), err);
        #[cfg(feature = "std")]
        {
            use std::error::Error as _;
            assert_eq!(
                err.to_string(),
                "rig file key `hydraulics.load_mass_kg` must be > 0, got -1"
            );
            assert!(err.source().is_none(), "the message is not repeated");
        }

        let mut file = RigFile::FIG11;
        file.pilot.supply_pressure_pa = f64::NAN;
        assert!(matches!(
            file.validate(),
            Err(RigFileError::Plant(PlantConfigError::Key(
                KeyError::NotFinite {
                    key: "pilot.supply_pressure_pa",
                    ..
                }
            )))
        ));
        let mut file = RigFile::FIG11;
        file.plant.piston_stroke_m = 0.0;
        assert!(matches!(
            file.validate(),
            Err(RigFileError::Plant(PlantConfigError::Key(
                KeyError::NotPositive {
                    key: "plant.piston_stroke_m",
                    ..
                }
            )))
        ));
        let mut file = RigFile::FIG11;
        file.sensors.piston.resolution_m = -1e-6;
        assert!(matches!(
            file.validate(),
            Err(RigFileError::Plant(PlantConfigError::Key(
                KeyError::Negative {
                    key: "sensors.piston.resolution_m",
                    ..
                }
            )))
        ));
        assert!(matches!(
            Plant::try_from(&file),
            Err(RigFileError::Plant(PlantConfigError::Key(
                KeyError::Negative { .. }
            )))
        ));
    }
}
