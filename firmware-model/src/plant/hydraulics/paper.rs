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
//! **Integration: the exact segment solutions.** Within a step the spool
//! moves on a straight line (the pilot's path is a polyline, and each step
//! is split where y changes sign), which is exactly the input of the
//! paper's closed forms: each piece is solved with
//! [`crate::analysis::segment::Segment`] (Eqs. 4–12, with the static load
//! of Eqs. 43–44) in the normalization of Eq. 2 about the spool stroke.
//! The velocity at the end of the piece is the closed form
//! ([`Segment::end`]: φ's power once, as an `exp2` of a `log1p`); the
//! displacement is the closed form too wherever that is cheap: for a spool
//! at rest (log-cosh), and for Eqs. 5 and 11 wherever U stays a decade or
//! more from 1 and changes by a factor e or more over the piece (the same
//! integral as a geometric series in U or 1/U from its values at the ends,
//! a few terms: every piece near spool null). Otherwise it is the two-point
//! Hermite rule exact for septics from the closed-form velocity at both
//! ends and Eq. 43's acceleration and its next two derivatives there,
//! checked against the quintic rule on the same values, which costs no
//! evaluation of the closed form inside the piece; and where the piece
//! holds a boundary layer (see [`QUADRATURE_AGREEMENT`]), the closed form
//! by the incomplete beta series, several times dearer. Nothing here depends on the stiffness of Eq. 43 near y = 0
//! (∂(dv/dt)/∂v = −4 A_a³ |v| / (M_l K_q² y²): a local time constant of
//! ≈ 8.8 s/m · |y| for the default rig, 9 ns at 1 nm), so a spool held near
//! null costs what a moving one does. A closed valve (y = 0) holds the
//! piston: v = 0 there.
//!
//! **In batches.** Each piece's solution waits on the one before only
//! through the piston's velocity; the rest (the line's constants, the
//! straight solutions, φ and the end's `log1p` and `exp2`) needs only the
//! spool's path. So [`PaperHydraulics::advance_batch`] prepares a whole
//! batch first ([`Segment::prepare_batch`]), where the processor overlaps
//! the pieces, and then finishes them in turn ([`Prepared::solve`]): the
//! same arithmetic as one piece after the other, to the bit, in half the
//! time near spool null (docs/performance.md, section 5).
//!
//! **Outside Eq. 3's domain** (a piston moving against the opened valve,
//! reachable only through [`super::Hydraulics::set_state`]) the segment
//! solutions do not apply; the piece is then integrated as before: classical
//! RK4, halved where h times that rate exceeds [`STIFFNESS_LIMIT`], up to
//! [`MAX_HALVINGS`] times, then one backward-Euler step solved in closed
//! form (a quadratic in v), which is L-stable and exact on the straight
//! solutions v ∝ y (Eqs. 4, 10, 16).

use super::piston::Piston;
use super::HydraulicState;
use super::BATCH_PIECES;
use crate::analysis::segment::{Line, Prepared, Segment};
use crate::plant::config::PlantConfig;
use crate::rig::Rig;

/// Largest h·|∂(dv/dt)/∂v| for which an interval of the `paper` model is
/// taken with one RK4 step outside Eq. 3's domain; above it the interval is
/// halved.
pub const STIFFNESS_LIMIT: f64 = 0.1;

/// How many times an interval of the `paper` model may be halved before the
/// backward-Euler step takes over (at most 2⁶ = 64 pieces per step).
pub const MAX_HALVINGS: u32 = 6;

/// Largest relative difference between the two-point quintic Hermite rule
/// (velocity, acceleration and jerk at both ends) and the septic one (the
/// third derivative too) for which the septic value is taken as a piece's
/// displacement. The difference bounds the septic rule's error: by a factor
/// (hλ)²/252 on a mode relaxing at rate λ over the piece length h, and
/// about equals it where hλ ≫ 1 (both rules then diverge). Measured
/// against the closed form on every piece of `hil-sim bench`'s drives, the
/// accepted displacements were within 2.2e-8 (near null, whose pieces now
/// take the series of [`Segment::end`]) and 7.8e-10 (moving spool) of it,
/// where the five-point rule that this replaced (Simpson against a Hermite
/// rule with the velocity in the middle, at 1e-7) accepted 5.2e-8 and
/// 1.1e-9. A larger difference means a boundary layer within the piece
/// (the velocity relaxing onto Eq. 4's or Eq. 10's straight solution
/// faster than the piece is long, as near spool null), and the
/// displacement is then the closed form.
pub const QUADRATURE_AGREEMENT: f64 = 1e-7;

/// Largest relative difference of the two rules of [`QUADRATURE_AGREEMENT`]
/// on a whole piece for which its two halves are tried (the differences
/// fall with the sixth power of the length) before the closed form.
pub const SPLIT_AGREEMENT: f64 = 1e-5;

