//! Dither superimposed on the spool (Sec. 4, Eqs. 34–42, Figs. 6–8).
//!
//! The spool moves as a constant offset y_d plus a dither y₀ sin ωt, and the
//! dither is replaced by the optimal trapezoid of [`crate::analysis::trapezoid`]
//! (height y_m = 0.962 617 y₀, sides θ_s = 62.009 88°; Fig. 6). With
//! r = y_d/y_m (the "offset ratio" of Fig. 7) the spool is positive from A to
//! D and negative from D to G:
//!
//! | half | peak (units of y₀) | each side (θ) | plateau (θ) |
//! |---|---|---|---|
//! | A–D, η > 0 | (1 + r) y_m/y₀ | θ_s (1 + r) | π − 2θ_s |
//! | D–G, η < 0 | (1 − r) y_m/y₀ | θ_s (1 − r) | π − 2θ_s |
//!
//! Both sides have the trapezoid's slope (y_m/y₀)/θ_s, so the two halves
//! together last 2π. Because η passes through 0 twice per period and the
//! closed valve stops the piston (q = 0), each half is the
//! [`HalfWave`] of [`crate::analysis::pulse`] solved from rest, and the periodic state
//! needs no iteration. (For |r| > 1 the spool never closes and this no
//! longer holds; such offsets are rejected.)
//!
//! **Normalization.** y₀ is the reference displacement of Eq. 2 and time is
//! θ = Ωτ, in which Eq. 3 holds with m replaced by mΩ (Eq. 26). The
//! normalized displacement over one piece is ξ = ∫ q dτ (Eq. 34) and one
//! dither period is τ_T = 2π/Ω, so a piece contributes
//! ζ = ξ/τ_T = (1/2π) ∫ q dθ to the average velocity.
//!
//! **The three pieces of A–D** (Eq. 41: ζ = ζ_A + ζ_B + ζ_C), all in closed
//! form from [`crate::analysis::segment::Segment::displacement`]:
//!
//! * ζ_A (A–B, Eq. 35): the straight solution of Eq. 4 from η = 0,
//!   ζ_A = (y_m/y₀)²/(16π) · mΩ (φ − 1)(1 + r)², φ = √(1 + 8θ_s²/(y_m/y₀)²/(mΩ)²);
//! * ζ_B (B–C, Eq. 36): the log-cosh integral of Eq. 8 from q_B of Eq. 37;
//! * ζ_C (C–D): the paper integrates Eq. 38 numerically; the closing
//!   solution's displacement is an incomplete beta function
//!   ([`crate::analysis::beta_integral`]), evaluated here by series.
//!   [`Dither::zeta_c_by_quadrature`] takes the paper's route (Gauss–Legendre
//!   on panels, the last graded towards D) and a test shows both agree.
//!
//! The negative half D–G is the positive one with −r (mirrored to η > 0),
//! which is how the paper reads it off Fig. 7. The average velocity over one
//! period is q_T = ζ(r) − ζ(−r); it is odd in r and, for mΩ → 0, equal to
//! (y_d/y₀)/√2 exactly (the massless valve is linear on average).
//!
//! **DC gain α** (Fig. 8). The paper finds q_T ∝ y_d/y_m for small offsets
//! and calls the factor α with q_T = α y_d/y₀ (Eqs. 42, 46). Here α is
//! *defined* as the slope dq_T/d(y_d/y₀) at y_d = 0, computed by the
//! symmetric difference [q_T(δ) − q_T(−δ)]/2δ (which, q_T being odd, is
//! q_T(δ)/δ) with one Richardson step, (4 D(δ/2) − D(δ))/3, δ =
//! [`SLOPE_STEP`]: the truncation error is O(δ⁴) ≈ 1e-12 and tests show the
//! result unchanged to 1e-10 when δ is halved. α → 1/√2 as mΩ → 0.
//!
//! **Printed constants** (Eqs. 35–40). They are functions of θ_s and
//! y_m/y₀ ([`Dither::printed_constants`]); recomputed from the exact optimum
//! they differ from the print by 1e-5 … 4.9e-4 relative: the dither
//! constants 0.018433, 0.073727, 0.036864 and 2.1587 of Eqs. 35–36 follow
//! from the printed y_m/y₀ = 0.96254 (computed 0.018435, 0.073739,
//! 0.036869, 2.158357 from 0.962617), and Eqs. 36/40's 1.4361 is a slip that
//! neither value gives (computed 1.435403; 1.4357 from the printed Eq. 23).
//! Eq. 38 is printed twice: the second "(38)", the constant C₃, is Eq. 39.
//! C₃ of Eq. 39 carries the factor (1 + y_d/y_m)^(−ψ) that Eq. 12's
//! (η₀/ν)^(−ψ) becomes in units of θ_s; the code keeps U_C = C₃ τ₂C^φ
//! instead (see [`crate::analysis::segment`]), which is algebraically the same.

