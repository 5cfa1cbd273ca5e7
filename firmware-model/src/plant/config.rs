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

use thiserror::Error;

use crate::rig::{Rig, STANDARD_GRAVITY_M_S2};

/// The Fig. 11 supply pressure, 20 kgf/cm², in Pa (the same figure as
/// [`Rig::FIG11`]`.supply_pressure_pa`).
const FIG11_SUPPLY_PA: f64 = 20.0 * STANDARD_GRAVITY_M_S2 / 1.0e-4;

/// Largest h·|λ| the fixed-step RK4 integrator is allowed to see on the
/// compressible model's fastest mode (RK4 is stable up to ≈ 2.78 on the
/// negative real axis and ≈ 2.83 on the imaginary axis; 2.0 leaves margin).
pub const RK4_STABILITY_LIMIT: f64 = 2.0;

/// Why a plant section of the rig file was rejected. Every variant names
/// the offending key as `section.key` (e.g. `pilot.time_constant_s`).
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum PlantConfigError {
    /// A field is NaN or infinite.
    #[error("rig file key `{field}` must be a finite number, got {value}")]
    NotFinite {
        /// The key, as `section.key`.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A field that must be strictly positive is not.
    #[error("rig file key `{field}` must be > 0, got {value}")]
    NotPositive {
        /// The key, as `section.key`.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A field that must be ≥ 0 is negative.
    #[error("rig file key `{field}` must be >= 0, got {value}")]
    Negative {
        /// The key, as `section.key`.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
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
fn positive(field: &'static str, value: f64) -> Result<(), PlantConfigError> {
    if !value.is_finite() {
        return Err(PlantConfigError::NotFinite { field, value });
    }
    if value <= 0.0 {
        return Err(PlantConfigError::NotPositive { field, value });
    }
    Ok(())
}

/// Checks that `value` is finite and ≥ 0.
fn non_negative(field: &'static str, value: f64) -> Result<(), PlantConfigError> {
    if !value.is_finite() {
        return Err(PlantConfigError::NotFinite { field, value });
    }
    if value < 0.0 {
        return Err(PlantConfigError::Negative { field, value });
    }
    Ok(())
}

/// Checks that `value` is finite (any sign).
fn finite(field: &'static str, value: f64) -> Result<(), PlantConfigError> {
    if !value.is_finite() {
        return Err(PlantConfigError::NotFinite { field, value });
    }
    Ok(())
}

/// The first stage of the two-stage valve of Fig. 11: torque motor and
/// flapper-nozzle pilot moving the main spool (Sec. 6).
///
/// Model (see [`crate::plant::PilotStage`]): the current i commands the
/// spool position `y_cmd = (spool_stroke_m / rated_current_a) · i`; the spool
/// follows with a first-order lag `time_constant_s` whose speed is limited
/// to `v_max = max_spool_speed_m_s · √(supply_pressure_pa /
/// reference_pressure_pa)`; stoppers hold it within ± `Rig::spool_stroke_m`.
/// A rectangular current pulse of at least `1 + v_max·T/stroke` times the
/// rated current therefore moves the spool as the trapezoid of Figs. 3, 4
/// and 6, whose sides have slope ± v_max.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct PilotConfig {
    /// Torque-motor current that commands the full spool stroke, A.
    /// Default 10 mA, a common rating for two-stage servo valves. The gain
    /// is `spool_stroke_m / rated_current_a` (6e-2 m/A for Fig. 11).
    pub rated_current_a: f64,
    /// Time constant of the spool's small-signal first-order response, s.
    /// Default 0.25 ms (corner at 640 Hz): well above the paper's highest
    /// test frequency (mΩ = 20 is ≈ 210 Hz for the default rig), and short
    /// enough that a pulse of twice the rated current is slew-limited up to
    /// the stopper, as in the experiment of Sec. 6.
    pub time_constant_s: f64,
    /// Largest spool speed at `reference_pressure_pa`, m/s. Default 1.2 m/s:
    /// the spool crosses the 0.6 mm stroke (centre to stopper) in 0.5 ms.
    pub max_spool_speed_m_s: f64,
    /// Pilot supply pressure at which `max_spool_speed_m_s` holds, Pa.
    /// Default 20 kgf/cm² = 1.96133e6 Pa, the Fig. 11 supply.
    pub reference_pressure_pa: f64,
    /// Supply pressure to the flapper-nozzle, Pa. The slew limit scales as
    /// its square root (the nozzle flow that moves the spool is an orifice
    /// flow), which is how Sec. 6 shapes the trapezoid's sides. Default
    /// 1.96133e6 Pa, equal to the reference.
    pub supply_pressure_pa: f64,
}

impl PilotConfig {
    /// The defaults documented on each field.
    pub const DEFAULT: PilotConfig = PilotConfig {
        rated_current_a: 0.010,
        time_constant_s: 2.5e-4,
        max_spool_speed_m_s: 1.2,
        reference_pressure_pa: FIG11_SUPPLY_PA,
        supply_pressure_pa: FIG11_SUPPLY_PA,
    };

    /// The slew limit v_max = max_spool_speed_m_s · √(p_pilot / p_ref), m/s.
    pub fn slew_limit_m_s(&self) -> f64 {
        self.max_spool_speed_m_s * libm::sqrt(self.supply_pressure_pa / self.reference_pressure_pa)
    }

    /// Checks every field; errors name the key as `pilot.<key>`.
    pub fn validate(&self) -> Result<(), PlantConfigError> {
        positive("pilot.rated_current_a", self.rated_current_a)?;
        positive("pilot.time_constant_s", self.time_constant_s)?;
        positive("pilot.max_spool_speed_m_s", self.max_spool_speed_m_s)?;
        positive("pilot.reference_pressure_pa", self.reference_pressure_pa)?;
        positive("pilot.supply_pressure_pa", self.supply_pressure_pa)?;
        Ok(())
    }
}

impl Default for PilotConfig {
    fn default() -> Self {
        PilotConfig::DEFAULT
    }
}

/// Which hydraulic model the plant integrates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum Fidelity {
    /// Incompressible oil, exactly Eq. 1 / Eq. 43: the piston velocity is the
    /// only hydraulic state, friction is the constant F_l folded into
    /// p_s − F_l/A_a. Reproduces the paper's exact solutions. The default.
    #[default]
    Paper,
    /// Chamber pressures as states (bulk modulus, line volumes), four-edge
    /// orifice flows, cross-piston leakage, cavitation floor, Coulomb +
    /// stiction + viscous friction, static load.
    Compressible,
}

/// Parameters used only by [`Fidelity::Compressible`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct CompressibleConfig {
    /// Effective bulk modulus β of the oil, Pa. Default 1.4e9 Pa, a mineral
    /// oil with little entrained air (handbook values 1.2–1.8 GPa).
    pub bulk_modulus_pa: f64,
    /// Oil volume on side A when the piston is at its A-side end stop (line
    /// from the valve plus the chamber's dead volume), m³. Side A's volume
    /// is this plus A_a·(x + piston_stroke_m). Default 5e-6 m³ (5 cm³,
    /// e.g. 1 m of 2.5 mm bore line).
    pub line_volume_a_m3: f64,
    /// Oil volume on side B at its end stop, m³; side B's volume is this
    /// plus A_a·(piston_stroke_m − x). Default 5e-6 m³.
    pub line_volume_b_m3: f64,
    /// Laminar leakage across the piston seal, flow per pressure
    /// difference, m³/(s·Pa). Default 1e-13 (0.1 cm³/s at 1 MPa): a
    /// well-sealed cylinder.
    pub leakage_coefficient_m3_s_pa: f64,
    /// Below this pressure drop an orifice's √Δp law is replaced by a cubic
    /// with the same value and slope at the transition (laminar flow at tiny
    /// Δp), Pa. It bounds the orifice's stiffness so the fixed-step
    /// integrator stays stable. Default 1e4 Pa (0.5 % of p_s); the exact
    /// turbulent law holds above it.
    pub laminar_transition_pressure_pa: f64,
    /// Break-away force in excess of the Coulomb friction `Rig::friction_n`,
    /// N: a stuck piston starts to move only when the net force exceeds
    /// `friction_n + stiction_excess_n`. Default 0 (the paper gives one
    /// friction figure, F_l = 6 kgf).
    pub stiction_excess_n: f64,
    /// Speed below which the piston is taken as stuck when the net force is
    /// within the break-away force, m/s. Default 1e-5 m/s (0.005 % of the
    /// default rig's Eq. 50 top speed).
    pub stiction_velocity_m_s: f64,
    /// Viscous friction coefficient, N·s/m. Default 0 (the paper's rig
    /// friction is pure Coulomb), so both fidelities share one friction
    /// law by default.
    pub viscous_friction_n_s_m: f64,
}

impl CompressibleConfig {
    /// The defaults documented on each field.
    pub const DEFAULT: CompressibleConfig = CompressibleConfig {
        bulk_modulus_pa: 1.4e9,
        line_volume_a_m3: 5.0e-6,
        line_volume_b_m3: 5.0e-6,
        leakage_coefficient_m3_s_pa: 1.0e-13,
        laminar_transition_pressure_pa: 1.0e4,
        stiction_excess_n: 0.0,
        stiction_velocity_m_s: 1.0e-5,
        viscous_friction_n_s_m: 0.0,
    };

    /// Checks every field; errors name the key as
    /// `plant.compressible.<key>`.
    pub fn validate(&self) -> Result<(), PlantConfigError> {
        positive("plant.compressible.bulk_modulus_pa", self.bulk_modulus_pa)?;
        positive("plant.compressible.line_volume_a_m3", self.line_volume_a_m3)?;
        positive("plant.compressible.line_volume_b_m3", self.line_volume_b_m3)?;
        non_negative(
            "plant.compressible.leakage_coefficient_m3_s_pa",
            self.leakage_coefficient_m3_s_pa,
        )?;
        positive(
            "plant.compressible.laminar_transition_pressure_pa",
            self.laminar_transition_pressure_pa,
        )?;
        non_negative(
            "plant.compressible.stiction_excess_n",
            self.stiction_excess_n,
        )?;
        non_negative(
            "plant.compressible.stiction_velocity_m_s",
            self.stiction_velocity_m_s,
        )?;
        non_negative(
            "plant.compressible.viscous_friction_n_s_m",
            self.viscous_friction_n_s_m,
        )?;
        Ok(())
    }

    /// Upper bound of the fastest decay/oscillation rate of the compressible
    /// model for `rig`, 1/s: the larger of the orifice pressure mode
    /// β/V·(1.25 K_q y_m/√Δp_tr + 2 C_l) and the hydraulic-spring frequency
    /// √(β A_a² (1/V_a + 1/V_b) / M_l), both at the smallest volumes.
    pub fn fastest_rate_per_s(&self, rig: &Rig) -> f64 {
        let v_min = self.line_volume_a_m3.min(self.line_volume_b_m3);
        let orifice_slope = 1.25 * rig.orifice_coefficient() * rig.spool_stroke_m
            / libm::sqrt(self.laminar_transition_pressure_pa);
        let pressure_rate =
            self.bulk_modulus_pa / v_min * (orifice_slope + 2.0 * self.leakage_coefficient_m3_s_pa);
        let area = rig.piston_area_m2;
        let spring_n_m = self.bulk_modulus_pa
            * area
            * area
            * (1.0 / self.line_volume_a_m3 + 1.0 / self.line_volume_b_m3);
        let spring_rate = libm::sqrt(spring_n_m / rig.load_mass_kg);
        let viscous_rate = self.viscous_friction_n_s_m / rig.load_mass_kg;
        pressure_rate.max(spring_rate).max(viscous_rate)
    }
}

impl Default for CompressibleConfig {
    fn default() -> Self {
        CompressibleConfig::DEFAULT
    }
}

/// The `[plant]` section: fidelity, integrator step, actuator stroke.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct PlantConfig {
    /// Which hydraulic model to integrate. Default [`Fidelity::Paper`], the
    /// model the analysis in this crate is built on.
    pub fidelity: Fidelity,
    /// The fixed internal integration step, s: every call to
    /// [`crate::plant::Plant::step`] is cut into equal sub-steps no longer
    /// than this. Default 10 µs: 1/500 of the default rig's shortest
    /// mechanical time constant, and within the RK4 stability limit of the
    /// default compressible model (h·rate ≈ 1.2).
    pub internal_step_s: f64,
    /// Piston end stops at ± this displacement from centre, m. Default
    /// 50 mm (a 100 mm stroke cylinder). Beyond the paper, which has no end
    /// stops; they apply to both fidelities (inelastic: the piston stops).
    pub piston_stroke_m: f64,
    /// Parameters of [`Fidelity::Compressible`]; validated and kept even
    /// when the fidelity is [`Fidelity::Paper`].
    pub compressible: CompressibleConfig,
}

