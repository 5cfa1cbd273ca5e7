//! The `[pilot]` section: the torque motor and pilot stage.

use super::{positive, PlantConfigError};
use crate::rig::STANDARD_GRAVITY_M_S2;

/// The Fig. 11 supply pressure, 20 kgf/cm², in Pa (the same figure as
/// [`Rig::FIG11`]`.supply_pressure_pa`).
const FIG11_SUPPLY_PA: f64 = 20.0 * STANDARD_GRAVITY_M_S2 / 1.0e-4;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::Rig;

    #[test]
    fn the_default_pilot_supply_is_the_fig11_supply() {
        assert!((FIG11_SUPPLY_PA - Rig::FIG11.supply_pressure_pa).abs() < 1e-9);
        assert!((PilotConfig::DEFAULT.slew_limit_m_s() - 1.2).abs() < 1e-12);
        PilotConfig::DEFAULT.validate().unwrap();
    }
}