use core::f64::consts::{PI, SQRT_2};

use thiserror::Error;

use crate::analysis::normalize::Normalization;
use crate::analysis::pulse::{
    m_omega_in_range, HalfWave, HalfWaveResponse, MAX_M_OMEGA, MIN_M_OMEGA,
};
use crate::analysis::quadrature::GaussLegendre;
use crate::analysis::segment::SegmentError;
use crate::analysis::trapezoid::{Trapezoid, PRINTED_HEIGHT_RATIO, PRINTED_RAMP_ANGLE_DEG};
use crate::rig::Rig;

/// The step δ of the symmetric differences that give α and β (in units of
/// y_d/y₀ and of λ). With one Richardson step the truncation error is
/// O(δ⁴) ≈ 1e-12; the rounding error of ζ (≈ 1e-16) divided by δ stays
/// below 1e-12 as well.
pub const SLOPE_STEP: f64 = 1.0e-3;

/// Why a dither quantity cannot be computed. Each variant names the value.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum DitherError {
    /// mΩ must lie in [`MIN_M_OMEGA`, `MAX_M_OMEGA`].
    #[error("m_omega = {m_omega} must be a finite number in [{MIN_M_OMEGA:e}, {MAX_M_OMEGA:e}]")]
    InvalidMOmega {
        /// The rejected mΩ.
        m_omega: f64,
    },
    /// |y_d/y_m| must not exceed 1: beyond it the spool no longer closes
    /// once per half period, and the half waves are no longer independent.
    #[error(
        "offset ratio y_d/y_m = {offset_ratio} must be a finite number with |y_d/y_m| <= 1 \
         (the spool must pass through zero in every dither period)"
    )]
    OffsetRatioOutOfRange {
        /// The rejected y_d/y_m.
        offset_ratio: f64,
    },
    /// |λ| must be < 1 (Eq. 45).
    #[error("load ratio lambda = {load_ratio} must be a finite number with |lambda| < 1 (Eq. 45)")]
    LoadRatioOutOfRange {
        /// The rejected λ.
        load_ratio: f64,
    },
    /// The dither amplitude y₀ must be finite and > 0, m.
    #[error("dither amplitude y0 = {amplitude_m} m must be a finite number > 0")]
    InvalidAmplitude {
        /// The rejected y₀, m.
        amplitude_m: f64,
    },
    /// The dither angular frequency ω must be finite and > 0, rad/s.
    #[error(
        "dither angular frequency omega = {frequency_rad_s} rad/s must be a finite number > 0"
    )]
    InvalidFrequency {
        /// The rejected ω, rad/s.
        frequency_rad_s: f64,
    },
    /// A segment could not be solved (cannot happen for valid arguments).
    #[error(transparent)]
    Segment(#[from] SegmentError),
}

/// The contributions of the three straight ranges of one half wave to the
/// average velocity (Eqs. 35, 36, 41): ζ = displacement / τ_T.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Zeta {
    /// ζ_A, opening side A–B (Eq. 35).
    pub zeta_a: f64,
    /// ζ_B, plateau B–C (Eq. 36).
    pub zeta_b: f64,
    /// ζ_C, closing side C–D (Eqs. 38–40).
    pub zeta_c: f64,
}

