//! Configuration of the plant model: the optional `[pilot]`, `[plant]`
//! (with `[plant.compressible]`) and `[sensors]` sections of the rig file.
//!
//! Every field has a documented default, so each section, and each key in
//! it, may be left out of the rig file. With the `serde` feature the types
//! deserialize with `deny_unknown_fields`, so a misspelt key is an error.
//!
//! ```toml
//! [pilot]                                   # torque motor + flapper-nozzle pilot
//! rated_current_a = 0.010
//! time_constant_s = 2.5e-4
//! max_spool_speed_m_s = 1.2
//! reference_pressure_pa = 1.96133e6
//! supply_pressure_pa = 1.96133e6
//!
//! [plant]
//! fidelity = "paper"                        # or "compressible"
//! internal_step_s = 1.0e-5
//! piston_stroke_m = 0.05
//!
//! [plant.compressible]
//! bulk_modulus_pa = 1.4e9
//! line_volume_a_m3 = 5.0e-6
//! line_volume_b_m3 = 5.0e-6
//! leakage_coefficient_m3_s_pa = 1.0e-13
//! laminar_transition_pressure_pa = 1.0e4
//! stiction_excess_n = 0.0
//! stiction_velocity_m_s = 1.0e-5
//! viscous_friction_n_s_m = 0.0
//!
//! [sensors]
//! seed = 1961
//! spool = { resolution_m = 1.0e-7, noise_std_m = 1.0e-7, offset_m = 0.0 }
//! piston = { resolution_m = 1.0e-6, noise_std_m = 0.5e-6, offset_m = 0.0 }
//! supply_pressure = { resolution_pa = 1.0e3, noise_std_pa = 2.0e3, offset_pa = 0.0 }
//! pressure_a = { resolution_pa = 1.0e3, noise_std_pa = 2.0e3, offset_pa = 0.0 }
//! pressure_b = { resolution_pa = 1.0e3, noise_std_pa = 2.0e3, offset_pa = 0.0 }
//! ```

mod pilot;
mod plant;
mod sensors;

pub use pilot::PilotConfig;
pub use plant::{CompressibleConfig, Fidelity, PlantConfig, RK4_STABILITY_LIMIT};
pub(crate) use sensors::Channel;
pub use sensors::{PositionSensorConfig, PressureSensorConfig, SensorConfig};

use thiserror::Error;

use crate::rig::KeyError;

/// Why a plant section of the rig file was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum PlantConfigError {
    /// A value is out of its range; the error names the key as
    /// `section.key` (e.g. `pilot.time_constant_s`).
    #[error(transparent)]
    Key(#[from] KeyError),
    /// The internal step is too long for the explicit integrator on the
    /// compressible model's fastest mode (see [`RK4_STABILITY_LIMIT`]).
    #[error(
        "rig file key `plant.internal_step_s` = {internal_step_s} s is too long for the \
         compressible model: its fastest mode has rate {fastest_rate_per_s} 1/s, so \
         h*rate = {product} > {limit}; shorten the step, raise \
         `plant.compressible.laminar_transition_pressure_pa` or the line volumes"
    )]
    StepTooLong {
        /// The configured internal step, s.
        internal_step_s: f64,
        /// The estimated largest eigenvalue magnitude, 1/s.
        fastest_rate_per_s: f64,
        /// h·rate.
        product: f64,
        /// The allowed maximum, [`RK4_STABILITY_LIMIT`].
        limit: f64,
    },
}

/// Checks that `value` is finite and > 0.
pub(super) fn positive(key: &'static str, value: f64) -> Result<(), PlantConfigError> {
    Ok(KeyError::positive(key, value)?)
}

/// Checks that `value` is finite and ≥ 0.
pub(super) fn non_negative(key: &'static str, value: f64) -> Result<(), PlantConfigError> {
    Ok(KeyError::non_negative(key, value)?)
}

/// Checks that `value` is finite (any sign).
pub(super) fn finite(key: &'static str, value: f64) -> Result<(), PlantConfigError> {
    Ok(KeyError::finite(key, value)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::{KeyError, Rig};

    #[test]
    fn defaults_are_valid_and_stable() {
        let rig = Rig::FIG11;
        PilotConfig::DEFAULT.validate().unwrap();
        PlantConfig::DEFAULT.validate(&rig).unwrap();
        let compressible = PlantConfig {
            fidelity: Fidelity::Compressible,
            ..PlantConfig::DEFAULT
        };
        compressible.validate(&rig).unwrap();
        let product = compressible.compressible.fastest_rate_per_s(&rig) * 1.0e-5;
        assert!(product > 0.5 && product < RK4_STABILITY_LIMIT, "{product}");
        SensorConfig::DEFAULT.validate().unwrap();
    }

    #[test]
    fn errors_name_the_key() {
        let mut pilot = PilotConfig::DEFAULT;
        pilot.time_constant_s = 0.0;
        assert_eq!(
            pilot.validate(),
            Err(PlantConfigError::Key(KeyError::NotPositive {
                key: "pilot.time_constant_s",
                value: 0.0
            }))
        );
        let mut plant = PlantConfig::DEFAULT;
        plant.compressible.leakage_coefficient_m3_s_pa = -1.0;
        assert!(matches!(
            plant.validate(&Rig::FIG11),
            Err(PlantConfigError::Key(KeyError::Negative {
                key: "plant.compressible.leakage_coefficient_m3_s_pa",
                ..
            }))
        ));
        let mut sensors = SensorConfig::DEFAULT;
        sensors.pressure_b.offset_pa = f64::INFINITY;
        assert!(matches!(
            sensors.validate(),
            Err(PlantConfigError::Key(KeyError::NotFinite {
                key: "sensors.pressure_b.offset_pa",
                ..
            }))
        ));
        let plant = PlantConfig {
            fidelity: Fidelity::Compressible,
            internal_step_s: 1.0e-4,
            ..PlantConfig::DEFAULT
        };
        let err = plant.validate(&Rig::FIG11).unwrap_err();
        assert!(matches!(err, PlantConfigError::StepTooLong { .. }));
        // The same step is fine for the paper model, which has no such mode.
        let paper = PlantConfig {
            internal_step_s: 1.0e-4,
            ..PlantConfig::DEFAULT
        };
        paper.validate(&Rig::FIG11).unwrap();
    }
}