/// ∫₀ʰ v dt by the two-point Hermite rules from the velocities `v0`, `v1`
/// and their first three derivatives `d0`, `d1` at the ends: (septic,
/// quintic).
fn hermite(h: f64, v0: f64, d0: [f64; 3], v1: f64, d1: [f64; 3]) -> (f64, f64) {
    let [a0, j0, s0] = d0;
    let [a1, j1, s1] = d1;
    let (h2, h3) = (h * h, h * h * h);
    let trapezoid = 0.5 * h * (v0 + v1);
    let quintic = trapezoid + h2 / 10.0 * (a0 - a1) + h3 / 120.0 * (j0 + j1);
    let septic = trapezoid
        + 3.0 * h2 / 28.0 * (a0 - a1)
        + h3 / 84.0 * (j0 + j1)
        + h2 * h2 / 1680.0 * (s0 - s1);
    (septic, quintic)
}

/// The valve + piston + load of Eq. 1 / Eq. 43 with incompressible oil.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperHydraulics {
    piston: Piston,
    /// 2 A_a³ / K_q², N·s²/m² times y² (the velocity-squared coefficient).
    drag_coefficient: f64,
    /// K_q √((p_s + P_l/A_a)/2) / A_a: v/y bound for the stiffness estimate.
    ratio_bound_per_s: f64,
    /// The normalization of Eq. 2 about y₀ = the spool stroke.
    eq2: Eq2,
}

