//! The main stage: zero-lapped 4-way spool valve, piston and load, driven by
//! a prescribed spool motion.
//!
//! # `paper` fidelity (Eqs. 1, 43)
//!
//! With incompressible oil the piston velocity v is the only hydraulic state.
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
//! opened valve (only reachable by [`Hydraulics::set_state`]), where it
//! decelerates the piston with a chamber pressure above p_s.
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
//!
//! # `compressible` fidelity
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
//! rises again; neither is modelled: the floor simply stops the fall). Friction is Coulomb F_l sgn(v) when moving; a piston at rest (or
//! crossing zero speed, or slower than the stiction band) whose net force
//! is within F_l + stiction excess stays stuck. Integrated with RK4 at the
//! fixed step; the floor, the end stops and sticking are applied after each
//! step.
//!
//! # Both fidelities
//!
//! Inelastic end stops at ± `piston_stroke_m`: a piston driven into a stop
//! stays there with v = 0 until the net force pulls it away.

use crate::plant::config::{Fidelity, PlantConfig};
use crate::rig::Rig;

/// Largest h·|∂(dv/dt)/∂v| for which an interval of the `paper` model is
/// taken with one RK4 step; above it the interval is halved.
pub const STIFFNESS_LIMIT: f64 = 0.1;

/// How many times an interval of the `paper` model may be halved before the
/// backward-Euler step takes over (at most 2⁶ = 64 pieces per step).
pub const MAX_HALVINGS: u32 = 6;

/// The hydraulic state. In `paper` fidelity the pressures are not states
/// but follow from Eq. 1's orifice law at the last spool position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HydraulicState {
    /// Piston displacement x from centre, m (Eq. 34's x).
    pub piston_position_m: f64,
    /// Piston velocity v, m/s.
    pub piston_velocity_m_s: f64,
    /// Chamber A pressure (gauge; the side fed from supply for y > 0), Pa.
    pub pressure_a_pa: f64,
    /// Chamber B pressure (gauge), Pa.
    pub pressure_b_pa: f64,
}

/// Constants derived once from the rig and the plant configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Params {
    area_m2: f64,
    supply_pa: f64,
    kq: f64,
    mass_kg: f64,
    friction_n: f64,
    static_load_n: f64,
    stroke_m: f64,
    /// 2 A_a³ / K_q², N·s²/m² times y² (the velocity-squared coefficient).
    drag_coefficient: f64,
    /// K_q √((p_s + P_l/A_a)/2) / A_a: v/y bound for the stiffness estimate.
    ratio_bound_per_s: f64,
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

/// The valve + piston + load of Eq. 1 / Eq. 43 (or its compressible
/// extension), driven by a spool position that the caller prescribes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hydraulics {
    p: Params,
    fidelity: Fidelity,
    internal_step_s: f64,
    x: f64,
    v: f64,
    pa: f64,
    pb: f64,
    spool_m: f64,
}

/// The turbulent orifice law with a C¹ laminar core: sgn(Δp)√|Δp| for
/// |Δp| ≥ Δp_tr, (√Δp_tr/4)(5s − s³), s = Δp/Δp_tr, below.
fn orifice_law(dp: f64, transition_pa: f64, sqrt_transition: f64) -> f64 {
    if dp.abs() >= transition_pa {
        dp.signum() * libm::sqrt(dp.abs())
    } else {
        let s = dp / transition_pa;
        0.25 * sqrt_transition * s * (5.0 - s * s)
    }
}

