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
//! types ([`PilotConfig`], [`PlantConfig`], [`SensorConfig`]). The optional
//! `[faults]` section ([`FaultConfig`]) configures the faults `hil-sim`
//! injects between its simulated nodes and the bus; every other tool reads
//! and ignores it, so one rig file serves them all. Unknown keys are
//! rejected so a misspelt key is an error, not a silently ignored default.
//! Parsing the TOML text is the caller's business (firmware-model does no
//! I/O); this module only defines the document and checks it.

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
    /// The `[faults]` section is invalid; the error names the key as
    /// `faults.key`.
    #[error(transparent)]
    Faults(#[from] FaultConfigError),
}

/// Why the `[faults]` section was rejected. Every variant names the key as
/// `faults.key`.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum FaultConfigError {
    /// A field is NaN or infinite.
    #[error("rig file key `{field}` must be a finite number, got {value}")]
    NotFinite {
        /// The key, as `faults.key`.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A time or standard deviation is negative.
    #[error("rig file key `{field}` must be >= 0, got {value}")]
    Negative {
        /// The key, as `faults.key`.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A fraction lies outside 0..=1.
    #[error("rig file key `{field}` must be a fraction in [0, 1], got {value}")]
    NotAFraction {
        /// The key, as `faults.key`.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
}

/// Which simulated nodes fall silent at [`FaultConfig::silent_after_s`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum SilentNodes {
    /// Only the position sensor (`actuator_position`, its heartbeat).
    Sensor,
    /// Only the valve (`valve_status`, `valve_pressures`, its heartbeat and
    /// EMCYs).
    Valve,
    /// Both nodes: as if the simulator (or its cable) died. The default.
    #[default]
    All,
}

/// What the injected CAN error frame reports (the Linux SocketCAN error
/// classes of `linux/can/error.h`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum ErrorFrameKind {
    /// Controller problem: receive and transmit error counters at the
    /// error-passive level (`CAN_ERR_CRTL` + `CAN_ERR_CNT`, counters 128).
    /// The default.
    #[default]
    ErrorPassive,
    /// Bus off (`CAN_ERR_BUSOFF`).
    BusOff,
}

/// The `[faults]` section: faults injected between the simulated nodes and
/// the bus (`hil-sim`'s fault layer). Every key is optional; the defaults
/// inject nothing.
///
/// Times are simulated seconds since the simulator started (equal to wall
/// time with `hil-sim --clock wall`; SYNC count × SYNC period with `--clock
/// sync`), except [`FaultConfig::delay_s`], which is the wall time a frame
/// is held back. "Feedback frames" are the SYNC answers `valve_status`,
/// `actuator_position` and `valve_pressures`.
///
/// ```toml
/// [faults]
/// seed = 1961                      # drop, corruption and noise draws
/// after_s = 0.0                    # start of drop, delay, noise, corruption
/// drop_fraction = 0.0              # of feedback frames, 0..=1
/// delay_s = 0.0                    # feedback frames held back this long
/// position_noise_std_m = 0.0       # extra noise on actuator_position
/// spool_noise_std_m = 0.0          # extra noise on valve_status.spool_position
/// pressure_noise_std_pa = 0.0      # extra noise on valve_pressures
/// corrupt_fraction = 0.0           # feedback frames replaced by malformed ones
/// freeze_position_after_s = 2.0    # position sensor stuck from then on
/// silent_after_s = 5.0             # nodes stop sending anything
/// silent_nodes = "sensor"          # "sensor", "valve" or "all"
/// error_frame_at_s = 1.0           # one CAN error frame
/// error_frame_kind = "bus_off"     # or "error_passive"
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct FaultConfig {
    /// Seed of the fault layer's random draws (drop, corruption, noise);
    /// the same seed and traffic give the same faults. Default 1961.
    pub seed: u64,
    /// When the continuous faults (drop, delay, noise, corruption) start,
    /// simulated s. Default 0 (from the start).
    pub after_s: f64,
    /// Fraction of feedback frames dropped, 0..=1, drawn independently per
    /// frame. Default 0.
    pub drop_fraction: f64,
    /// Wall time each feedback frame is held back before it is sent, s.
    /// Default 0.
    pub delay_s: f64,
    /// Standard deviation of Gaussian noise added to the reported actuator
    /// position (on top of the `[sensors]` noise), m. Default 0.
    pub position_noise_std_m: f64,
    /// Standard deviation of Gaussian noise added to the reported spool
    /// position, m. Default 0.
    pub spool_noise_std_m: f64,
    /// Standard deviation of Gaussian noise added to each reported
    /// pressure, Pa. Default 0.
    pub pressure_noise_std_pa: f64,
    /// Fraction of feedback frames replaced by a malformed one (wrong
    /// length, or a value the codec rejects), 0..=1. Default 0.
    pub corrupt_fraction: f64,
    /// From this simulated time on the position sensor reports the
    /// position it read last before it (a stuck sensor; the frames still
    /// come, with fresh counters). Default: never.
    pub freeze_position_after_s: Option<f64>,
    /// From this simulated time on the [`FaultConfig::silent_nodes`] send
    /// nothing at all, heartbeats included. Default: never.
    pub silent_after_s: Option<f64>,
    /// Which nodes fall silent. Default [`SilentNodes::All`].
    pub silent_nodes: SilentNodes,
    /// Simulated time at which one CAN error frame is sent. Default: never.
    pub error_frame_at_s: Option<f64>,
    /// What the error frame reports. Default [`ErrorFrameKind::ErrorPassive`].
    pub error_frame_kind: ErrorFrameKind,
}

