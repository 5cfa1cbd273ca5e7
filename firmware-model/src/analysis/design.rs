//! Design criteria for the valve (Sec. 5, Eqs. 50–56).
//!
//! Given the maximum piston speed v_m at the maximum spool displacement
//! y_a, the angular frequency ω_m at which the gain has fallen by 3 dB, the
//! load mass M_l and friction F_l, and one of the supply pressure p_s or the
//! piston area A_a, the design gives the other, the orifice coefficient K_q
//! and the orifice width b (Eq. 54, b = (K_q/C_q) √(ρ/2)).
//!
//! **Without dither** (Sec. 5 (1)). v_m = K_v y_a with K_v of Eq. 33
//! (Eq. 50) and ω_m = 1/T_v of Eq. 33 with y₀ = y_a (Eq. 51) give
//!
//! ```text
//! K_q = √2 A_a v_m / (y_a √(p_s − F_l/A_a))          (Eq. 52)
//! A_a p_s = (√2/3) M_l v_m ω_m + F_l                  (Eq. 53)
//! ```
//!
//! Eq. 33 puts −3 dB at mΩ = 3 by assumption; the computed response falls
//! 3 dB at mΩ = 2.898 ([`crate::analysis::frequency_response`]), so a valve designed
//! by Eq. 53 reaches ω_m within 3.4 % in the exact analysis.
//!
//! **With dither** (Sec. 5 (2)) at a given mΩ with α = α(mΩ), β = β(mΩ)
//! (Figs. 8, 10), K_v = α K_q √Δ/A_a and T_v = β K_q y₀ M_l/(A_a² √Δ) of
//! Eq. 49 give
//!
//! ```text
//! K_q = A_a v_m / (α y_a √(p_s − F_l/A_a))            (Eq. 55)
//! A_a p_s = (β/α) (y₀/y_a) M_l v_m ω_m + F_l          (Eq. 56 generalized)
//! ```
//!
//! **Misprint / hidden assumption in Eq. 56.** T_v of Eq. 49 contains the
//! *dither* amplitude y₀, while Eq. 55 contains y_a; eliminating K_q leaves
//! the factor y₀/y_a, which the printed Eq. 56 lacks. The printed form is
//! the case y₀ = y_a, which is the default here ([`DitherDesign::amplitude_m`]
//! = `None`); any other dither amplitude is taken into account exactly. The
//! design also returns the dither frequency that realizes mΩ for that
//! amplitude on the designed valve, ω = mΩ A_a² √Δ/(K_q y₀ M_l) (Eq. 26).
//!
//! Feeding the design back through [`crate::analysis::transfer_function`] (a [`Rig`]
//! made of its numbers) reproduces v_m and ω_m to rounding (property test
//! in `tests/design_inverse.rs`).

use core::f64::consts::{PI, SQRT_2};

use thiserror::Error;

use crate::analysis::dither::{Dither, DitherError};
use crate::analysis::transfer_function::{exact_dither_coefficients, DitherCoefficients};
use crate::rig::{Rig, RigError};

/// Discharge coefficient used by the paper's Fig. 11 rig here
/// ([`Rig::FIG11`]).
pub const DEFAULT_DISCHARGE_COEFFICIENT: f64 = 0.61;
/// Oil density used by the Fig. 11 rig here, kg/m³.
pub const DEFAULT_OIL_DENSITY_KG_M3: f64 = 870.0;

/// What the valve must do, and the fluid and load it does it with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Specification {
    /// v_m, the maximum piston speed, m/s (> 0).
    pub max_speed_m_s: f64,
    /// y_a, the maximum spool displacement at which v_m is reached, m (> 0).
    pub max_spool_m: f64,
    /// ω_m, the angular frequency of the −3 dB point, rad/s (> 0).
    pub bandwidth_rad_s: f64,
    /// M_l, the load mass, kg (> 0).
    pub load_mass_kg: f64,
    /// F_l, the Coulomb friction, N (≥ 0).
    pub friction_n: f64,
    /// C_q, the orifice discharge coefficient, in (0, 1].
    pub discharge_coefficient: f64,
    /// ρ, the oil density, kg/m³ (> 0).
    pub oil_density_kg_m3: f64,
}

/// Which of p_s and A_a is given; the design computes the other (Eqs. 53, 56).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sizing {
    /// The supply pressure p_s is given, Pa.
    SupplyPressure(f64),
    /// The effective piston area A_a is given, m².
    PistonArea(f64),
}

