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
//! Later sections (pilot stage, plant fidelity, sensors, faults) are
//! optional tables with documented defaults. Unknown keys are rejected so a
//! misspelt key is an error, not a silently ignored default. Parsing the TOML
//! text is the caller's business (firmware-model does no I/O); this module
//! only defines the document and checks it.

use crate::rig::{Rig, RigError};

/// The whole rig file.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct RigFile {
    /// The valve and actuator of Eq. 1 / Eq. 43.
    pub hydraulics: Rig,
}

impl RigFile {
    /// The paper's Fig. 11 rig with every optional section at its default.
    pub const FIG11: RigFile = RigFile {
        hydraulics: Rig::FIG11,
    };

    /// Checks every section.
    pub fn validate(&self) -> Result<(), RigError> {
        self.hydraulics.validate()
    }
}

impl Default for RigFile {
    fn default() -> Self {
        RigFile::FIG11
    }
}
