//! Rig parameters in SI units: the one description of a valve + actuator
//! that `servod`, `hil-sim` and the analysis commands share.
//!
//! The built-in default, [`Rig::FIG11`], is the experimental apparatus of the
//! paper's Fig. 11 (Sec. 6). The paper gives b, A_a, p_s, F_l and y_m in
//! technical units (kgf, cm); they are converted exactly with standard
//! gravity g₀ = 9.80665 m/s². The paper does not give C_q, ρ or M_l; the
//! values chosen here are documented on [`Rig::FIG11`].

use thiserror::Error;

mod key_error;

pub use key_error::KeyError;

/// Standard gravity, used to convert the paper's kgf figures (m/s²).
pub const STANDARD_GRAVITY_M_S2: f64 = 9.80665;

/// A valve-controlled hydraulic actuator: a zero-lapped 4-way spool valve
/// driving a piston that carries a mass with Coulomb friction (Eq. 1), with an
/// optional static load force (Eq. 43).
///
/// Construct it with [`Rig::new`] (or deserialize it and call
/// [`Rig::validate`]); every method assumes the invariants that
/// [`Rig::validate`] checks.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Rig {
    /// Width b of each control orifice (the spool's port width), m.
    pub orifice_width_m: f64,
    /// Discharge coefficient C_q of a control orifice, dimensionless.
    pub discharge_coefficient: f64,
    /// Oil density ρ, kg/m³.
    pub oil_density_kg_m3: f64,
    /// Effective piston area A_a, m².
    pub piston_area_m2: f64,
    /// Supply pressure p_s (return at 0 Pa gauge), Pa.
    pub supply_pressure_pa: f64,
    /// Coulomb friction F_l of the actuator, N.
    pub friction_n: f64,
    /// Load mass M_l moved by the piston, kg.
    pub load_mass_kg: f64,
    /// Spool stroke: the stoppers sit at ± this displacement, m. In the
    /// paper's experiment this is the trapezoid height y_m.
    pub spool_stroke_m: f64,
    /// Static load force P_l opposing positive piston motion (Eq. 43), N.
    #[cfg_attr(feature = "serde", serde(default))]
    pub static_load_n: f64,
}

/// Why a [`Rig`] was rejected. Each variant names the offending field as
/// the rig file writes it, `hydraulics.<field>`.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum RigError {
    /// A field is not finite, or out of its sign range.
    #[error(transparent)]
    Key(#[from] KeyError),
    /// The discharge coefficient of a real orifice lies in (0, 1].
    #[error("rig file key `hydraulics.discharge_coefficient` must be in (0, 1], got {value}")]
    DischargeCoefficientAboveOne {
        /// The rejected value.
        value: f64,
    },
    /// p_s ≤ F_l/A_a: the supply cannot overcome friction, and Eq. 2's
    /// √(p_s − F_l/A_a) does not exist.
    #[error(
        "rig file key `hydraulics.supply_pressure_pa` = {supply_pressure_pa} Pa does not exceed \
         the friction pressure `hydraulics.friction_n` / `hydraulics.piston_area_m2` = \
         {friction_pressure_pa} Pa: the piston can never move"
    )]
    SupplyBelowFriction {
        /// p_s, Pa.
        supply_pressure_pa: f64,
        /// F_l / A_a, Pa.
        friction_pressure_pa: f64,
    },
    /// λ ≥ 1 (Eq. 45): the static load stalls the piston for y > 0.
    #[error(
        "rig file key `hydraulics.static_load_n` = {static_load_n} N gives load ratio \
         lambda = {load_ratio} >= 1 (Eq. 45): the supply cannot push the load"
    )]
    StaticLoadStalls {
        /// P_l, N.
        static_load_n: f64,
        /// λ of Eq. 45.
        load_ratio: f64,
    },
}

impl Rig {
    /// The experimental apparatus of the paper's Fig. 11 (Sec. 6).
    ///
    /// | quantity | paper | SI |
    /// |---|---|---|
    /// | b | 2 mm | 2.0e-3 m |
    /// | A_a | 1.374 cm² | 1.374e-4 m² |
    /// | p_s | 20 kgf/cm² | 1.961 33e6 Pa |
    /// | F_l | 6 kgf | 58.839 9 N |
    /// | y_m | 0.6 mm | 6.0e-4 m |
    ///
    /// Chosen here, not given by the paper:
    /// - C_q = 0.61, the textbook value for a sharp-edged turbulent orifice;
    /// - ρ = 870 kg/m³, a mineral hydraulic oil (ISO VG 32) near 40 °C;
    /// - M_l = 10 kg. With this mass the paper's experimental range
    ///   mΩ = 0.1 … 20 (Sec. 6) corresponds to a full-stroke sinusoidal spool
    ///   motion of about 1 Hz … 200 Hz, within what the two-stage valve can
    ///   follow.
    pub const FIG11: Rig = Rig {
        orifice_width_m: 2.0e-3,
        discharge_coefficient: 0.61,
        oil_density_kg_m3: 870.0,
        piston_area_m2: 1.374e-4,
        supply_pressure_pa: 20.0 * STANDARD_GRAVITY_M_S2 / 1.0e-4,
        friction_n: 6.0 * STANDARD_GRAVITY_M_S2,
        load_mass_kg: 10.0,
        spool_stroke_m: 0.6e-3,
        static_load_n: 0.0,
    };