impl Zeta {
    /// ζ = ζ_A + ζ_B + ζ_C (Eq. 41).
    pub fn total(&self) -> f64 {
        self.zeta_a + self.zeta_b + self.zeta_c
    }
}

/// A printed constant of Eqs. 35–40 beside its recomputed value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DitherConstant {
    /// Where it appears and what it is.
    pub what: &'static str,
    /// As printed.
    pub printed: f64,
    /// From the exact optimal trapezoid (θ_s = 62.009 88°, y_m/y₀ = 0.962 617).
    pub computed: f64,
    /// From the paper's own Eq. 23 (θ_s = 62°0′20″, y_m/y₀ = 0.96254).
    pub from_printed_eq23: f64,
}

impl DitherConstant {
    /// (computed − printed) / printed.
    pub fn relative_difference(&self) -> f64 {
        (self.computed - self.printed) / self.printed
    }
}

/// The constants of Eqs. 35–40 as functions of θ_s and y_m/y₀.
fn constant_values(ramp_angle_rad: f64, h: f64) -> [f64; 9] {
    let ts = ramp_angle_rad;
    [
        h * h / (16.0 * PI),
        8.0 * ts * ts / (h * h),
        h * h / (4.0 * PI),
        SQRT_2 * (PI - 2.0 * ts) / h,
        SQRT_2 / h,
        h * h / (8.0 * PI),
        2.0 / (h * h),
        h * h / (4.0 * ts),
        h / SQRT_2,
    ]
}

const CONSTANT_NAMES: [(&str, f64); 9] = [
    ("Eq. 35: (y_m/y0)^2 / (16 pi)", 0.018_433),
    ("Eqs. 35-40 psi: 8 theta_s^2 / (y_m/y0)^2", 10.111),
    ("Eq. 36: (y_m/y0)^2 / (4 pi)", 0.073_727),
    ("Eqs. 36, 40: sqrt2 (pi - 2 theta_s) / (y_m/y0)", 1.4361),
    ("Eqs. 36, 40: sqrt2 / (y_m/y0)", 1.4693),
    ("Eq. 36: (y_m/y0)^2 / (8 pi)", 0.036_864),
    ("Eq. 36: 2 / (y_m/y0)^2", 2.1587),
    ("Eqs. 37-39: (y_m/y0)^2 / (4 theta_s)", 0.214_05),
    ("Eq. 40: (y_m/y0) / sqrt2", 0.680_62),
];

/// The dither analysis for the optimal trapezoid; holds the trapezoid and
/// the quadrature rule of the cross-check so that a sweep builds them once.
#[derive(Debug, Clone, Copy)]
pub struct Dither {
    trapezoid: Trapezoid,
    rule: GaussLegendre<12>,
}

impl Default for Dither {
    fn default() -> Self {
        Self::new()
    }
}

fn check_m_omega(m_omega: f64) -> Result<(), DitherError> {
    if m_omega_in_range(m_omega) {
        Ok(())
    } else {
        Err(DitherError::InvalidMOmega { m_omega })
    }
}

/// Checks a dither's amplitude y₀ (m) and angular frequency ω (rad/s):
/// both finite and > 0.
pub(crate) fn check_dither(amplitude_m: f64, frequency_rad_s: f64) -> Result<(), DitherError> {
    if !(amplitude_m.is_finite() && amplitude_m > 0.0) {
        return Err(DitherError::InvalidAmplitude { amplitude_m });
    }
    if !(frequency_rad_s.is_finite() && frequency_rad_s > 0.0) {
        return Err(DitherError::InvalidFrequency { frequency_rad_s });
    }
    Ok(())
}

fn check_offset_ratio(offset_ratio: f64) -> Result<(), DitherError> {
    if offset_ratio.is_finite() && libm::fabs(offset_ratio) <= 1.0 {
        Ok(())
    } else {
        Err(DitherError::OffsetRatioOutOfRange { offset_ratio })
    }
}

