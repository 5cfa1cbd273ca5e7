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
//!
//! The step is bound by latency, not by instructions: each of the four
//! stages waits on the previous one's pressures, through a square root per
//! open edge. So the right-hand side is inlined into the step, which edges
//! are open is settled once a step and K_q y once a stage, and each stage
//! carries the drops across the open edges (p_s − p_a or p_a, p_b or
//! p_s − p_b) as well as the pressures, stepping them with the part that
//! does not wait on the orifice (the piston's flow A_a v and the leak)
//! summed while the square root is taken: between one stage's drop and the
//! next only √, a product and a sum remain. Both β/V share one division
//! (β V_b/(V_a V_b)); 1/M_l and 1/Δp_tr are precomputed. The same RK4 to
//! round-off (within 5e-15 of p_s over a second of six drives).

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
    /// V_a with the piston at centre, V_a0 + A_a x_max, m³.
    volume_a_centre_m3: f64,
    /// V_b with the piston at centre, V_b0 + A_a x_max, m³.
    volume_b_centre_m3: f64,
    /// The least V_a an RK4 stage may see, 1e-3 V_a0, m³.
    volume_a_floor_m3: f64,
    /// The least V_b an RK4 stage may see, 1e-3 V_b0, m³.
    volume_b_floor_m3: f64,
    leakage: f64,
    transition_pa: f64,
    /// 1/Δp_tr, 1/Pa.
    inverse_transition: f64,
    /// √Δp_tr/4, √Pa.
    quarter_sqrt_transition: f64,
    /// 1/M_l, 1/kg.
    inverse_mass: f64,
    breakaway_n: f64,
    stiction_velocity_m_s: f64,
    viscous_n_s_m: f64,
}