impl PlantConfig {
    /// The defaults documented on each field.
    pub const DEFAULT: PlantConfig = PlantConfig {
        fidelity: Fidelity::Paper,
        internal_step_s: 1.0e-5,
        piston_stroke_m: 0.05,
        compressible: CompressibleConfig::DEFAULT,
    };

    /// Checks every field against `rig` (which must already be valid);
    /// errors name the key as `plant.<key>`. For
    /// [`Fidelity::Compressible`] the step must also satisfy
    /// h · [`CompressibleConfig::fastest_rate_per_s`] ≤
    /// [`RK4_STABILITY_LIMIT`].
    pub fn validate(&self, rig: &Rig) -> Result<(), PlantConfigError> {
        positive("plant.internal_step_s", self.internal_step_s)?;
        positive("plant.piston_stroke_m", self.piston_stroke_m)?;
        self.compressible.validate()?;
        if self.fidelity == Fidelity::Compressible {
            let rate = self.compressible.fastest_rate_per_s(rig);
            let product = rate * self.internal_step_s;
            if product > RK4_STABILITY_LIMIT {
                return Err(PlantConfigError::StepTooLong {
                    internal_step_s: self.internal_step_s,
                    fastest_rate_per_s: rate,
                    product,
                    limit: RK4_STABILITY_LIMIT,
                });
            }
        }
        Ok(())
    }
}