fn check_load_ratio(load_ratio: f64) -> Result<(), DitherError> {
    if load_ratio.is_finite() && libm::fabs(load_ratio) < 1.0 {
        Ok(())
    } else {
        Err(DitherError::LoadRatioOutOfRange { load_ratio })
    }
}

/// The slope at 0 of an odd function f by the symmetric difference
/// f(δ)/δ = [f(δ) − f(−δ)]/2δ with one Richardson step (error O(δ⁴)).
pub(crate) fn odd_slope_at_zero(
    step: f64,
    mut f: impl FnMut(f64) -> Result<f64, DitherError>,
) -> Result<f64, DitherError> {
    let coarse = f(step)? / step;
    let half = 0.5 * step;
    let fine = f(half)? / half;
    Ok((4.0 * fine - coarse) / 3.0)
}

impl Dither {
    /// For the optimal trapezoid of Eq. 23 (as computed, not as printed).
    pub fn new() -> Self {
        Dither {
            trapezoid: Trapezoid::optimal(),
            rule: GaussLegendre::new(),
        }
    }

    /// For a trapezoid of another shape: the dither whose spool motion the
    /// pilot rounds into a trapezoid with other sides than the optimum
    /// (see `control::dither_signal`).
    pub fn with_trapezoid(trapezoid: Trapezoid) -> Self {
        Dither {
            trapezoid,
            rule: GaussLegendre::new(),
        }
    }

    /// The trapezoid that stands for the dither sinusoid.
    pub fn trapezoid(&self) -> Trapezoid {
        self.trapezoid
    }

    /// y_d/y₀ for an offset ratio r = y_d/y_m.
    pub fn offset_over_amplitude(&self, offset_ratio: f64) -> f64 {
        offset_ratio * self.trapezoid.height_ratio
    }

    /// The positive half wave A–D of Fig. 6 for r = y_d/y_m: peak
    /// (1 + r) y_m/y₀, sides θ_s (1 + r), plateau π − 2θ_s. With −r it is
    /// the negative half D–G mirrored to η > 0.
    pub fn half_wave(&self, offset_ratio: f64) -> Result<HalfWave, DitherError> {
        check_offset_ratio(offset_ratio)?;
        let (ts, h) = (self.trapezoid.ramp_angle_rad, self.trapezoid.height_ratio);
        Ok(HalfWave {
            peak: (1.0 + offset_ratio) * h,
            slope: h / ts,
            plateau_rad: PI - 2.0 * ts,
        })
    }

    /// The exact response over the half wave of [`Dither::half_wave`] at
    /// mΩ, in θ, with the load ratio λ as seen by that half (κ = 1 − λ; see
    /// [`crate::analysis::static_load`] for the sign of the negative half).
    pub fn respond(
        &self,
        m_omega: f64,
        offset_ratio: f64,
        load_ratio: f64,
    ) -> Result<HalfWaveResponse, DitherError> {
        check_m_omega(m_omega)?;
        check_load_ratio(load_ratio)?;
        let wave = self.half_wave(offset_ratio)?;
        Ok(wave.respond(m_omega, load_ratio)?)
    }

    /// ζ_A, ζ_B, ζ_C of the half wave A–D without load (Eqs. 35–41, Fig. 7).
    pub fn zeta(&self, m_omega: f64, offset_ratio: f64) -> Result<Zeta, DitherError> {
        self.zeta_loaded(m_omega, offset_ratio, 0.0)
    }

    /// ζ_A, ζ_B, ζ_C of the half wave A–D under the load ratio λ of that
    /// half (Eqs. 43–45), from the closed-form displacements.
    pub fn zeta_loaded(
        &self,
        m_omega: f64,
        offset_ratio: f64,
        load_ratio: f64,
    ) -> Result<Zeta, DitherError> {
        let response = self.respond(m_omega, offset_ratio, load_ratio)?;
        let [a, b, c] = response.displacements();
        let period = 2.0 * PI;
        Ok(Zeta {
            zeta_a: a / period,
            zeta_b: b / period,
            zeta_c: c / period,
        })
    }

