//! The `compressible` model: chamber pressures as states.
//!
//! States x, v, p_a, p_b. With V_a = V_a0 + A_a (x + x_max),
//! V_b = V_b0 + A_a (x_max − x):
//!
//! ```text
//! Q_PA = K_q y⁺ g(p_s − p_a)   Q_AT = K_q y⁻ g(p_a)
//! Q_PB = K_q y⁻ g(p_s − p_b)   Q_BT = K_q y⁺ g(p_b)      y⁺ = max(y, 0), y⁻ = max(−y, 0)
//! dp_a/dt = β/V_a (Q_PA − Q_AT − A_a v − C_l (p_a − p_b))
//! dp_b/dt = β/V_b (Q_PB − Q_BT + A_a v + C_l (p_a − p_b))
//! M_l dv/dt = A_a (p_a − p_b) − P_l − b v − F_friction
//! ```
//!
//! g(Δp) = sgn(Δp)√|Δp| above the laminar transition Δp_tr and the cubic
//! (√Δp_tr/4)(5s − s³), s = Δp/Δp_tr, below it (same value and slope at
//! Δp_tr). Pressures are gauge, return at 0; the cavitation floor holds
//! p ≥ 0 (real oil releases air and vapour somewhat below that, near
//! −0.1 MPa gauge, and a cavitated chamber must refill before its pressure
//! rises again; neither is modelled: the floor simply stops the fall).
//! Friction is Coulomb F_l sgn(v) when moving; a piston at rest (or
//! crossing zero speed, or slower than the stiction band) whose net force
//! is within F_l + stiction excess stays stuck. Integrated with RK4 at the
//! fixed step; the floor, the end stops and sticking are applied after each
//! step.

use super::piston::Piston;
use super::HydraulicState;
use crate::plant::config::PlantConfig;
use crate::rig::Rig;

/// The valve + piston + load with compressible oil in two chambers (the
/// parameters of [`crate::plant::CompressibleConfig`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompressibleHydraulics {
    piston: Piston,
    /// Chamber A pressure (a state), Pa.
    pa: f64,
    /// Chamber B pressure (a state), Pa.
    pb: f64,
    bulk_modulus_pa: f64,
    line_volume_a_m3: f64,
    line_volume_b_m3: f64,
    leakage: f64,
    transition_pa: f64,
    sqrt_transition: f64,
    breakaway_n: f64,
    stiction_velocity_m_s: f64,
    viscous_n_s_m: f64,
}

/// The turbulent orifice law with a C¹ laminar core: sgn(Δp)√|Δp| for
/// |Δp| ≥ Δp_tr, (√Δp_tr/4)(5s − s³), s = Δp/Δp_tr, below.
fn orifice_law(dp: f64, transition_pa: f64, sqrt_transition: f64) -> f64 {
    if dp.abs() >= transition_pa {
        // sgn(Δp)√|Δp| bit for bit (Δp ≠ 0 here), without `signum`'s NaN test.
        libm::sqrt(dp.abs()).copysign(dp)
    } else {
        let s = dp / transition_pa;
        0.25 * sqrt_transition * s * (5.0 - s * s)
    }
}

impl CompressibleHydraulics {
    /// The model of `rig` with `config` (both valid), piston at rest at
    /// centre, the chambers at the pressures that hold the static load,
    /// p_a,b = (p_s ± P_l/A_a)/2.
    pub fn new(rig: &Rig, config: &PlantConfig) -> Self {
        let c = &config.compressible;
        let load_pa = rig.static_load_n / rig.piston_area_m2;
        CompressibleHydraulics {
            piston: Piston::new(rig, config),
            pa: 0.5 * (rig.supply_pressure_pa + load_pa),
            pb: 0.5 * (rig.supply_pressure_pa - load_pa),
            bulk_modulus_pa: c.bulk_modulus_pa,
            line_volume_a_m3: c.line_volume_a_m3,
            line_volume_b_m3: c.line_volume_b_m3,
            leakage: c.leakage_coefficient_m3_s_pa,
            transition_pa: c.laminar_transition_pressure_pa,
            sqrt_transition: libm::sqrt(c.laminar_transition_pressure_pa),
            breakaway_n: rig.friction_n + c.stiction_excess_n,
            stiction_velocity_m_s: c.stiction_velocity_m_s,
            viscous_n_s_m: c.viscous_friction_n_s_m,
        }
    }

    pub(super) fn piston(&self) -> &Piston {
        &self.piston
    }

    pub(super) fn piston_mut(&mut self) -> &mut Piston {
        &mut self.piston
    }

    /// The current state, the chamber pressures included.
    pub fn state(&self) -> HydraulicState {
        HydraulicState {
            piston_position_m: self.piston.x,
            piston_velocity_m_s: self.piston.v,
            pressure_a_pa: self.pa,
            pressure_b_pa: self.pb,
        }
    }