/// The dither of Sec. 5 (2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DitherDesign {
    /// mΩ of the dither (Eq. 26 with y₀ = the dither amplitude).
    pub m_omega: f64,
    /// The dither amplitude y₀, m; `None` means y₀ = y_a, the case in which
    /// the printed Eq. 56 holds.
    pub amplitude_m: Option<f64>,
}

/// The designed valve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Design {
    /// Effective piston area A_a, m².
    pub piston_area_m2: f64,
    /// Supply pressure p_s, Pa.
    pub supply_pressure_pa: f64,
    /// A_a p_s, the stall force, N.
    pub stall_force_n: f64,
    /// p_s − F_l/A_a, Pa.
    pub effective_pressure_pa: f64,
    /// K_q, the orifice coefficient (Eqs. 52, 55), m²/(s·√Pa) per m of
    /// spool travel.
    pub orifice_coefficient: f64,
    /// b, the orifice width (Eq. 54), m.
    pub orifice_width_m: f64,
    /// With dither: α, β at its mΩ.
    pub dither: Option<DitherResult>,
}

/// The dither part of a [`Design`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DitherResult {
    /// mΩ as specified.
    pub m_omega: f64,
    /// α and β at that mΩ (exact).
    pub coefficients: DitherCoefficients,
    /// The dither amplitude y₀, m.
    pub amplitude_m: f64,
    /// The dither angular frequency that gives mΩ on the designed valve,
    /// rad/s.
    pub frequency_rad_s: f64,
}

impl DitherResult {
    /// The dither frequency in Hz.
    pub fn frequency_hz(&self) -> f64 {
        self.frequency_rad_s / (2.0 * PI)
    }
}