impl Default for PlantConfig {
    fn default() -> Self {
        PlantConfig::DEFAULT
    }
}

/// One position sensor: `reading = quantize(true + offset + noise)`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct PositionSensorConfig {
    /// Quantization step, m; the reading is rounded to the nearest multiple.
    /// 0 disables quantization. Default 0 (set per channel on
    /// [`SensorConfig::DEFAULT`]).
    pub resolution_m: f64,
    /// Standard deviation of the additive white Gaussian noise, m.
    /// Default 0.
    pub noise_std_m: f64,
    /// Constant offset added to the true value, m. Default 0.
    pub offset_m: f64,
}

impl PositionSensorConfig {
    /// A perfect sensor: no quantization, noise or offset.
    pub const IDEAL: PositionSensorConfig = PositionSensorConfig {
        resolution_m: 0.0,
        noise_std_m: 0.0,
        offset_m: 0.0,
    };

    fn validate(
        &self,
        resolution: &'static str,
        noise: &'static str,
        offset: &'static str,
    ) -> Result<(), PlantConfigError> {
        non_negative(resolution, self.resolution_m)?;
        non_negative(noise, self.noise_std_m)?;
        finite(offset, self.offset_m)
    }
}

impl Default for PositionSensorConfig {
    fn default() -> Self {
        PositionSensorConfig::IDEAL
    }
}