    /// Overwrites the state; the position is clipped to the end stops and
    /// the pressures to ≥ 0.
    pub fn set_state(&mut self, state: HydraulicState) {
        self.piston
            .set_motion(state.piston_position_m, state.piston_velocity_m_s);
        self.pa = state.pressure_a_pa.max(0.0);
        self.pb = state.pressure_b_pa.max(0.0);
    }

    /// Net force on the piston at rest, excluding friction: A(p_a − p_b) − P_l.
    fn pressure_force(&self, pa: f64, pb: f64) -> f64 {
        self.piston.area_m2 * (pa - pb) - self.piston.static_load_n
    }

    fn derivative(&self, s: [f64; 4], y: f64) -> [f64; 4] {
        let p = &self.piston;
        let [x, v, pa, pb] = s;
        let g = |dp: f64| orifice_law(dp, self.transition_pa, self.sqrt_transition);
        // Volumes never drop below a sliver of the dead volume, even when an
        // RK4 stage overshoots a stop.
        let va = (self.line_volume_a_m3 + p.area_m2 * (x + p.stroke_m))
            .max(1e-3 * self.line_volume_a_m3);
        let vb = (self.line_volume_b_m3 + p.area_m2 * (p.stroke_m - x))
            .max(1e-3 * self.line_volume_b_m3);
        // Only the two edges the spool opens pass oil (the other two terms
        // are 0 × g; skipping them halves the square roots).
        let (q_a, q_b) = if y > 0.0 {
            (p.kq * (y * g(p.supply_pa - pa)), p.kq * -(y * g(pb)))
        } else if y < 0.0 {
            (p.kq * -(-y * g(pa)), p.kq * (-y * g(p.supply_pa - pb)))
        } else {
            (0.0, 0.0)
        };
        let leak = self.leakage * (pa - pb);
        let mut dpa = self.bulk_modulus_pa / va * (q_a - p.area_m2 * v - leak);
        let mut dpb = self.bulk_modulus_pa / vb * (q_b + p.area_m2 * v + leak);
        if pa <= 0.0 && dpa < 0.0 {
            dpa = 0.0;
        }
        if pb <= 0.0 && dpb < 0.0 {
            dpb = 0.0;
        }
        let pressure_force = self.pressure_force(pa, pb) - self.viscous_n_s_m * v;
        let force = if v != 0.0 {
            // F_l sgn(v), bit for bit (F_l ≥ 0, v ≠ 0).
            pressure_force - p.friction_n.copysign(v)
        } else if pressure_force.abs() <= self.breakaway_n {
            0.0
        } else {
            pressure_force - p.friction_n * pressure_force.signum()
        };
        let accel = if p.blocked(x, v, force) {
            0.0
        } else {
            force / p.mass_kg
        };
        [v, accel, dpa, dpb]
    }

    /// One RK4 step of length `h` > 0 with the spool moving linearly from
    /// `y0` to `y1`; then the cavitation floor, the end stops and sticking.
    pub(super) fn advance_one_sign(&mut self, h: f64, y0: f64, y1: f64) {
        let s = [self.piston.x, self.piston.v, self.pa, self.pb];
        let ym = 0.5 * (y0 + y1);
        let add = |a: [f64; 4], k: [f64; 4], f: f64| {
            [
                a[0] + f * k[0],
                a[1] + f * k[1],
                a[2] + f * k[2],
                a[3] + f * k[3],
            ]
        };
        let k1 = self.derivative(s, y0);
        let k2 = self.derivative(add(s, k1, 0.5 * h), ym);
        let k3 = self.derivative(add(s, k2, 0.5 * h), ym);
        let k4 = self.derivative(add(s, k3, h), y1);
        let mut next = [0.0; 4];
        for i in 0..4 {
            next[i] = s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        let v0 = self.piston.v;
        self.piston.x = next[0];
        self.piston.v = next[1];
        self.pa = next[2].max(0.0);
        self.pb = next[3].max(0.0);
        self.piston.apply_stops();
        // Sticking: a piston whose speed crossed zero, or fell into the
        // stiction band, stays put if the pressures cannot break it free.
        let v1 = self.piston.v;
        if v1 != 0.0
            && (v0 * v1 < 0.0 || v1.abs() < self.stiction_velocity_m_s)
            && self.pressure_force(self.pa, self.pb).abs() <= self.breakaway_n
        {
            self.piston.v = 0.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orifice_law_is_c1_at_the_transition() {
        let d = 1.0e4;
        let sd = libm::sqrt(d);
        let below = orifice_law(d * (1.0 - 1e-9), d, sd);
        let above = orifice_law(d * (1.0 + 1e-9), d, sd);
        assert!((below - above).abs() < 1e-6);
        let slope = |x: f64| (orifice_law(x + 1e-3, d, sd) - orifice_law(x - 1e-3, d, sd)) / 2e-3;
        assert!((slope(d - 1.0) - slope(d + 1.0)).abs() / slope(d + 1.0) < 1e-3);
        assert_eq!(orifice_law(-4.0e6, d, sd), -2.0e3);
        assert_eq!(orifice_law(0.0, d, sd), 0.0);
    }
}
