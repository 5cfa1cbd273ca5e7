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
//! types ([`PilotConfig`], [`PlantConfig`], [`SensorConfig`]). Later
//! sections (faults) will follow the same pattern. Unknown keys are rejected so a
//! misspelt key is an error, not a silently ignored default. Parsing the TOML
//! text is the caller's business (firmware-model does no I/O); this module
//! only defines the document and checks it.

use thiserror::Error;

use crate::plant::{PilotConfig, PlantConfig, PlantConfigError, SensorConfig};
use crate::rig::{Rig, RigError};

/// Why a [`RigFile`] was rejected: the section and the key.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum RigFileError {
    /// The `[hydraulics]` section (a [`Rig`]) is invalid.
    #[error("[hydraulics] {0}")]
    Hydraulics(#[from] RigError),
    /// A plant section (`[pilot]`, `[plant]`, `[sensors]`) is invalid; the
    /// error names the key as `section.key`.
    #[error(transparent)]
    Plant(#[from] PlantConfigError),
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
}

impl RigFile {
    /// The paper's Fig. 11 rig with every optional section at its default.
    pub const FIG11: RigFile = RigFile {
        hydraulics: Rig::FIG11,
        pilot: PilotConfig::DEFAULT,
        plant: PlantConfig::DEFAULT,
        sensors: SensorConfig::DEFAULT,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fig11_is_valid() {
        RigFile::FIG11.validate().unwrap();
        assert_eq!(RigFile::default(), RigFile::FIG11);
    }

    #[test]
    fn errors_name_section_and_key() {
        let mut file = RigFile::FIG11;
        file.hydraulics.load_mass_kg = -1.0;
        let err = file.validate().unwrap_err();
        assert_eq!(
            err,
            RigFileError::Hydraulics(RigError::NotPositive {
                field: "load_mass_kg",
                value: -1.0
            })
        );
        #[cfg(feature = "std")]
        assert!(err
            .to_string()
            .starts_with("[hydraulics] rig field `load_mass_kg`"));

        let mut file = RigFile::FIG11;
        file.pilot.supply_pressure_pa = f64::NAN;
        assert!(matches!(
            file.validate(),
            Err(RigFileError::Plant(PlantConfigError::NotFinite {
                field: "pilot.supply_pressure_pa",
                ..
            }))
        ));
        let mut file = RigFile::FIG11;
        file.plant.piston_stroke_m = 0.0;
        assert!(matches!(
            file.validate(),
            Err(RigFileError::Plant(PlantConfigError::NotPositive {
                field: "plant.piston_stroke_m",
                ..
            }))
        ));
        let mut file = RigFile::FIG11;
        file.sensors.piston.resolution_m = -1e-6;
        assert!(matches!(
            file.validate(),
            Err(RigFileError::Plant(PlantConfigError::Negative {
                field: "sensors.piston.resolution_m",
                ..
            }))
        ));
    }
}