/// One pressure sensor: `reading = quantize(true + offset + noise)`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct PressureSensorConfig {
    /// Quantization step, Pa; 0 disables quantization. Default 0 (set per
    /// channel on [`SensorConfig::DEFAULT`]).
    pub resolution_pa: f64,
    /// Standard deviation of the additive white Gaussian noise, Pa.
    /// Default 0.
    pub noise_std_pa: f64,
    /// Constant offset added to the true value, Pa. Default 0.
    pub offset_pa: f64,
}

impl PressureSensorConfig {
    /// A perfect sensor: no quantization, noise or offset.
    pub const IDEAL: PressureSensorConfig = PressureSensorConfig {
        resolution_pa: 0.0,
        noise_std_pa: 0.0,
        offset_pa: 0.0,
    };

    /// The default transducer: 1 kPa steps (a 14-bit reading of a 16 MPa
    /// range) and 2 kPa rms noise (≈ 0.01 % FS), no offset.
    pub const TRANSDUCER: PressureSensorConfig = PressureSensorConfig {
        resolution_pa: 1.0e3,
        noise_std_pa: 2.0e3,
        offset_pa: 0.0,
    };

    fn validate(
        &self,
        resolution: &'static str,
        noise: &'static str,
        offset: &'static str,
    ) -> Result<(), PlantConfigError> {
        non_negative(resolution, self.resolution_pa)?;
        non_negative(noise, self.noise_std_pa)?;
        finite(offset, self.offset_pa)
    }
}

impl Default for PressureSensorConfig {
    fn default() -> Self {
        PressureSensorConfig::IDEAL
    }
}