/// Why a specification has no physical design. Each variant names the
/// input or the limit.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum DesignError {
    /// An input is NaN or infinite.
    #[error("design input `{name}` = {value} must be a finite number")]
    NotFinite {
        /// The input's name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// An input that must be > 0 is not.
    #[error("design input `{name}` = {value} must be > 0")]
    NotPositive {
        /// The input's name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The friction must be ≥ 0.
    #[error("design input `friction_n` = {value} must be >= 0")]
    NegativeFriction {
        /// The rejected F_l, N.
        value: f64,
    },
    /// C_q of a real orifice lies in (0, 1].
    #[error("design input `discharge_coefficient` = {value} must be in (0, 1]")]
    DischargeCoefficientOutOfRange {
        /// The rejected C_q.
        value: f64,
    },
    /// A_a p_s does not exceed the friction (p_s ≤ F_l/A_a): no pressure is
    /// left to accelerate the load (in floating point, when F_l dwarfs the
    /// inertial term of Eqs. 53/56).
    #[error(
        "A_a p_s = {stall_force_n} N does not exceed the friction F_l = {friction_n} N \
         (p_s <= F_l/A_a): no pressure is left to move the load"
    )]
    StallBelowFriction {
        /// A_a p_s, N.
        stall_force_n: f64,
        /// F_l, N.
        friction_n: f64,
    },
    /// The dither's trapezoid height y_m = 0.9626 y₀ exceeds y_a: the
    /// dither alone would drive the spool past its maximum displacement.
    #[error(
        "dither amplitude {amplitude_m} m gives a trapezoid height {height_m} m above the \
         maximum spool displacement {max_spool_m} m"
    )]
    DitherBeyondStroke {
        /// y₀, m.
        amplitude_m: f64,
        /// y_m = (y_m/y₀) y₀, m.
        height_m: f64,
        /// y_a, m.
        max_spool_m: f64,
    },
    /// A result overflowed or is otherwise not a finite number.
    #[error("design result `{name}` = {value} is not a finite positive number")]
    ResultOutOfRange {
        /// The result's name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// α, β could not be computed for the dither's mΩ.
    #[error(transparent)]
    Dither(#[from] DitherError),
    /// The designed rig is invalid (cannot happen once the checks above
    /// pass; kept so that [`Design::rig`] never panics).
    #[error(transparent)]
    Rig(#[from] RigError),
}

impl Specification {
    /// The Fig. 11 fluid (C_q = 0.61, ρ = 870 kg/m³) with the given
    /// performance and load.
    pub fn with_fig11_fluid(
        max_speed_m_s: f64,
        max_spool_m: f64,
        bandwidth_rad_s: f64,
        load_mass_kg: f64,
        friction_n: f64,
    ) -> Self {
        Specification {
            max_speed_m_s,
            max_spool_m,
            bandwidth_rad_s,
            load_mass_kg,
            friction_n,
            discharge_coefficient: DEFAULT_DISCHARGE_COEFFICIENT,
            oil_density_kg_m3: DEFAULT_OIL_DENSITY_KG_M3,
        }
    }

    fn validate(&self) -> Result<(), DesignError> {
        let positive = [
            ("max_speed_m_s", self.max_speed_m_s),
            ("max_spool_m", self.max_spool_m),
            ("bandwidth_rad_s", self.bandwidth_rad_s),
            ("load_mass_kg", self.load_mass_kg),
            ("discharge_coefficient", self.discharge_coefficient),
            ("oil_density_kg_m3", self.oil_density_kg_m3),
        ];
        for (name, value) in positive
            .iter()
            .chain([("friction_n", self.friction_n)].iter())
        {
            if !value.is_finite() {
                return Err(DesignError::NotFinite {
                    name,
                    value: *value,
                });
            }
        }
        for (name, value) in positive {
            if value <= 0.0 {
                return Err(DesignError::NotPositive { name, value });
            }
        }
        if self.friction_n < 0.0 {
            return Err(DesignError::NegativeFriction {
                value: self.friction_n,
            });
        }
        if self.discharge_coefficient > 1.0 {
            return Err(DesignError::DischargeCoefficientOutOfRange {
                value: self.discharge_coefficient,
            });
        }
        Ok(())
    }
}

fn finite_positive(name: &'static str, value: f64) -> Result<f64, DesignError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(DesignError::ResultOutOfRange { name, value })
    }
}

/// The common core of Eqs. 52–56: A_a p_s = `force_factor` M_l v_m ω_m + F_l,
/// K_q = `gain_factor` A_a v_m / (y_a √Δ).
fn size(
    spec: &Specification,
    sizing: Sizing,
    force_factor: f64,
    gain_factor: f64,
) -> Result<Design, DesignError> {
    spec.validate()?;
    let (name, given) = match sizing {
        Sizing::SupplyPressure(p) => ("supply_pressure_pa", p),
        Sizing::PistonArea(a) => ("piston_area_m2", a),
    };
    if !given.is_finite() {
        return Err(DesignError::NotFinite { name, value: given });
    }
    if given <= 0.0 {
        return Err(DesignError::NotPositive { name, value: given });
    }
    let stall_force_n =
        force_factor * spec.load_mass_kg * spec.max_speed_m_s * spec.bandwidth_rad_s
            + spec.friction_n;
    let (piston_area_m2, supply_pressure_pa) = match sizing {
        Sizing::SupplyPressure(p) => (finite_positive("piston_area_m2", stall_force_n / p)?, p),
        Sizing::PistonArea(a) => (a, finite_positive("supply_pressure_pa", stall_force_n / a)?),
    };
    let effective_pressure_pa = supply_pressure_pa - spec.friction_n / piston_area_m2;
    if effective_pressure_pa.is_nan() || effective_pressure_pa <= 0.0 {
        return Err(DesignError::StallBelowFriction {
            stall_force_n: piston_area_m2 * supply_pressure_pa,
            friction_n: spec.friction_n,
        });
    }
    let orifice_coefficient = finite_positive(
        "orifice_coefficient",
        gain_factor * piston_area_m2 * spec.max_speed_m_s
            / (spec.max_spool_m * libm::sqrt(effective_pressure_pa)),
    )?;
    let orifice_width_m = finite_positive(
        "orifice_width_m",
        orifice_coefficient / spec.discharge_coefficient * libm::sqrt(spec.oil_density_kg_m3 / 2.0),
    )?;
    Ok(Design {
        piston_area_m2,
        supply_pressure_pa,
        stall_force_n,
        effective_pressure_pa,
        orifice_coefficient,
        orifice_width_m,
        dither: None,
    })
}

/// Sec. 5 (1), no dither: Eqs. 52–54.
pub fn design(spec: &Specification, sizing: Sizing) -> Result<Design, DesignError> {
    size(spec, sizing, SQRT_2 / 3.0, SQRT_2)
}

/// Sec. 5 (2), with dither at `dither_spec.m_omega`: Eqs. 54–56 with α, β
/// computed exactly (see the module doc for the factor y₀/y_a of Eq. 56).
pub fn design_with_dither(
    spec: &Specification,
    sizing: Sizing,
    dither_spec: DitherDesign,
    dither: &Dither,
) -> Result<Design, DesignError> {
    spec.validate()?;
    let amplitude_m = dither_spec.amplitude_m.unwrap_or(spec.max_spool_m);
    if !amplitude_m.is_finite() {
        return Err(DesignError::NotFinite {
            name: "dither_amplitude_m",
            value: amplitude_m,
        });
    }
    if amplitude_m <= 0.0 {
        return Err(DesignError::NotPositive {
            name: "dither_amplitude_m",
            value: amplitude_m,
        });
    }
    let height_m = dither.trapezoid().height_ratio * amplitude_m;
    if height_m > spec.max_spool_m {
        return Err(DesignError::DitherBeyondStroke {
            amplitude_m,
            height_m,
            max_spool_m: spec.max_spool_m,
        });
    }
    let coefficients = exact_dither_coefficients(dither, dither_spec.m_omega)?;
    let (alpha, beta) = (coefficients.alpha, coefficients.beta);
    let mut out = size(
        spec,
        sizing,
        beta / alpha * (amplitude_m / spec.max_spool_m),
        1.0 / alpha,
    )?;
    let a = out.piston_area_m2;
    let frequency_rad_s = finite_positive(
        "dither_frequency_rad_s",
        dither_spec.m_omega * a * a * libm::sqrt(out.effective_pressure_pa)
            / (out.orifice_coefficient * amplitude_m * spec.load_mass_kg),
    )?;
    out.dither = Some(DitherResult {
        m_omega: dither_spec.m_omega,
        coefficients,
        amplitude_m,
        frequency_rad_s,
    });
    Ok(out)
}

/// A designed dimension far outside those of real servo valves and
/// actuators: Eqs. 50–56 are arithmetic and give a design for any
/// specification, which is no reason to build it ([`Design::implausible`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Implausible {
    /// The quantity as the paper writes it (`A_a`, `p_s`, `b`).
    pub quantity: &'static str,
    /// Its designed value, in `unit`.
    pub value: f64,
    /// The SI unit.
    pub unit: &'static str,
    /// The plausible range, in `unit`.
    pub plausible: (f64, f64),
}

