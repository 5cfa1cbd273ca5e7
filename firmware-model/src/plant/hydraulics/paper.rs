//! The `paper` model (Eqs. 1, 43): incompressible oil, the piston velocity
//! the only hydraulic state.
//!
//! Eq. 43 solved for the acceleration is
//!
//! ```text
//! M_l dv/dt = sgn(y) A_a (Δ_eff − 2 A_a² v² / (K_q² y²)),
//! Δ_eff = p_s − F_l/A_a − sgn(y) P_l/A_a,
//! ```
//!
//! i.e. m dq/dτ = sgn(η)(1 − 2q²/η²) in the normalization of Eq. 2, with
//! Δ_eff replaced as in Eq. 44 under a static load. It is integrated as
//! written, in SI units, with the spool moving linearly within each step.
//! Friction is the constant F_l against the direction sgn(y) in which the
//! valve drives the piston, exactly as the paper folds it into
//! p_s − F_l/A_a.
//!
//! The form used for the right-hand side is the orifice law behind Eq. 1:
//! with p_a + p_b = p_s (equal flows through the two open edges),
//! `M_l dv/dt = sgn(y) A_a p_s − 2 A_a³ v|v| / (K_q² y²) − F_l sgn(v) − P_l`.
//! Wherever v has the sign of y (the whole domain of Eq. 1) it is Eq. 43
//! term for term; it also stays meaningful for a piston moving against the
//! opened valve (only reachable by [`super::Hydraulics::set_state`]), where
//! it decelerates the piston with a chamber pressure above p_s.
//!
//! **Stiffness as y → 0.** ∂(dv/dt)/∂v = −4 A_a³ |v| / (M_l K_q² y²): the
//! valve's closing makes the equation arbitrarily stiff (for the default rig
//! the local time constant is ≈ 8.8 s/m · |y|, 5 ms at full stroke but
//! 9 ns at 1 nm). Each step is therefore split where y changes sign (a
//! closed valve, y = 0, holds the piston: v = 0 there) and, where h times
//! that rate exceeds [`STIFFNESS_LIMIT`], halved, up to [`MAX_HALVINGS`]
//! times. An interval that is still too stiff is taken with one
//! backward-Euler step, solved in closed form (a quadratic in v): it is
//! L-stable, gives v = 0 exactly when the interval ends with the valve
//! closed, and is *exact* on the paper's straight solutions v ∝ y
//! (Eqs. 4, 10, 16), which are the local behaviour near y = 0. Elsewhere
//! the step is classical RK4.

use super::piston::Piston;
use super::HydraulicState;
use crate::plant::config::PlantConfig;
use crate::rig::Rig;

/// Largest h·|∂(dv/dt)/∂v| for which an interval of the `paper` model is
/// taken with one RK4 step; above it the interval is halved.
pub const STIFFNESS_LIMIT: f64 = 0.1;

/// How many times an interval of the `paper` model may be halved before the
/// backward-Euler step takes over (at most 2⁶ = 64 pieces per step).
pub const MAX_HALVINGS: u32 = 6;

/// The valve + piston + load of Eq. 1 / Eq. 43 with incompressible oil.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperHydraulics {
    piston: Piston,
    /// 2 A_a³ / K_q², N·s²/m² times y² (the velocity-squared coefficient).
    drag_coefficient: f64,
    /// K_q √((p_s + P_l/A_a)/2) / A_a: v/y bound for the stiffness estimate.
    ratio_bound_per_s: f64,
}

impl PaperHydraulics {
    /// The model of `rig` with the stroke and step of `config` (both
    /// valid), piston at rest at centre.
    pub fn new(rig: &Rig, config: &PlantConfig) -> Self {
        let piston = Piston::new(rig, config);
        let (a, kq) = (piston.area_m2, piston.kq);
        PaperHydraulics {
            piston,
            drag_coefficient: 2.0 * a * a * a / (kq * kq),
            ratio_bound_per_s: kq
                * libm::sqrt(0.5 * (rig.supply_pressure_pa + rig.static_load_n.abs() / a))
                / a,
        }
    }

    pub(super) fn piston(&self) -> &Piston {
        &self.piston
    }

    pub(super) fn piston_mut(&mut self) -> &mut Piston {
        &mut self.piston
    }

    /// The current state; the pressures follow from the orifice law of
    /// Eq. 1 (p_a + p_b = p_s, p_a − p_b = load pressure) at the last spool
    /// position. They are not limited to [0, p_s] because the
    /// incompressible model knows no cavitation. With the valve closed
    /// (y = 0) the load pressure is taken as the one holding the static
    /// load, P_l/A_a.
    pub fn state(&self) -> HydraulicState {
        let p = &self.piston;
        let y = p.spool_m;
        let load_pa = if y == 0.0 {
            p.static_load_n / p.area_m2
        } else {
            y.signum() * p.supply_pa - self.drag_coefficient / p.area_m2 * p.v * p.v.abs() / (y * y)
        };
        HydraulicState {
            piston_position_m: p.x,
            piston_velocity_m_s: p.v,
            pressure_a_pa: 0.5 * (p.supply_pa + load_pa),
            pressure_b_pa: 0.5 * (p.supply_pa - load_pa),
        }
    }

    /// Overwrites position (clipped to the end stops) and velocity; the
    /// pressures are not states of this model and are ignored.
    pub fn set_state(&mut self, state: HydraulicState) {
        self.piston
            .set_motion(state.piston_position_m, state.piston_velocity_m_s);
    }