/// The `[sensors]` section: what the plant reports as measurements.
///
/// An omitted channel table gets the channel's default below; an omitted
/// key inside a channel table is 0 (see [`PositionSensorConfig`],
/// [`PressureSensorConfig`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct SensorConfig {
    /// Seed of the noise generator (xoshiro256** seeded through splitmix64);
    /// the same seed and inputs give the same readings. Default 1961.
    pub seed: u64,
    /// Spool position (the strain-gauge beam of Sec. 6; today an LVDT).
    /// Default 0.1 µm resolution, 0.1 µm rms noise, no offset.
    pub spool: PositionSensorConfig,
    /// Piston position. Default 1 µm resolution (a magnetostrictive or
    /// glass-scale transducer), 0.5 µm rms noise, no offset.
    pub piston: PositionSensorConfig,
    /// Supply pressure. Default [`PressureSensorConfig::TRANSDUCER`].
    pub supply_pressure: PressureSensorConfig,
    /// Chamber A pressure. Default [`PressureSensorConfig::TRANSDUCER`].
    pub pressure_a: PressureSensorConfig,
    /// Chamber B pressure. Default [`PressureSensorConfig::TRANSDUCER`].
    pub pressure_b: PressureSensorConfig,
}

impl SensorConfig {
    /// The defaults documented on each field.
    pub const DEFAULT: SensorConfig = SensorConfig {
        seed: 1961,
        spool: PositionSensorConfig {
            resolution_m: 1.0e-7,
            noise_std_m: 1.0e-7,
            offset_m: 0.0,
        },
        piston: PositionSensorConfig {
            resolution_m: 1.0e-6,
            noise_std_m: 0.5e-6,
            offset_m: 0.0,
        },
        supply_pressure: PressureSensorConfig::TRANSDUCER,
        pressure_a: PressureSensorConfig::TRANSDUCER,
        pressure_b: PressureSensorConfig::TRANSDUCER,
    };

    /// Perfect sensors (readings equal the true state), seed 1961.
    pub const IDEAL: SensorConfig = SensorConfig {
        seed: 1961,
        spool: PositionSensorConfig::IDEAL,
        piston: PositionSensorConfig::IDEAL,
        supply_pressure: PressureSensorConfig::IDEAL,
        pressure_a: PressureSensorConfig::IDEAL,
        pressure_b: PressureSensorConfig::IDEAL,
    };

    /// Checks every channel; errors name the key as
    /// `sensors.<channel>.<key>`.
    pub fn validate(&self) -> Result<(), PlantConfigError> {
        self.spool.validate(
            "sensors.spool.resolution_m",
            "sensors.spool.noise_std_m",
            "sensors.spool.offset_m",
        )?;
        self.piston.validate(
            "sensors.piston.resolution_m",
            "sensors.piston.noise_std_m",
            "sensors.piston.offset_m",
        )?;
        self.supply_pressure.validate(
            "sensors.supply_pressure.resolution_pa",
            "sensors.supply_pressure.noise_std_pa",
            "sensors.supply_pressure.offset_pa",
        )?;
        self.pressure_a.validate(
            "sensors.pressure_a.resolution_pa",
            "sensors.pressure_a.noise_std_pa",
            "sensors.pressure_a.offset_pa",
        )?;
        self.pressure_b.validate(
            "sensors.pressure_b.resolution_pa",
            "sensors.pressure_b.noise_std_pa",
            "sensors.pressure_b.offset_pa",
        )
    }
}

impl Default for SensorConfig {
    fn default() -> Self {
        SensorConfig::DEFAULT
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        assert!((FIG11_SUPPLY_PA - rig.supply_pressure_pa).abs() < 1e-9);
        assert!((PilotConfig::DEFAULT.slew_limit_m_s() - 1.2).abs() < 1e-12);
    }

    #[test]
    fn errors_name_the_key() {
        let mut pilot = PilotConfig::DEFAULT;
        pilot.time_constant_s = 0.0;
        assert_eq!(
            pilot.validate(),
            Err(PlantConfigError::NotPositive {
                field: "pilot.time_constant_s",
                value: 0.0
            })
        );
        let mut plant = PlantConfig::DEFAULT;
        plant.compressible.leakage_coefficient_m3_s_pa = -1.0;
        assert!(matches!(
            plant.validate(&Rig::FIG11),
            Err(PlantConfigError::Negative {
                field: "plant.compressible.leakage_coefficient_m3_s_pa",
                ..
            })
        ));
        let mut sensors = SensorConfig::DEFAULT;
        sensors.pressure_b.offset_pa = f64::INFINITY;
        assert!(matches!(
            sensors.validate(),
            Err(PlantConfigError::NotFinite {
                field: "sensors.pressure_b.offset_pa",
                ..
            })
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
