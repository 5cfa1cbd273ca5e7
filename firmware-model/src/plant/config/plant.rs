//! The `[plant]` section (with `[plant.compressible]`): which hydraulic
//! model, its integrator step, the piston stroke and the compressible
//! model's parameters.

use super::{non_negative, positive, PlantConfigError};
use crate::rig::Rig;

/// Largest h·|λ| the fixed-step RK4 integrator is allowed to see on the
/// compressible model's fastest mode (RK4 is stable up to ≈ 2.78 on the
/// negative real axis and ≈ 2.83 on the imaginary axis; 2.0 leaves margin).
pub const RK4_STABILITY_LIMIT: f64 = 2.0;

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