impl FaultConfig {
    /// No faults.
    pub const NONE: FaultConfig = FaultConfig {
        seed: 1961,
        after_s: 0.0,
        drop_fraction: 0.0,
        delay_s: 0.0,
        position_noise_std_m: 0.0,
        spool_noise_std_m: 0.0,
        pressure_noise_std_pa: 0.0,
        corrupt_fraction: 0.0,
        freeze_position_after_s: None,
        silent_after_s: None,
        silent_nodes: SilentNodes::All,
        error_frame_at_s: None,
        error_frame_kind: ErrorFrameKind::ErrorPassive,
    };

    /// Whether any fault is configured.
    pub fn any(&self) -> bool {
        let none = FaultConfig {
            seed: self.seed,
            silent_nodes: self.silent_nodes,
            error_frame_kind: self.error_frame_kind,
            after_s: self.after_s,
            ..FaultConfig::NONE
        };
        *self != none
    }

    /// Checks every field; errors name the key as `faults.<key>`.
    pub fn validate(&self) -> Result<(), FaultConfigError> {
        fn time(field: &'static str, value: f64) -> Result<(), FaultConfigError> {
            if !value.is_finite() {
                Err(FaultConfigError::NotFinite { field, value })
            } else if value < 0.0 {
                Err(FaultConfigError::Negative { field, value })
            } else {
                Ok(())
            }
        }
        fn fraction(field: &'static str, value: f64) -> Result<(), FaultConfigError> {
            if !value.is_finite() {
                Err(FaultConfigError::NotFinite { field, value })
            } else if !(0.0..=1.0).contains(&value) {
                Err(FaultConfigError::NotAFraction { field, value })
            } else {
                Ok(())
            }
        }
        time("faults.after_s", self.after_s)?;
        fraction("faults.drop_fraction", self.drop_fraction)?;
        time("faults.delay_s", self.delay_s)?;
        time("faults.position_noise_std_m", self.position_noise_std_m)?;
        time("faults.spool_noise_std_m", self.spool_noise_std_m)?;
        time("faults.pressure_noise_std_pa", self.pressure_noise_std_pa)?;
        fraction("faults.corrupt_fraction", self.corrupt_fraction)?;
        for (field, value) in [
            (
                "faults.freeze_position_after_s",
                self.freeze_position_after_s,
            ),
            ("faults.silent_after_s", self.silent_after_s),
            ("faults.error_frame_at_s", self.error_frame_at_s),
        ] {
            if let Some(value) = value {
                time(field, value)?;
            }
        }
        Ok(())
    }
}

impl Default for FaultConfig {
    fn default() -> Self {
        FaultConfig::NONE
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
    /// Faults `hil-sim` injects. Optional, default [`FaultConfig::NONE`];
    /// ignored by every other tool.
    #[cfg_attr(feature = "serde", serde(default))]
    pub faults: FaultConfig,
}

impl RigFile {
    /// The paper's Fig. 11 rig with every optional section at its default.
    pub const FIG11: RigFile = RigFile {
        hydraulics: Rig::FIG11,
        pilot: PilotConfig::DEFAULT,
        plant: PlantConfig::DEFAULT,
        sensors: SensorConfig::DEFAULT,
        faults: FaultConfig::NONE,
    };

    /// Checks every section, `[hydraulics]` first; the error names the
    /// section and key.
    pub fn validate(&self) -> Result<(), RigFileError> {
        self.hydraulics.validate()?;
        self.pilot.validate()?;
        self.plant.validate(&self.hydraulics)?;
        self.sensors.validate()?;
        self.faults.validate()?;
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
        let mut file = RigFile::FIG11;
        file.faults.drop_fraction = 1.5;
        assert_eq!(
            file.validate(),
            Err(RigFileError::Faults(FaultConfigError::NotAFraction {
                field: "faults.drop_fraction",
                value: 1.5
            }))
        );
        let mut file = RigFile::FIG11;
        file.faults.silent_after_s = Some(-1.0);
        assert!(matches!(
            file.validate(),
            Err(RigFileError::Faults(FaultConfigError::Negative {
                field: "faults.silent_after_s",
                ..
            }))
        ));
    }

    #[test]
    fn no_faults_by_default() {
        assert!(!FaultConfig::NONE.any());
        let mut faults = FaultConfig::NONE;
        faults.seed = 7;
        faults.after_s = 3.0;
        assert!(!faults.any(), "seed and start time alone inject nothing");
        faults.error_frame_at_s = Some(1.0);
        assert!(faults.any());
    }
}

/// Why rig-file TOML text was rejected (with the `toml` feature).
#[cfg(feature = "toml")]
#[derive(Debug, Error)]
pub enum RigFileTomlError {
    /// Not TOML, an unknown key, or a value of the wrong type; toml's
    /// message names the line, the column and the key.
    #[error("{0}")]
    Syntax(String),
    /// Well-formed, but a value is out of range.
    #[error(transparent)]
    Invalid(#[from] RigFileError),
}

/// The `[hydraulics]` section of the Fig. 11 rig as rig-file TOML: the
/// documented example, and what tests start from.
#[cfg(feature = "toml")]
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

#[cfg(feature = "toml")]
impl RigFile {
    /// Parses and validates rig-file TOML text: what `servod` and `hil-sim`
    /// read with `--rig`.
    pub fn from_toml(text: &str) -> Result<RigFile, RigFileTomlError> {
        let file: RigFile = toml::from_str(text)
            .map_err(|e| RigFileTomlError::Syntax(e.to_string().trim_end().into()))?;
        file.validate()?;
        Ok(file)
    }
}
