//! What both hydraulic models share: the rig's piston, load and supply
//! constants, the piston's state and its inelastic end stops.

use crate::plant::config::PlantConfig;
use crate::rig::Rig;

/// The piston, its load and the supply, with the state both models carry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Piston {
    /// A_a, m².
    pub(super) area_m2: f64,
    /// p_s, Pa.
    pub(super) supply_pa: f64,
    /// K_q of [`Rig::orifice_coefficient`].
    pub(super) kq: f64,
    /// M_l, kg.
    pub(super) mass_kg: f64,
    /// F_l, N.
    pub(super) friction_n: f64,
    /// P_l, N.
    pub(super) static_load_n: f64,
    /// The end stops sit at ± this, m.
    pub(super) stroke_m: f64,
    /// The fixed internal step, s.
    pub(super) internal_step_s: f64,
    /// Piston position x, m.
    pub(super) x: f64,
    /// Piston velocity v, m/s.
    pub(super) v: f64,
    /// The spool position at the end of the last step, m.
    pub(super) spool_m: f64,
}

impl Piston {
    /// The piston of `rig` with the stroke and step of `config`, at rest at
    /// centre with the spool centred.
    pub(super) fn new(rig: &Rig, config: &PlantConfig) -> Piston {
        Piston {
            area_m2: rig.piston_area_m2,
            supply_pa: rig.supply_pressure_pa,
            kq: rig.orifice_coefficient(),
            mass_kg: rig.load_mass_kg,
            friction_n: rig.friction_n,
            static_load_n: rig.static_load_n,
            stroke_m: config.piston_stroke_m,
            internal_step_s: config.internal_step_s,
            x: 0.0,
            v: 0.0,
            spool_m: 0.0,
        }
    }

    /// Sets x (clipped to the end stops) and v.
    pub(super) fn set_motion(&mut self, position_m: f64, velocity_m_s: f64) {
        self.x = position_m.clamp(-self.stroke_m, self.stroke_m);
        self.v = velocity_m_s;
    }

    /// True when the piston sits at (or beyond) a stop and `force` pushes it
    /// further in.
    pub(super) fn blocked(&self, x: f64, v: f64, force: f64) -> bool {
        (x >= self.stroke_m && v >= 0.0 && force > 0.0)
            || (x <= -self.stroke_m && v <= 0.0 && force < 0.0)
    }

    /// Inelastic stops: clip x and kill the velocity into the stop.
    pub(super) fn apply_stops(&mut self) {
        if self.x >= self.stroke_m {
            self.x = self.stroke_m;
            self.v = self.v.min(0.0);
        } else if self.x <= -self.stroke_m {
            self.x = -self.stroke_m;
            self.v = self.v.max(0.0);
        }
    }
}