    /// One step of length `h` > 0 with the spool moving linearly from `y0`
    /// to `y1`, which do not differ in sign.
    pub(super) fn advance_one_sign(&mut self, h: f64, y0: f64, y1: f64) {
        self.interval(h, y0, y1, 0);
    }

    /// dv/dt of Eq. 43 at position x, velocity v, spool y ≠ 0.
    fn acceleration(&self, x: f64, v: f64, y: f64) -> f64 {
        let p = &self.piston;
        let sign_y = y.signum();
        let drive = sign_y * p.area_m2 * p.supply_pa - p.static_load_n;
        let drag = self.drag_coefficient * v * v.abs() / (y * y);
        // Coulomb friction against the motion; at rest, against the
        // direction the open valve drives (|drive| > F_l by Rig::validate).
        let friction = if v != 0.0 {
            p.friction_n * v.signum()
        } else {
            p.friction_n * sign_y
        };
        let force = drive - drag - friction;
        if p.blocked(x, v, force) {
            0.0
        } else {
            force / p.mass_kg
        }
    }

    /// h·|∂(dv/dt)/∂v| bounded over the interval.
    fn stiffness(&self, h: f64, y0: f64, y1: f64) -> f64 {
        let y_min = y0.abs().min(y1.abs());
        if y_min == 0.0 {
            return f64::INFINITY;
        }
        let y_max = y0.abs().max(y1.abs());
        let v_bound = self.piston.v.abs().max(self.ratio_bound_per_s * y_max);
        h * 2.0 * self.drag_coefficient * v_bound / (self.piston.mass_kg * y_min * y_min)
    }

    fn interval(&mut self, h: f64, y0: f64, y1: f64, depth: u32) {
        if y0 == 0.0 && y1 == 0.0 {
            // Valve closed throughout: the incompressible oil holds the piston.
            self.piston.x += 0.5 * h * self.piston.v;
            self.piston.v = 0.0;
            return;
        }
        if self.stiffness(h, y0, y1) <= STIFFNESS_LIMIT {
            self.rk4(h, y0, y1);
        } else if depth < MAX_HALVINGS {
            let mid = 0.5 * (y0 + y1);
            self.interval(0.5 * h, y0, mid, depth + 1);
            self.interval(0.5 * h, mid, y1, depth + 1);
        } else {
            self.backward_euler(h, y1);
        }
    }

    fn rk4(&mut self, h: f64, y0: f64, y1: f64) {
        let (x, v) = (self.piston.x, self.piston.v);
        let ym = 0.5 * (y0 + y1);
        let a1 = self.acceleration(x, v, y0);
        let (x2, v2) = (x + 0.5 * h * v, v + 0.5 * h * a1);
        let a2 = self.acceleration(x2, v2, ym);
        let (x3, v3) = (x + 0.5 * h * v2, v + 0.5 * h * a2);
        let a3 = self.acceleration(x3, v3, ym);
        let (x4, v4) = (x + h * v3, v + h * a3);
        let a4 = self.acceleration(x4, v4, y1);
        self.piston.x = x + h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4);
        self.piston.v = v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
        self.piston.apply_stops();
    }

    /// One backward-Euler step of Eq. 43 ending at spool `y1`:
    /// M (v₁ − v₀)/h = sgn(y₁) A p_s − P_l − 2A³ v₁|v₁|/(K_q² y₁²) − F_l sgn(v₁),
    /// solved in closed form.
    fn backward_euler(&mut self, h: f64, y1: f64) {
        let p = self.piston;
        let v0 = p.v;
        let v1 = if y1 == 0.0 {
            0.0
        } else {
            let c = self.drag_coefficient / (y1 * y1);
            let m_over_h = p.mass_kg / h;
            let drive = y1.signum() * p.area_m2 * p.supply_pa - p.static_load_n;
            // g(v) = (M/h) v + c v|v| + F sgn(v) − base is increasing in v.
            let base = drive + m_over_h * v0;
            // Root of c w² + (M/h) w − k = 0, w ≥ 0, in the cancellation-free
            // form (hypot keeps (M/h)² from overflowing on tiny pieces).
            let root =
                |k: f64| 2.0 * k / (m_over_h + libm::hypot(m_over_h, 2.0 * libm::sqrt(c * k)));
            if base > p.friction_n {
                root(base - p.friction_n)
            } else if base < -p.friction_n {
                -root(-base - p.friction_n)
            } else {
                0.0
            }
        };
        let v1 = if p.blocked(p.x, v1, v1) { 0.0 } else { v1 };
        self.piston.x += 0.5 * h * (v0 + v1);
        self.piston.v = v1;
        self.piston.apply_stops();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backward_euler_is_exact_on_the_straight_opening_solution() {
        // From rest at y = 0 on a ramp the exact solution is v = Z y with
        // M Z w = A (Δ − 2A²Z²/K_q²) (Eq. 16); backward Euler reproduces it.
        let rig = Rig::FIG11;
        let mut h = PaperHydraulics::new(&rig, &PlantConfig::DEFAULT);
        let w = 1.2;
        let dt = 1.0e-6;
        h.backward_euler(dt, w * dt);
        let a = rig.piston_area_m2;
        let kq = rig.orifice_coefficient();
        let delta = rig.effective_pressure_pa();
        // 2A³/K_q² Z² + M w Z − A Δ = 0.
        let qa = 2.0 * a * a * a / (kq * kq);
        let z = (-rig.load_mass_kg * w
            + libm::sqrt((rig.load_mass_kg * w).powi(2) + 4.0 * qa * a * delta))
            / (2.0 * qa);
        assert!((h.state().piston_velocity_m_s / (w * dt) / z - 1.0).abs() < 1e-12);
    }
}