    /// Validates `self` and returns it, or the first field that is wrong.
    pub fn new(rig: Rig) -> Result<Rig, RigError> {
        rig.validate()?;
        Ok(rig)
    }

    /// Checks every invariant the analysis relies on.
    pub fn validate(&self) -> Result<(), RigError> {
        let positive = [
            ("hydraulics.orifice_width_m", self.orifice_width_m),
            (
                "hydraulics.discharge_coefficient",
                self.discharge_coefficient,
            ),
            ("hydraulics.oil_density_kg_m3", self.oil_density_kg_m3),
            ("hydraulics.piston_area_m2", self.piston_area_m2),
            ("hydraulics.supply_pressure_pa", self.supply_pressure_pa),
            ("hydraulics.load_mass_kg", self.load_mass_kg),
            ("hydraulics.spool_stroke_m", self.spool_stroke_m),
        ];
        let non_negative = [
            ("hydraulics.friction_n", self.friction_n),
            ("hydraulics.static_load_n", self.static_load_n),
        ];
        // Every field's finiteness first, then the signs.
        for (key, value) in positive.iter().chain(non_negative.iter()) {
            KeyError::finite(key, *value)?;
        }
        for (key, value) in positive {
            KeyError::positive(key, value)?;
        }
        for (key, value) in non_negative {
            KeyError::non_negative(key, value)?;
        }
        if self.discharge_coefficient > 1.0 {
            return Err(RigError::DischargeCoefficientAboveOne {
                value: self.discharge_coefficient,
            });
        }
        let friction_pressure_pa = self.friction_n / self.piston_area_m2;
        if self.supply_pressure_pa <= friction_pressure_pa {
            return Err(RigError::SupplyBelowFriction {
                supply_pressure_pa: self.supply_pressure_pa,
                friction_pressure_pa,
            });
        }
        let load_ratio = self.load_ratio();
        if load_ratio >= 1.0 {
            return Err(RigError::StaticLoadStalls {
                static_load_n: self.static_load_n,
                load_ratio,
            });
        }
        Ok(())
    }

    /// K_q = C_q b √(2/ρ), the orifice coefficient (Eq. 54 solved for K_q),
    /// m²/√Pa·s⁻¹ (flow = K_q · y · √Δp).
    pub fn orifice_coefficient(&self) -> f64 {
        self.discharge_coefficient * self.orifice_width_m * libm::sqrt(2.0 / self.oil_density_kg_m3)
    }

    /// p_s − F_l/A_a, the pressure left to accelerate the load (Eq. 1), Pa.
    pub fn effective_pressure_pa(&self) -> f64 {
        self.supply_pressure_pa - self.friction_n / self.piston_area_m2
    }

    /// λ = (P_l/A_a) / (p_s − F_l/A_a) (Eq. 45).
    pub fn load_ratio(&self) -> f64 {
        (self.static_load_n / self.piston_area_m2) / self.effective_pressure_pa()
    }

    /// The time scale of Eq. 2: τ = t · K_q √(p_s − F_l/A_a) / A_a, in 1/s.
    pub fn tau_per_second(&self) -> f64 {
        self.orifice_coefficient() * libm::sqrt(self.effective_pressure_pa()) / self.piston_area_m2
    }

    /// Piston speed at full stroke with no mass and no static load (Eq. 50), m/s.
    pub fn max_piston_speed_m_s(&self) -> f64 {
        self.tau_per_second() * self.spool_stroke_m / core::f64::consts::SQRT_2
    }
}

impl Default for Rig {
    fn default() -> Self {
        Rig::FIG11
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fig11_is_valid_and_converts_kgf() {
        let rig = Rig::new(Rig::FIG11).unwrap();
        assert!((rig.supply_pressure_pa - 1.961_33e6).abs() < 1.0);
        assert!((rig.friction_n - 58.839_9).abs() < 1e-3);
        // F_l/A_a = 4.282e5 Pa, so 78 % of p_s is left for the load.
        assert!((rig.effective_pressure_pa() - 1.533_09e6).abs() < 10.0);
    }

    #[test]
    fn each_invalid_field_is_named() {
        let mut rig = Rig::FIG11;
        rig.piston_area_m2 = 0.0;
        assert_eq!(
            rig.validate(),
            Err(RigError::Key(KeyError::NotPositive {
                key: "hydraulics.piston_area_m2",
                value: 0.0
            }))
        );
        let mut rig = Rig::FIG11;
        rig.friction_n = f64::NAN;
        assert!(matches!(
            rig.validate(),
            Err(RigError::Key(KeyError::NotFinite {
                key: "hydraulics.friction_n",
                ..
            }))
        ));
        let mut rig = Rig::FIG11;
        rig.friction_n = 300.0;
        assert!(matches!(
            rig.validate(),
            Err(RigError::SupplyBelowFriction { .. })
        ));
        let mut rig = Rig::FIG11;
        rig.static_load_n = 1000.0;
        assert!(matches!(
            rig.validate(),
            Err(RigError::StaticLoadStalls { .. })
        ));
        let mut rig = Rig::FIG11;
        rig.discharge_coefficient = 1.5;
        assert!(matches!(
            rig.validate(),
            Err(RigError::DischargeCoefficientAboveOne { .. })
        ));
    }
}