impl Hydraulics {
    /// The hydraulics of `rig` with `config`, piston at rest at centre; in
    /// `compressible` fidelity the chambers start at the pressures that hold
    /// the static load, p_a,b = (p_s ± P_l/A_a)/2. Both must be valid
    /// ([`Rig::validate`], [`PlantConfig::validate`]);
    /// [`crate::plant::Plant::new`] checks them.
    pub fn new(rig: &Rig, config: &PlantConfig) -> Self {
        let a = rig.piston_area_m2;
        let kq = rig.orifice_coefficient();
        let c = &config.compressible;
        let p = Params {
            area_m2: a,
            supply_pa: rig.supply_pressure_pa,
            kq,
            mass_kg: rig.load_mass_kg,
            friction_n: rig.friction_n,
            static_load_n: rig.static_load_n,
            stroke_m: config.piston_stroke_m,
            drag_coefficient: 2.0 * a * a * a / (kq * kq),
            ratio_bound_per_s: kq
                * libm::sqrt(0.5 * (rig.supply_pressure_pa + rig.static_load_n.abs() / a))
                / a,
            bulk_modulus_pa: c.bulk_modulus_pa,
            line_volume_a_m3: c.line_volume_a_m3,
            line_volume_b_m3: c.line_volume_b_m3,
            leakage: c.leakage_coefficient_m3_s_pa,
            transition_pa: c.laminar_transition_pressure_pa,
            sqrt_transition: libm::sqrt(c.laminar_transition_pressure_pa),
            breakaway_n: rig.friction_n + c.stiction_excess_n,
            stiction_velocity_m_s: c.stiction_velocity_m_s,
            viscous_n_s_m: c.viscous_friction_n_s_m,
        };
        let load_pa = rig.static_load_n / a;
        Hydraulics {
            p,
            fidelity: config.fidelity,
            internal_step_s: config.internal_step_s,
            x: 0.0,
            v: 0.0,
            pa: 0.5 * (rig.supply_pressure_pa + load_pa),
            pb: 0.5 * (rig.supply_pressure_pa - load_pa),
            spool_m: 0.0,
        }
    }

    /// The fidelity being integrated.
    pub fn fidelity(&self) -> Fidelity {
        self.fidelity
    }

    /// The fixed internal step, s.
    pub fn internal_step_s(&self) -> f64 {
        self.internal_step_s
    }

    /// The spool position at the end of the last step, m.
    pub fn spool_m(&self) -> f64 {
        self.spool_m
    }

    /// The current state. In `paper` fidelity the pressures follow from the
    /// orifice law of Eq. 1 (p_a + p_b = p_s, p_a − p_b = load pressure);
    /// they are not limited to [0, p_s] because the incompressible model
    /// knows no cavitation. With the valve closed (y = 0) the load pressure
    /// is taken as the one holding the static load, P_l/A_a.
    pub fn state(&self) -> HydraulicState {
        let (pa, pb) = match self.fidelity {
            Fidelity::Paper => self.paper_pressures(),
            Fidelity::Compressible => (self.pa, self.pb),
        };
        HydraulicState {
            piston_position_m: self.x,
            piston_velocity_m_s: self.v,
            pressure_a_pa: pa,
            pressure_b_pa: pb,
        }
    }

    /// Overwrites the state (e.g. an initial velocity q_B for Eq. 9). The
    /// position is clipped to the end stops and the pressures to ≥ 0; in
    /// `paper` fidelity the pressures are ignored.
    pub fn set_state(&mut self, state: HydraulicState) {
        self.x = state
            .piston_position_m
            .clamp(-self.p.stroke_m, self.p.stroke_m);
        self.v = state.piston_velocity_m_s;
        self.pa = state.pressure_a_pa.max(0.0);
        self.pb = state.pressure_b_pa.max(0.0);
    }

    /// Advances by `dt_s` while the spool moves linearly from
    /// `spool_start_m` to `spool_end_m` (a constant spool when they are
    /// equal; the paper's rectilinear inputs exactly). The interval is cut
    /// into ⌈dt/h⌉ equal steps no longer than the internal step h. A
    /// non-positive or non-finite `dt_s` does nothing.
    pub fn step(&mut self, dt_s: f64, spool_start_m: f64, spool_end_m: f64) {
        if !dt_s.is_finite() || dt_s <= 0.0 {
            return;
        }
        let n = step_count(dt_s, self.internal_step_s);
        let h = dt_s / n as f64;
        let dy = spool_end_m - spool_start_m;
        for i in 0..n {
            let y0 = spool_start_m + dy * (i as f64 / n as f64);
            let y1 = if i + 1 == n {
                spool_end_m
            } else {
                spool_start_m + dy * ((i + 1) as f64 / n as f64)
            };
            self.advance(h, y0, y1);
        }
    }