    /// ζ_C by the paper's route: Gauss–Legendre quadrature of q of the
    /// closing solution (Eq. 38) over C–D, on 64 equal panels of which the
    /// last is graded towards D, where q ∝ τ₂ (1 + c τ₂^φ). A cross-check of
    /// the closed form (they agree to 1e-12, test).
    pub fn zeta_c_by_quadrature(
        &self,
        m_omega: f64,
        offset_ratio: f64,
        load_ratio: f64,
    ) -> Result<f64, DitherError> {
        let response = self.respond(m_omega, offset_ratio, load_ratio)?;
        let side = response.fall.line().duration;
        // For small mΩ (φ in the hundreds) the decay of the initial
        // condition is a thin layer at C, which one graded panel does not
        // resolve: 64 equal panels, the last graded towards D.
        let panels = 64;
        let width = side / panels as f64;
        let fall = |t: f64| response.fall.q(t);
        let last = width * (panels - 1) as f64;
        let integral = self.rule.integrate_panels(0.0, last, panels - 1, fall)
            + self.rule.integrate_graded_to_end(last, side, 40, fall);
        Ok(integral / (2.0 * PI))
    }

    /// The average velocity over one dither period under the load ratio λ
    /// (Sec. 4, Figs. 7, 9): q_T(r, λ) = ζ(r, λ) − ζ(−r, −λ), r = y_d/y_m,
    /// in units of K_q y₀ √Δ / A_a; without load (λ = 0) q_T = ζ(r) − ζ(−r).
    /// The negative half D–G is solved mirrored to η > 0, where the load
    /// acts with the other sign (see [`crate::analysis::static_load`]).
    pub fn average_velocity(
        &self,
        m_omega: f64,
        offset_ratio: f64,
        load_ratio: f64,
    ) -> Result<f64, DitherError> {
        let positive = self.zeta_loaded(m_omega, offset_ratio, load_ratio)?;
        let negative = self.zeta_loaded(m_omega, -offset_ratio, -load_ratio)?;
        Ok(positive.total() - negative.total())
    }

    /// The DC gain α(mΩ) of Fig. 8: dq_T/d(y_d/y₀) at y_d = 0, by a
    /// symmetric difference with a Richardson step (see the module doc).
    pub fn alpha(&self, m_omega: f64) -> Result<f64, DitherError> {
        check_m_omega(m_omega)?;
        let h = self.trapezoid.height_ratio;
        odd_slope_at_zero(SLOPE_STEP, |x| self.average_velocity(m_omega, x / h, 0.0))
    }

    /// The actual average piston velocity (m/s) of `rig` for a dither of
    /// amplitude `amplitude_m` (y₀) and angular frequency `frequency_rad_s`
    /// about the offset `offset_m` (y_d), exactly: q_T at the dither's mΩ
    /// and the rig's static load ratio, scaled by K_q y₀ √Δ/A_a.
    /// For small offsets this is Eq. 42, [`eq42_velocity_m_s`].
    pub fn average_velocity_m_s(
        &self,
        rig: &Rig,
        amplitude_m: f64,
        frequency_rad_s: f64,
        offset_m: f64,
    ) -> Result<f64, DitherError> {
        check_dither(amplitude_m, frequency_rad_s)?;
        let n = Normalization::new(rig, amplitude_m);
        let m_omega = n.m_omega_from_rad_s(frequency_rad_s);
        let offset_ratio = offset_m / (amplitude_m * self.trapezoid.height_ratio);
        let q_t = self.average_velocity(m_omega, offset_ratio, rig.load_ratio())?;
        Ok(n.velocity_from_q(q_t))
    }