impl CompressibleHydraulics {
    /// The model of `rig` with `config` (both valid), piston at rest at
    /// centre, the chambers at the pressures that hold the static load,
    /// p_a,b = (p_s ± P_l/A_a)/2.
    pub fn new(rig: &Rig, config: &PlantConfig) -> Self {
        let c = &config.compressible;
        let load_pa = rig.static_load_n / rig.piston_area_m2;
        let stroke_m = config.piston_stroke_m;
        CompressibleHydraulics {
            piston: Piston::new(rig, config),
            pa: 0.5 * (rig.supply_pressure_pa + load_pa),
            pb: 0.5 * (rig.supply_pressure_pa - load_pa),
            bulk_modulus_pa: c.bulk_modulus_pa,
            volume_a_centre_m3: c.line_volume_a_m3 + rig.piston_area_m2 * stroke_m,
            volume_b_centre_m3: c.line_volume_b_m3 + rig.piston_area_m2 * stroke_m,
            volume_a_floor_m3: 1e-3 * c.line_volume_a_m3,
            volume_b_floor_m3: 1e-3 * c.line_volume_b_m3,
            leakage: c.leakage_coefficient_m3_s_pa,
            transition_pa: c.laminar_transition_pressure_pa,
            inverse_transition: 1.0 / c.laminar_transition_pressure_pa,
            quarter_sqrt_transition: 0.25 * libm::sqrt(c.laminar_transition_pressure_pa),
            inverse_mass: 1.0 / rig.load_mass_kg,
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

    /// One RK4 stage: the right-hand side k at the stage state `at` with
    /// the spool at y, where `SUPPLY_TO_A` says which edges y opens (y > 0:
    /// supply to A and B to tank; else the other two) and `ky` =
    /// K_q y, and the next stage's state `from` + f k. The state carries,
    /// besides (x, v, p_a, p_b), the pressure drops across the two open
    /// edges (Δ_a, Δ_b): (p_s − p_a, p_b) for y > 0, (p_a, p_s − p_b) for
    /// y < 0, each stepped by ∓f dp/dt like the pressure it follows.
    ///
    /// Arranged for a short chain from one stage to the next (the four
    /// stages wait on one another through the orifices' square roots): the
    /// next Δ is (Δ⁰ ∓ f β/V (A_a v + C_l (p_a − p_b))) ± f β/V K_q y g(Δ),
    /// the first term summed while the square root is taken, so that only
    /// √, a product and a sum lie between one stage's Δ and the next; both
    /// β/V share one division (β V_b/(V_a V_b) = β/V_a); 1/M_l and 1/Δp_tr
    /// are precomputed.
    #[inline(always)]
    fn stage<const SUPPLY_TO_A: bool>(
        &self,
        at: &Stage,
        ky: f64,
        from: &Stage,
        f: f64,
    ) -> ([f64; 4], Stage) {
        let p = &self.piston;
        let [x, v, pa, pb] = at.s;
        // Volumes never drop below a sliver of the dead volume, even when an
        // RK4 stage overshoots a stop.
        let va = at_least(
            self.volume_a_centre_m3 + p.area_m2 * x,
            self.volume_a_floor_m3,
        );
        let vb = at_least(
            self.volume_b_centre_m3 - p.area_m2 * x,
            self.volume_b_floor_m3,
        );
        let stiffness = self.bulk_modulus_pa / (va * vb);
        let (stiff_a, stiff_b) = (stiffness * vb, stiffness * va);
        // Only the two edges the spool opens pass oil (the other two terms
        // are 0 × g; skipping them halves the square roots): Q_PA − Q_AT =
        // K_q y g(Δ_a), with Δ_a = p_s − p_a for y > 0 and p_a for y < 0
        // (then K_q y < 0), and Q_PB − Q_BT = −K_q y g(Δ_b).

        // dΔ/dt = ∓ dp/dt: the sign of each drop against its pressure.
        let (sign_a, sign_b) = if SUPPLY_TO_A {
            (-1.0, 1.0)
        } else {
            (1.0, -1.0)
        };
        // A_a v + C_l (p_a − p_b): what the piston and the seal take from A
        // and give to B.
        let out_of_a = p.area_m2 * v + self.leakage * (pa - pb);
        let (fa, fb) = (f * stiff_a, f * stiff_b);
        let (fa_ky, fb_ky) = (fa * ky, fb * ky);
        let (g_a, fa_ky_g_a) = self.orifice_flow(at.drop[0], fa_ky);
        let (g_b, fb_ky_g_b) = self.orifice_flow(at.drop[1], fb_ky);
        let rate_a = ky * g_a - out_of_a;
        let rate_b = -ky * g_b + out_of_a;
        // The cavitation floor: a chamber at 0 does not fall further.
        let (dpa, pa_next, drop_a_next) = if pa <= 0.0 && rate_a < 0.0 {
            (0.0, from.s[2], from.drop[0])
        } else {
            let pa_base = from.s[2] - fa * out_of_a;
            let drop_base = from.drop[0] - sign_a * fa * out_of_a;
            (
                stiff_a * rate_a,
                pa_base + fa_ky_g_a,
                drop_base + sign_a * fa_ky_g_a,
            )
        };
        let (dpb, pb_next, drop_b_next) = if pb <= 0.0 && rate_b < 0.0 {
            (0.0, from.s[3], from.drop[1])
        } else {
            let pb_base = from.s[3] + fb * out_of_a;
            let drop_base = from.drop[1] + sign_b * fb * out_of_a;
            (
                stiff_b * rate_b,
                pb_base - fb_ky_g_b,
                drop_base - sign_b * fb_ky_g_b,
            )
        };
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
            force * self.inverse_mass
        };
        let next = Stage {
            s: [from.s[0] + f * v, from.s[1] + f * accel, pa_next, pb_next],
            drop: [drop_a_next, drop_b_next],
        };
        ([v, accel, dpa, dpb], next)
    }

    /// The turbulent orifice law with a C¹ laminar core, g(Δp) =
    /// sgn(Δp)√|Δp| for |Δp| ≥ Δp_tr, (√Δp_tr/4)(5s − s³), s = Δp/Δp_tr,
    /// below, and c g(Δp). sgn(Δp)√|Δp| is bit for bit (Δp ≠ 0 there)
    /// without `signum`'s NaN test. The product is formed as √|Δp| times c
    /// with Δp's sign, which is c g(Δp) to the bit (multiplying by ±1 is
    /// exact, and a product's sign is its factors' signs combined): the sign
    /// is applied to c while the root is taken, so that only the root and
    /// one product stand between one RK4 stage's pressure drop and the next.
    #[inline(always)]
    fn orifice_flow(&self, dp: f64, c: f64) -> (f64, f64) {
        if dp.abs() >= self.transition_pa {
            let root = libm::sqrt(dp.abs());
            (root.copysign(dp), root * (c * 1.0f64.copysign(dp)))
        } else {
            let s = dp * self.inverse_transition;
            let g = self.quarter_sqrt_transition * s * (5.0 - s * s);
            (g, c * g)
        }
    }

    /// One RK4 step of length `h` > 0 with the spool moving linearly from
    /// `y0` to `y1` (one sign, or 0); then the cavitation floor, the end
    /// stops and sticking.
    pub(super) fn advance_one_sign(&mut self, h: f64, y0: f64, y1: f64) {
        // A closed valve (y = 0 throughout) passes K_q · 0 · g = 0 either
        // way.
        if y0 + y1 > 0.0 {
            self.rk4::<true>(h, y0, y1);
        } else {
            self.rk4::<false>(h, y0, y1);
        }
    }

    /// [`CompressibleHydraulics::advance_one_sign`] with the open edges
    /// known (see [`CompressibleHydraulics::stage`]).
    fn rk4<const SUPPLY_TO_A: bool>(&mut self, h: f64, y0: f64, y1: f64) {
        let s = [self.piston.x, self.piston.v, self.pa, self.pb];
        let ym = 0.5 * (y0 + y1);
        let kq = self.piston.kq;
        let s0 = Stage {
            s,
            drop: if SUPPLY_TO_A {
                [self.piston.supply_pa - self.pa, self.pb]
            } else {
                [self.pa, self.piston.supply_pa - self.pb]
            },
        };
        let half = 0.5 * h;
        let (k1, s1) = self.stage::<SUPPLY_TO_A>(&s0, kq * y0, &s0, half);
        let (k2, s2) = self.stage::<SUPPLY_TO_A>(&s1, kq * ym, &s0, half);
        let (k3, s3) = self.stage::<SUPPLY_TO_A>(&s2, kq * ym, &s0, h);
        // The step's end, s + h/6 (k1 + 2 k2 + 2 k3) + h/6 k4, is the last
        // stage's "next" from the first three terms: summed before k4 is
        // known, so that k4 reaches the new state (and the next step's
        // drops) as any stage reaches the next.
        // (The drops it also carries are not used: the next step takes
        // them from the pressures after the cavitation floor.)
        let sixth = h * (1.0 / 6.0);
        let mut partial = s0;
        for i in 0..4 {
            partial.s[i] = s[i] + sixth * (k1[i] + 2.0 * (k2[i] + k3[i]));
        }
        let (_, end) = self.stage::<SUPPLY_TO_A>(&s3, kq * y1, &partial, sixth);
        let next = end.s;
        let v0 = self.piston.v;
        self.piston.x = next[0];
        self.piston.v = next[1];
        self.pa = at_least(next[2], 0.0);
        self.pb = at_least(next[3], 0.0);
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

/// max(value, floor) as one `maxsd`: `floor` for a NaN `value`, as
/// `f64::max` gives, without its NaN test on both operands.
#[inline(always)]
fn at_least(value: f64, floor: f64) -> f64 {
    if value > floor {
        value
    } else {
        floor
    }
}

/// An RK4 stage's state: (x, v, p_a, p_b) and the pressure drops across
/// the two open edges (see [`CompressibleHydraulics::stage`]).
#[derive(Debug, Clone, Copy)]
struct Stage {
    s: [f64; 4],
    drop: [f64; 2],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orifice_law_is_c1_at_the_transition() {
        let m = CompressibleHydraulics::new(&Rig::FIG11, &PlantConfig::DEFAULT);
        let d = 1.0e4;
        assert_eq!(m.transition_pa, d);
        let g = |dp: f64| m.orifice_flow(dp, 1.0).0;
        let below = g(d * (1.0 - 1e-9));
        let above = g(d * (1.0 + 1e-9));
        assert!((below - above).abs() < 1e-6);
        let slope = |x: f64| (g(x + 1e-3) - g(x - 1e-3)) / 2e-3;
        assert!((slope(d - 1.0) - slope(d + 1.0)).abs() / slope(d + 1.0) < 1e-3);
        assert_eq!(g(-4.0e6), -2.0e3);
        assert_eq!(g(0.0), 0.0);
    }
}