/// The plausible ranges of [`Design::implausible`], rules of thumb a
/// decade or more beyond the servo valves and actuators on the market:
/// piston areas from 1 mm² to 1 m², supply pressures from 1 bar to
/// 1000 bar, orifice widths from 10 µm to 1 m (a spool's full periphery is
/// π times its diameter, a few mm to some 100 mm).
pub const PLAUSIBLE_PISTON_AREA_M2: (f64, f64) = (1e-6, 1.0);
/// See [`PLAUSIBLE_PISTON_AREA_M2`].
pub const PLAUSIBLE_SUPPLY_PRESSURE_PA: (f64, f64) = (1e5, 1e8);
/// See [`PLAUSIBLE_PISTON_AREA_M2`].
pub const PLAUSIBLE_ORIFICE_WIDTH_M: (f64, f64) = (1e-5, 1.0);

impl Design {
    /// The designed dimensions that lie outside the plausible ranges
    /// ([`PLAUSIBLE_PISTON_AREA_M2`] …), in the order A_a, p_s, b.
    pub fn implausible(&self) -> impl Iterator<Item = Implausible> {
        [
            ("A_a", self.piston_area_m2, "m^2", PLAUSIBLE_PISTON_AREA_M2),
            (
                "p_s",
                self.supply_pressure_pa,
                "Pa",
                PLAUSIBLE_SUPPLY_PRESSURE_PA,
            ),
            ("b", self.orifice_width_m, "m", PLAUSIBLE_ORIFICE_WIDTH_M),
        ]
        .into_iter()
        .filter(|&(_, value, _, (low, high))| !(low..=high).contains(&value))
        .map(|(quantity, value, unit, plausible)| Implausible {
            quantity,
            value,
            unit,
            plausible,
        })
    }