    /// One step of length `h` (≤ the internal step) with the spool moving
    /// linearly from `y0` to `y1`.
    pub(crate) fn advance(&mut self, h: f64, y0: f64, y1: f64) {
        if h.is_nan() || h <= 0.0 {
            self.spool_m = y1;
            return;
        }
        if y0 * y1 < 0.0 {
            // The valve closes and reopens within the step: split there.
            let crossing = h * y0 / (y0 - y1);
            self.advance_one_sign(crossing, y0, 0.0);
            self.advance_one_sign(h - crossing, 0.0, y1);
        } else {
            self.advance_one_sign(h, y0, y1);
        }
        self.spool_m = y1;
    }

    fn advance_one_sign(&mut self, h: f64, y0: f64, y1: f64) {
        if h <= 0.0 {
            return;
        }
        match self.fidelity {
            Fidelity::Paper => self.paper_interval(h, y0, y1, 0),
            Fidelity::Compressible => self.compressible_rk4(h, y0, y1),
        }
    }

    // ---- end stops -------------------------------------------------------

    /// True when the piston sits at (or beyond) a stop and `force` pushes it
    /// further in.
    fn blocked(&self, x: f64, v: f64, force: f64) -> bool {
        (x >= self.p.stroke_m && v >= 0.0 && force > 0.0)
            || (x <= -self.p.stroke_m && v <= 0.0 && force < 0.0)
    }

    /// Inelastic stops: clip x and kill the velocity into the stop.
    fn apply_stops(&mut self) {
        if self.x >= self.p.stroke_m {
            self.x = self.p.stroke_m;
            self.v = self.v.min(0.0);
        } else if self.x <= -self.p.stroke_m {
            self.x = -self.p.stroke_m;
            self.v = self.v.max(0.0);
        }
    }

    // ---- paper fidelity --------------------------------------------------

    /// dv/dt of Eq. 43 at position x, velocity v, spool y ≠ 0.
    fn paper_acceleration(&self, x: f64, v: f64, y: f64) -> f64 {
        let p = &self.p;
        let sign_y = y.signum();
        let drive = sign_y * p.area_m2 * p.supply_pa - p.static_load_n;
        let drag = p.drag_coefficient * v * v.abs() / (y * y);
        // Coulomb friction against the motion; at rest, against the
        // direction the open valve drives (|drive| > F_l by Rig::validate).
        let friction = if v != 0.0 {
            p.friction_n * v.signum()
        } else {
            p.friction_n * sign_y
        };
        let force = drive - drag - friction;
        if self.blocked(x, v, force) {
            0.0
        } else {
            force / p.mass_kg
        }
    }

    /// h·|∂(dv/dt)/∂v| bounded over the interval.
    fn paper_stiffness(&self, h: f64, y0: f64, y1: f64) -> f64 {
        let y_min = y0.abs().min(y1.abs());
        if y_min == 0.0 {
            return f64::INFINITY;
        }
        let y_max = y0.abs().max(y1.abs());
        let v_bound = self.v.abs().max(self.p.ratio_bound_per_s * y_max);
        h * 2.0 * self.p.drag_coefficient * v_bound / (self.p.mass_kg * y_min * y_min)
    }

    fn paper_interval(&mut self, h: f64, y0: f64, y1: f64, depth: u32) {
        if y0 == 0.0 && y1 == 0.0 {
            // Valve closed throughout: the incompressible oil holds the piston.
            self.x += 0.5 * h * self.v;
            self.v = 0.0;
            return;
        }
        if self.paper_stiffness(h, y0, y1) <= STIFFNESS_LIMIT {
            self.paper_rk4(h, y0, y1);
        } else if depth < MAX_HALVINGS {
            let mid = 0.5 * (y0 + y1);
            self.paper_interval(0.5 * h, y0, mid, depth + 1);
            self.paper_interval(0.5 * h, mid, y1, depth + 1);
        } else {
            self.paper_backward_euler(h, y1);
        }
    }