/// The constants of Eq. 2's normalization that the segment solutions need
/// (y₀ = the spool stroke, Δ = p_s − F_l/A_a).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Eq2 {
    /// y₀, m.
    y0_m: f64,
    /// dτ/dt = K_q √Δ / A_a, 1/s.
    tau_per_s: f64,
    /// K_q y₀ √Δ / A_a: piston speed per unit q, m/s.
    velocity_scale_m_s: f64,
    /// 1/y₀ and 1/(K_q y₀ √Δ / A_a): the normalization as products
    /// (a division each would stand in every piece's chain).
    per_y0_m: f64,
    per_velocity_scale_s_m: f64,
    /// m = K_q² y₀ M_l / A_a³.
    m: f64,
    /// λ = (P_l/A_a)/Δ (Eq. 45).
    load_ratio: f64,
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
            eq2: {
                let tau_per_s = rig.tau_per_second();
                let y0_m = rig.spool_stroke_m;
                Eq2 {
                    y0_m,
                    tau_per_s,
                    velocity_scale_m_s: tau_per_s * y0_m,
                    per_y0_m: 1.0 / y0_m,
                    per_velocity_scale_s_m: 1.0 / (tau_per_s * y0_m),
                    m: kq * kq * y0_m * rig.load_mass_kg / (a * a * a),
                    load_ratio: rig.load_ratio(),
                }
            },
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
        let prepared = Segment::prepare(self.eq2.m, self.eq2.load_ratio, self.line(h, y0, y1));
        self.finish(h, y0, y1, prepared.ok().as_ref());
    }

    /// [`PaperHydraulics::advance_one_sign`] on each of `pieces` in turn,
    /// [`BATCH_PIECES`] at a time with all of their exact solutions
    /// prepared first ([`Segment::prepare_batch`]): the preparations need
    /// only the spool's path and not one another, so their chains of
    /// divisions, square root, `log1p` and `exp2` overlap, and what is left
    /// for the pieces in turn is the velocity's chain. The same arithmetic
    /// in another order: the same result to the bit.
    pub(super) fn advance_batch(&mut self, pieces: &[(f64, f64, f64)]) {
        let n = self.eq2;
        for chunk in pieces.chunks(BATCH_PIECES) {
            let mut lines = [Line {
                eta0: 0.0,
                nu: 0.0,
                duration: 0.0,
            }; BATCH_PIECES];
            for (line, &(h, y0, y1)) in lines.iter_mut().zip(chunk) {
                *line = self.line(h, y0, y1);
            }
            let mut prepared = [None; BATCH_PIECES];
            // `chunks` gives at most BATCH_PIECES pieces: the slice is in range.
            Segment::prepare_batch(n.m, n.load_ratio, &lines[..chunk.len()], &mut prepared);
            for (&(h, y0, y1), prepared) in chunk.iter().zip(&prepared) {
                self.finish(h, y0, y1, prepared.as_ref());
            }
        }
    }

    /// The piece from `y0` to `y1` over `h` as a segment's input line in
    /// the normalization of Eq. 2.
    #[inline(always)]
    fn line(&self, h: f64, y0: f64, y1: f64) -> Line {
        let n = self.eq2;
        let duration = h * n.tau_per_s;
        let eta0 = y0 * n.per_y0_m;
        Line {
            eta0,
            nu: (y1 * n.per_y0_m - eta0) / duration,
            duration,
        }
    }

    /// Advances over the piece from `y0` to `y1` over `h` with its
    /// prepared exact solution (`None` where the segment solutions reject
    /// its line).
    #[inline(always)]
    fn finish(&mut self, h: f64, y0: f64, y1: f64, prepared: Option<&Prepared>) {
        // A closed valve throughout, or a state outside Eq. 3: the old way.
        let closed = y0 == 0.0 && y1 == 0.0;
        if closed || !prepared.is_some_and(|p| self.exact_segment(h, y0, y1, p)) {
            // In internal steps: the piece may be longer (a spool at rest).
            let n = super::step_count(h, self.piston.internal_step_s);
            let dy = (y1 - y0) / n as f64;
            for k in 0..n {
                let end = if k + 1 == n {
                    y1
                } else {
                    y0 + dy * (k + 1) as f64
                };
                self.interval(h / n as f64, y0 + dy * k as f64, end, 0);
            }
        }
    }

    /// The piece solved exactly (see the module doc); false, with nothing
    /// changed, when the state lies outside Eq. 3's domain.
    #[inline(always)]
    fn exact_segment(&mut self, h: f64, y0: f64, y1: f64, prepared: &Prepared) -> bool {
        let n = self.eq2;
        let line = prepared.line();
        let duration = line.duration;
        let q0 = self.piston.v * n.per_velocity_scale_s_m;
        let Ok(segment) = prepared.solve(q0) else {
            return false;
        };
        let (q_end, displacement) = segment.end();
        let q1 = if y1 == 0.0 {
            // The valve closes at the end: it holds the piston (the limit
            // of Eq. 11, which rounding would leave a hair above 0).
            0.0
        } else {
            q_end
        };
        let v1 = q1 * n.velocity_scale_m_s;
        let dx = if let Some(xi) = displacement {
            // The closed form at the cost of a few terms (Segment::end): U
            // far from 1 throughout (every piece near spool null).
            xi * n.y0_m
        } else if line.nu == 0.0 || y0 == 0.0 || y1 == 0.0 {
            // Closed forms that cost no more than a quadrature: the log-cosh
            // of Eqs. 8–9 (spool at rest), the polynomial of Eq. 4 (opening
            // from a closed valve); and the closing onto y = 0, where Eq. 43's
            // acceleration is 0/0.
            segment.displacement_end() * n.y0_m
        } else {
            // Values and the first three derivatives (Eq. 43 and its
            // derivatives) at both ends: the two-point septic Hermite rule,
            // checked against the quintic one (two derivatives).
            let v0 = self.piston.v;
            let y_dot = (y1 - y0) / h;
            let d0 = self.free_derivatives(v0, y0, y_dot);
            let d1 = self.free_derivatives(v1, y1, y_dot);
            let (septic, quintic) = hermite(h, v0, d0, v1, d1);
            let difference = libm::fabs(septic - quintic);
            if difference <= QUADRATURE_AGREEMENT * libm::fabs(septic) {
                septic
            } else if difference <= SPLIT_AGREEMENT * libm::fabs(septic) {
                // A mild boundary layer: the same rule on both halves
                // (one closed-form velocity in the middle), each checked
                // the same way, is 64 times closer; else the closed form.
                let v_mid = segment.q(0.5 * duration) * n.velocity_scale_m_s;
                let d_mid = self.free_derivatives(v_mid, 0.5 * (y0 + y1), y_dot);
                let (s_a, q_a) = hermite(0.5 * h, v0, d0, v_mid, d_mid);
                let (s_b, q_b) = hermite(0.5 * h, v_mid, d_mid, v1, d1);
                let agree =
                    |s: f64, q: f64| libm::fabs(s - q) <= QUADRATURE_AGREEMENT * libm::fabs(s);
                if agree(s_a, q_a) && agree(s_b, q_b) {
                    s_a + s_b
                } else {
                    segment.displacement_end() * n.y0_m
                }
            } else {
                // A boundary layer within the piece: the incomplete beta
                // series of Eqs. 5 and 11.
                segment.displacement_end() * n.y0_m
            }
        };
        self.piston.x += dx;
        self.piston.v = v1;
        self.piston.apply_stops();
        true
    }

    /// dv/dt of Eq. 43 and its next two time derivatives for a free piston
    /// (no end stop) at velocity v of the sign of the spool y ≠ 0, which
    /// moves at `y_dot`: friction folded into Δ as in Eq. 1. With
    /// g = c/y² (c = 2A³/K_q², ġ = −2gẏ/y, g̈ = 6gẏ²/y²) and M a = D − g v|v|:
    /// M ȧ = 2g|v| (ẏ v/y − a) and
    /// M ä = −6gẏ² v|v|/y² + 8gẏ |v| a/y − 2g (sgn(v) a² + |v| ȧ).
    fn free_derivatives(&self, v: f64, y: f64, y_dot: f64) -> [f64; 3] {
        let p = &self.piston;
        let drive = y.signum() * (p.area_m2 * p.supply_pa - p.friction_n) - p.static_load_n;
        let g = self.drag_coefficient / (y * y);
        let speed = v.abs();
        let inv_mass = 1.0 / p.mass_kg;
        let rate = y_dot / y;
        let a = (drive - g * v * speed) * inv_mass;
        let jerk = 2.0 * g * speed * (rate * v - a) * inv_mass;
        let snap = (-6.0 * g * rate * rate * v * speed + 8.0 * g * rate * speed * a
            - 2.0 * g * (v.signum() * a * a + speed * jerk))
            * inv_mass;
        [a, jerk, snap]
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