    /// The designed valve and actuator as a [`Rig`] (stroke y_a, no static
    /// load), ready for the transfer functions.
    pub fn rig(&self, spec: &Specification) -> Result<Rig, DesignError> {
        Ok(Rig::new(Rig {
            orifice_width_m: self.orifice_width_m,
            discharge_coefficient: spec.discharge_coefficient,
            oil_density_kg_m3: spec.oil_density_kg_m3,
            piston_area_m2: self.piston_area_m2,
            supply_pressure_pa: self.supply_pressure_pa,
            friction_n: spec.friction_n,
            load_mass_kg: spec.load_mass_kg,
            spool_stroke_m: spec.max_spool_m,
            static_load_n: 0.0,
        })?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fig11_spec() -> Specification {
        let rig = Rig::FIG11;
        Specification::with_fig11_fluid(
            rig.max_piston_speed_m_s(),
            rig.spool_stroke_m,
            100.0,
            rig.load_mass_kg,
            rig.friction_n,
        )
    }

    #[test]
    fn eq_53_written_out() {
        let spec = fig11_spec();
        let d = design(&spec, Sizing::SupplyPressure(2.0e6)).unwrap();
        let force = SQRT_2 / 3.0 * spec.load_mass_kg * spec.max_speed_m_s * spec.bandwidth_rad_s
            + spec.friction_n;
        assert!((d.piston_area_m2 * 2.0e6 / force - 1.0).abs() < 1e-14);
        let kq = SQRT_2 * d.piston_area_m2 * spec.max_speed_m_s
            / (spec.max_spool_m * libm::sqrt(2.0e6 - spec.friction_n / d.piston_area_m2));
        assert!((d.orifice_coefficient / kq - 1.0).abs() < 1e-14);
        assert!((d.orifice_width_m / (kq / 0.61 * libm::sqrt(870.0 / 2.0)) - 1.0).abs() < 1e-14);
    }

    #[test]
    fn implausible_dimensions_are_reported() {
        // The Fig. 11 rig's own numbers are plausible.
        let spec = fig11_spec();
        let d = design(&spec, Sizing::SupplyPressure(Rig::FIG11.supply_pressure_pa)).unwrap();
        assert_eq!(d.implausible().count(), 0, "{d:?}");
        // 1 Pa of supply: A_a = F/p_s is tens of m², b hundreds of km.
        let d = design(&spec, Sizing::SupplyPressure(1.0)).unwrap();
        let found: std::vec::Vec<&str> = d.implausible().map(|i| i.quantity).collect();
        assert_eq!(found, ["A_a", "p_s", "b"], "{d:?}");
        let a = d.implausible().next().unwrap();
        assert_eq!(a.value, d.piston_area_m2);
        assert_eq!(a.plausible, PLAUSIBLE_PISTON_AREA_M2);
    }

    #[test]
    fn invalid_inputs_are_named() {
        let mut spec = fig11_spec();
        spec.bandwidth_rad_s = -1.0;
        assert_eq!(
            design(&spec, Sizing::PistonArea(1e-4)),
            Err(DesignError::NotPositive {
                name: "bandwidth_rad_s",
                value: -1.0
            })
        );
        let spec = fig11_spec();
        assert!(matches!(
            design(&spec, Sizing::SupplyPressure(0.0)),
            Err(DesignError::NotPositive {
                name: "supply_pressure_pa",
                ..
            })
        ));
        let mut spec = fig11_spec();
        spec.friction_n = -3.0;
        assert!(matches!(
            design(&spec, Sizing::PistonArea(1e-4)),
            Err(DesignError::NegativeFriction { .. })
        ));
        let mut spec = fig11_spec();
        spec.discharge_coefficient = 1.2;
        assert!(matches!(
            design(&spec, Sizing::PistonArea(1e-4)),
            Err(DesignError::DischargeCoefficientOutOfRange { .. })
        ));
        // Friction so large that the inertial term vanishes in rounding.
        let mut spec = fig11_spec();
        spec.friction_n = 1e30;
        assert!(matches!(
            design(&spec, Sizing::PistonArea(1e-4)),
            Err(DesignError::StallBelowFriction { .. })
        ));
        let spec = fig11_spec();
        let dither = Dither::new();
        let too_big = DitherDesign {
            m_omega: 10.0,
            amplitude_m: Some(2.0 * spec.max_spool_m),
        };
        assert!(matches!(
            design_with_dither(&spec, Sizing::PistonArea(1e-4), too_big, &dither),
            Err(DesignError::DitherBeyondStroke { .. })
        ));
        let bad_m_omega = DitherDesign {
            m_omega: 0.0,
            amplitude_m: None,
        };
        assert!(matches!(
            design_with_dither(&spec, Sizing::PistonArea(1e-4), bad_m_omega, &dither),
            Err(DesignError::Dither(DitherError::InvalidMOmega { .. }))
        ));
    }
}