    fn paper_rk4(&mut self, h: f64, y0: f64, y1: f64) {
        let (x, v) = (self.x, self.v);
        let ym = 0.5 * (y0 + y1);
        let a1 = self.paper_acceleration(x, v, y0);
        let (x2, v2) = (x + 0.5 * h * v, v + 0.5 * h * a1);
        let a2 = self.paper_acceleration(x2, v2, ym);
        let (x3, v3) = (x + 0.5 * h * v2, v + 0.5 * h * a2);
        let a3 = self.paper_acceleration(x3, v3, ym);
        let (x4, v4) = (x + h * v3, v + h * a3);
        let a4 = self.paper_acceleration(x4, v4, y1);
        self.x = x + h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4);
        self.v = v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
        self.apply_stops();
    }

    /// One backward-Euler step of Eq. 43 ending at spool `y1`:
    /// M (v₁ − v₀)/h = sgn(y₁) A p_s − P_l − 2A³ v₁|v₁|/(K_q² y₁²) − F_l sgn(v₁),
    /// solved in closed form.
    fn paper_backward_euler(&mut self, h: f64, y1: f64) {
        let p = self.p;
        let v0 = self.v;
        let v1 = if y1 == 0.0 {
            0.0
        } else {
            let c = p.drag_coefficient / (y1 * y1);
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
        let v1 = if self.blocked(self.x, v1, v1) {
            0.0
        } else {
            v1
        };
        self.x += 0.5 * h * (v0 + v1);
        self.v = v1;
        self.apply_stops();
    }

    /// (p_a, p_b) from p_a + p_b = p_s and the load pressure of Eq. 1.
    fn paper_pressures(&self) -> (f64, f64) {
        let p = &self.p;
        let y = self.spool_m;
        let load_pa = if y == 0.0 {
            p.static_load_n / p.area_m2
        } else {
            y.signum() * p.supply_pa
                - p.drag_coefficient / p.area_m2 * self.v * self.v.abs() / (y * y)
        };
        (0.5 * (p.supply_pa + load_pa), 0.5 * (p.supply_pa - load_pa))
    }

    // ---- compressible fidelity ------------------------------------------

    /// Net force on the piston at rest, excluding friction: A(p_a − p_b) − P_l.
    fn pressure_force(&self, pa: f64, pb: f64) -> f64 {
        self.p.area_m2 * (pa - pb) - self.p.static_load_n
    }

    fn compressible_derivative(&self, s: [f64; 4], y: f64) -> [f64; 4] {
        let p = &self.p;
        let [x, v, pa, pb] = s;
        let g = |dp: f64| orifice_law(dp, p.transition_pa, p.sqrt_transition);
        // Volumes never drop below a sliver of the dead volume, even when an
        // RK4 stage overshoots a stop.
        let va = (p.line_volume_a_m3 + p.area_m2 * (x + p.stroke_m)).max(1e-3 * p.line_volume_a_m3);
        let vb = (p.line_volume_b_m3 + p.area_m2 * (p.stroke_m - x)).max(1e-3 * p.line_volume_b_m3);
        let open_pos = y.max(0.0);
        let open_neg = (-y).max(0.0);
        let q_a = p.kq * (open_pos * g(p.supply_pa - pa) - open_neg * g(pa));
        let q_b = p.kq * (open_neg * g(p.supply_pa - pb) - open_pos * g(pb));
        let leak = p.leakage * (pa - pb);
        let mut dpa = p.bulk_modulus_pa / va * (q_a - p.area_m2 * v - leak);
        let mut dpb = p.bulk_modulus_pa / vb * (q_b + p.area_m2 * v + leak);
        if pa <= 0.0 && dpa < 0.0 {
            dpa = 0.0;
        }
        if pb <= 0.0 && dpb < 0.0 {
            dpb = 0.0;
        }
        let pressure_force = self.pressure_force(pa, pb) - p.viscous_n_s_m * v;
        let force = if v != 0.0 {
            pressure_force - p.friction_n * v.signum()
        } else if pressure_force.abs() <= p.breakaway_n {
            0.0
        } else {
            pressure_force - p.friction_n * pressure_force.signum()
        };
        let accel = if self.blocked(x, v, force) {
            0.0
        } else {
            force / p.mass_kg
        };
        [v, accel, dpa, dpb]
    }

    fn compressible_rk4(&mut self, h: f64, y0: f64, y1: f64) {
        let s = [self.x, self.v, self.pa, self.pb];
        let ym = 0.5 * (y0 + y1);
        let add = |a: [f64; 4], k: [f64; 4], f: f64| {
            [
                a[0] + f * k[0],
                a[1] + f * k[1],
                a[2] + f * k[2],
                a[3] + f * k[3],
            ]
        };
        let k1 = self.compressible_derivative(s, y0);
        let k2 = self.compressible_derivative(add(s, k1, 0.5 * h), ym);
        let k3 = self.compressible_derivative(add(s, k2, 0.5 * h), ym);
        let k4 = self.compressible_derivative(add(s, k3, h), y1);
        let mut next = [0.0; 4];
        for i in 0..4 {
            next[i] = s[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        let v0 = self.v;
        self.x = next[0];
        self.v = next[1];
        self.pa = next[2].max(0.0);
        self.pb = next[3].max(0.0);
        self.apply_stops();
        // Sticking: a piston whose speed crossed zero, or fell into the
        // stiction band, stays put if the pressures cannot break it free.
        let v1 = self.v;
        if v1 != 0.0
            && (v0 * v1 < 0.0 || v1.abs() < self.p.stiction_velocity_m_s)
            && self.pressure_force(self.pa, self.pb).abs() <= self.p.breakaway_n
        {
            self.v = 0.0;
        }
    }
}

/// ⌈dt/h⌉ (at least 1), tolerant of dt being a rounded multiple of h.
pub(crate) fn step_count(dt_s: f64, h_s: f64) -> usize {
    let ratio = dt_s / h_s * (1.0 - 4.0 * f64::EPSILON);
    let n = libm::ceil(ratio);
    if n < 1.0 {
        1
    } else if n > usize::MAX as f64 {
        usize::MAX
    } else {
        n as usize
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

    #[test]
    fn step_count_rounds_up_but_forgives_rounding() {
        assert_eq!(step_count(1.0e-3, 1.0e-5), 100);
        assert_eq!(step_count(1.0e-3 + 1e-9, 1.0e-5), 101);
        assert_eq!(step_count(1.0e-9, 1.0e-5), 1);
        assert_eq!(step_count(3.0e-5, 1.0e-5), 3);
    }

    #[test]
    fn backward_euler_is_exact_on_the_straight_opening_solution() {
        // From rest at y = 0 on a ramp the exact solution is v = Z y with
        // M Z w = A (Δ − 2A²Z²/K_q²) (Eq. 16); backward Euler reproduces it.
        let rig = Rig::FIG11;
        let mut h = Hydraulics::new(&rig, &PlantConfig::DEFAULT);
        let w = 1.2;
        let dt = 1.0e-6;
        h.paper_backward_euler(dt, w * dt);
        let a = rig.piston_area_m2;
        let kq = rig.orifice_coefficient();
        let delta = rig.effective_pressure_pa();
        // 2A³/K_q² Z² + M w Z − A Δ = 0.
        let qa = 2.0 * a * a * a / (kq * kq);
        let z = (-rig.load_mass_kg * w
            + libm::sqrt((rig.load_mass_kg * w).powi(2) + 4.0 * qa * a * delta))
            / (2.0 * qa);
        assert!((h.v / (w * dt) / z - 1.0).abs() < 1e-12);
    }
}