    /// The printed constants of Eqs. 35–40 beside their values recomputed
    /// from the exact optimal trapezoid and from the printed Eq. 23.
    pub fn printed_constants(&self) -> [DitherConstant; 9] {
        let computed = constant_values(self.trapezoid.ramp_angle_rad, self.trapezoid.height_ratio);
        let printed = constant_values(PRINTED_RAMP_ANGLE_DEG.to_radians(), PRINTED_HEIGHT_RATIO);
        let mut out = [DitherConstant {
            what: "",
            printed: 0.0,
            computed: 0.0,
            from_printed_eq23: 0.0,
        }; 9];
        for (i, slot) in out.iter_mut().enumerate() {
            *slot = DitherConstant {
                what: CONSTANT_NAMES[i].0,
                printed: CONSTANT_NAMES[i].1,
                computed: computed[i],
                from_printed_eq23: printed[i],
            };
        }
        out
    }
}

/// The average piston velocity of Eq. 42, v_T = α K_q y_d √Δ / A_a (m/s),
/// for the DC gain `alpha` and the offset `offset_m` (y_d): the linear law
/// that holds for small offsets.
pub fn eq42_velocity_m_s(rig: &Rig, alpha: f64, offset_m: f64) -> f64 {
    alpha * rig.tau_per_second() * offset_m
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::FRAC_1_SQRT_2;

    #[test]
    fn half_waves_fill_one_period() {
        let d = Dither::new();
        for r in [0.0, 0.3, -0.7, 1.0] {
            let pos = d.half_wave(r).unwrap();
            let neg = d.half_wave(-r).unwrap();
            assert!((pos.length_rad() + neg.length_rad() - 2.0 * PI).abs() < 1e-14);
            let ts = d.trapezoid().ramp_angle_rad;
            assert!((pos.side_rad() - ts * (1.0 + r)).abs() < 1e-14);
        }
    }

    #[test]
    fn zeta_a_and_zeta_b_are_eqs_35_and_36_with_computed_constants() {
        let d = Dither::new();
        let [c35, c_psi, c36a, c_top, c_q, c36b, c36c, c37, _] =
            constant_values(d.trapezoid().ramp_angle_rad, d.trapezoid().height_ratio);
        for (m_omega, r) in [(0.3, 0.2), (3.0, -0.4), (20.0, 0.6)] {
            let z = d.zeta(m_omega, r).unwrap();
            let c = 1.0 + r;
            let psi = libm::sqrt(1.0 + c_psi / (m_omega * m_omega));
            let zeta_a = c35 * m_omega * (psi - 1.0) * c * c;
            assert!((z.zeta_a / zeta_a - 1.0).abs() < 1e-12, "{z:?} {zeta_a}");
            let q_b = c37 * m_omega * (psi - 1.0) * c;
            let zeta_b = c36a
                * m_omega
                * c
                * c
                * libm::log(libm::cosh(
                    c_top / (m_omega * c) + libm::atanh(c_q * q_b / c),
                ))
                + c36b * m_omega * c * c * libm::log(1.0 - c36c * (q_b / c) * (q_b / c));
            assert!((z.zeta_b / zeta_b - 1.0).abs() < 1e-10, "{z:?} {zeta_b}");
        }
    }

    #[test]
    fn zeta_c_closed_form_equals_the_papers_quadrature() {
        let d = Dither::new();
        for m_omega in [0.01, 0.1, 1.0, 5.0, 100.0] {
            for r in [-0.8, 0.0, 0.5] {
                for load in [0.0, 0.6, -0.6] {
                    let closed = d.zeta_loaded(m_omega, r, load).unwrap().zeta_c;
                    let quad = d.zeta_c_by_quadrature(m_omega, r, load).unwrap();
                    assert!(
                        (closed - quad).abs() <= 1e-12 * closed.abs().max(1e-3),
                        "mOmega {m_omega} r {r} lambda {load}: {closed} vs {quad}"
                    );
                }
            }
        }
    }

    #[test]
    fn massless_limit_is_linear() {
        let d = Dither::new();
        let h = d.trapezoid().height_ratio;
        for r in [0.1, 0.5, 0.9] {
            let q_t = d.average_velocity(1e-4, r, 0.0).unwrap();
            assert!((q_t / (r * h) - FRAC_1_SQRT_2).abs() < 1e-3, "{q_t}");
        }
        assert!((d.alpha(1e-4).unwrap() - FRAC_1_SQRT_2).abs() < 1e-3);
    }

    #[test]
    fn the_range_ends_meet_the_closed_form_limits() {
        // mΩ → 0: q_T = (y_d/y₀)/√2, α = 1/√2, β = (y_m/y₀)(π − θ_s)/(2√2 π).
        // mΩ → ∞: q = θ/mΩ over halves of length π ± 2θ_s r, so
        // q_T = 2θ_s r/mΩ, α = 2θ_s/((y_m/y₀) mΩ), β = π/(2mΩ).
        use crate::analysis::static_load::beta;
        let d = Dither::new();
        let (ts, h) = (d.trapezoid().ramp_angle_rad, d.trapezoid().height_ratio);
        let close = |a: f64, b: f64| (a / b - 1.0).abs() < 1e-10;
        assert!(close(d.alpha(MIN_M_OMEGA).unwrap(), FRAC_1_SQRT_2));
        let z0 = h * (PI - ts) / (2.0 * SQRT_2 * PI);
        assert!(close(beta(&d, MIN_M_OMEGA).unwrap(), z0));
        let m = MAX_M_OMEGA;
        assert!(close(d.alpha(m).unwrap(), 2.0 * ts / (h * m)));
        assert!(close(beta(&d, m).unwrap(), PI / (2.0 * m)));
        assert!(close(
            d.average_velocity(m, 0.4, 0.0).unwrap(),
            2.0 * ts * 0.4 / m
        ));
        for bad in [MIN_M_OMEGA * 0.99, MAX_M_OMEGA * 1.01, 1e300] {
            assert!(matches!(
                d.alpha(bad),
                Err(DitherError::InvalidMOmega { .. })
            ));
        }
    }

    #[test]
    fn alpha_does_not_depend_on_the_step() {
        let d = Dither::new();
        let h = d.trapezoid().height_ratio;
        for m_omega in [0.01, 1.0, 10.0, 100.0] {
            let a = d.alpha(m_omega).unwrap();
            let b = odd_slope_at_zero(0.5 * SLOPE_STEP, |x| {
                d.average_velocity(m_omega, x / h, 0.0)
            })
            .unwrap();
            assert!((a - b).abs() < 1e-10 * a, "{m_omega}: {a} vs {b}");
        }
    }

    #[test]
    fn average_velocity_is_odd_and_rejects_bad_input() {
        let d = Dither::new();
        let a = d.average_velocity(2.0, 0.4, 0.0).unwrap();
        let b = d.average_velocity(2.0, -0.4, 0.0).unwrap();
        assert_eq!(a, -b);
        assert!(matches!(
            d.zeta(2.0, 1.5),
            Err(DitherError::OffsetRatioOutOfRange { .. })
        ));
        assert!(matches!(
            d.zeta(-2.0, 0.0),
            Err(DitherError::InvalidMOmega { .. })
        ));
        assert!(matches!(
            d.zeta_loaded(2.0, 0.0, 1.0),
            Err(DitherError::LoadRatioOutOfRange { .. })
        ));
    }

    #[test]
    fn eq42_is_the_small_offset_limit_of_the_exact_velocity() {
        let d = Dither::new();
        let rig = Rig::FIG11;
        let y0 = 0.1e-3;
        let n = Normalization::new(&rig, y0);
        let omega = n.rad_s_from_m_omega(3.0);
        let offset = 1e-4 * y0;
        let exact = d.average_velocity_m_s(&rig, y0, omega, offset).unwrap();
        let linear = eq42_velocity_m_s(&rig, d.alpha(3.0).unwrap(), offset);
        assert!((exact / linear - 1.0).abs() < 1e-6, "{exact} {linear}");
    }

    #[test]
    fn printed_constants_are_near_the_print() {
        for c in Dither::new().printed_constants() {
            assert!(c.relative_difference().abs() < 5e-4, "{c:?}");
        }
    }
}
