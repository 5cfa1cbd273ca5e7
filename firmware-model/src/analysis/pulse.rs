//! The response to one trapezoidal half wave of the spool that starts and
//! ends at η = 0: the building block of the sinusoidal analysis (Sec. 3 (3),
//! Fig. 4) and of the dither analysis (Sec. 4, Fig. 6).
//!
//! Because the valve is closed (q = 0) whenever η passes through 0, the
//! response to each half wave is independent of everything before it: the
//! periodic steady state needs no iteration, exactly as in the paper.
//!
//! Time is measured in θ = Ωτ. With that time base Eq. 3 holds with m
//! replaced by mΩ, which is why every result depends on mΩ alone.

use crate::analysis::quadrature::{GaussLegendre, Integrand};

/// The smallest mΩ at which the half-wave analyses (the frequency response
/// of Fig. 5 and the dither of Figs. 7–10) are computed; see
/// [`MAX_M_OMEGA`].
pub const MIN_M_OMEGA: f64 = 1e-12;

/// The largest mΩ at which the half-wave analyses are computed.
///
/// Over [`MIN_M_OMEGA`] ≤ mΩ ≤ `MAX_M_OMEGA` they are tested against the
/// closed-form limits, which they reach at both ends to 1e-10: the massless
/// valve (mΩ → 0, q = √κ η/√2: q₁ = 1/√2, φ₁ = 0, α = 1/√2,
/// β = (y_m/y₀)(π − θ_s)/(2√2 π) = 0.22309) and the heavy piston
/// (mΩ → ∞, m dq/dτ = κ wherever η ≠ 0, so q = κθ/mΩ over each half wave:
/// q₁ mΩ = √(4 + 16/π²) = 2.37089, φ₁ = −atan(2/π) = −32.4816°,
/// α mΩ = 2θ_s/(y_m/y₀) = 2.24861, β mΩ = π/2). Beyond the range the
/// results equal those limits to far more digits than are printed, and the
/// closed forms of the segments lose accuracy from about mΩ = 1e50 (their
/// intermediate U grows as (mΩ)²).
pub const MAX_M_OMEGA: f64 = 1e12;

/// Whether mΩ is a finite number in [`MIN_M_OMEGA`, `MAX_M_OMEGA`].
pub fn m_omega_in_range(m_omega: f64) -> bool {
    (MIN_M_OMEGA..=MAX_M_OMEGA).contains(&m_omega)
}
use crate::analysis::segment::{Line, Segment, SegmentError};

/// Panels of the rise. From q = 0 at η = 0 the response is the straight
/// solution of Eq. 4, linear in θ, so one 12-point panel integrates
/// q·sin θ and q·cos θ to round-off.
const RISE_PANELS: usize = 1;

/// Panels of the flat top: its tanh transient (Eqs. 8–9) is analytic, and
/// four panels reach round-off over Fig. 5's range (checked against 16
/// panels: 1e-15 relative, `docs/performance.md` section 4).
const TOP_PANELS: usize = 4;

/// Geometric levels towards the end of the closing side (down to 2⁻¹⁰ of
/// it); 40 levels gave the same Fig. 5 to 1e-15.
const FALL_LEVELS: u32 = 10;

/// One half wave: η rises at `slope` (per unit θ) from 0 to `peak`, stays
/// there for `plateau_rad`, and falls back to 0 at the same slope
/// (points A–D of Fig. 6 or 0–π of Fig. 4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalfWave {
    /// Height of the half wave, in units of y₀ (> 0).
    pub peak: f64,
    /// |dη/dθ| of both sides (> 0).
    pub slope: f64,
    /// Length of the flat top in θ (≥ 0).
    pub plateau_rad: f64,
}

/// The exact response to one [`HalfWave`]: the three segments of
/// Eqs. 25, 27 and 29 (or 35–40 with an offset).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalfWaveResponse {
    /// Opening side, from q = 0 (Eq. 4 / Eq. 25).
    pub rise: Segment,
    /// Flat top (Eq. 8 / Eq. 27).
    pub top: Segment,
    /// Closing side, ending at q = 0 (Eq. 11 / Eq. 29).
    pub fall: Segment,
}

impl HalfWave {
    /// θ-length of each side.
    pub fn side_rad(&self) -> f64 {
        self.peak / self.slope
    }

    /// θ-length of the whole half wave.
    pub fn length_rad(&self) -> f64 {
        2.0 * self.side_rad() + self.plateau_rad
    }

    /// Solves the response for the normalized parameter `m_omega` = mΩ and
    /// load ratio λ (Eq. 45; the sign of the load relative to η is the
    /// caller's: pass −λ for a half wave on the η < 0 side mirrored to η > 0).
    pub fn respond(&self, m_omega: f64, load_ratio: f64) -> Result<HalfWaveResponse, SegmentError> {
        let side = self.side_rad();
        let rise = Segment::solve(
            m_omega,
            load_ratio,
            Line {
                eta0: 0.0,
                nu: self.slope,
                duration: side,
            },
            0.0,
        )?;
        let top = Segment::solve(
            m_omega,
            load_ratio,
            Line {
                eta0: self.peak,
                nu: 0.0,
                duration: self.plateau_rad,
            },
            rise.q_end(),
        )?;
        let fall = Segment::solve(
            m_omega,
            load_ratio,
            Line {
                eta0: self.peak,
                nu: -self.slope,
                duration: side,
            },
            top.q_end(),
        )?;
        Ok(HalfWaveResponse { rise, top, fall })
    }
}

impl HalfWaveResponse {
    /// θ at which each segment starts: [rise, top, fall, end].
    pub fn boundaries_rad(&self) -> [f64; 4] {
        let a = self.rise.line().duration;
        let b = a + self.top.line().duration;
        [0.0, a, b, b + self.fall.line().duration]
    }

    /// q at θ from the start of the half wave (0 outside it).
    pub fn q(&self, theta_rad: f64) -> f64 {
        let [_, b1, b2, b3] = self.boundaries_rad();
        if theta_rad < 0.0 || theta_rad > b3 {
            0.0
        } else if theta_rad <= b1 {
            self.rise.q(theta_rad)
        } else if theta_rad <= b2 {
            self.top.q(theta_rad - b1)
        } else {
            self.fall.q(theta_rad - b2)
        }
    }

    /// Displacement ∫ q dθ over each segment (closed form):
    /// [rise, top, fall], in units of y₀ with θ as the time base.
    pub fn displacements(&self) -> [f64; 3] {
        [
            self.rise.displacement_end(),
            self.top.displacement_end(),
            self.fall.displacement_end(),
        ]
    }

    /// ∫ q(θ) g(θ) dθ over the half wave by 12-point Gauss–Legendre
    /// quadrature: one panel on the rise, [`TOP_PANELS`] on the top,
    /// [`FALL_LEVELS`] panels graded towards the end of the closing side
    /// where q ∝ τ₂(1 + cτ₂^φ). `g` may return several weights at once
    /// ([`crate::analysis::quadrature::Two`]): q is evaluated once per node.
    pub(crate) fn integrate_weighted<T: Integrand>(
        &self,
        rule: &GaussLegendre<12>,
        mut g: impl FnMut(f64) -> T,
    ) -> T {
        let [_, b1, b2, b3] = self.boundaries_rad();
        let rise = rule.integrate_panels(0.0, b1, RISE_PANELS, |t| g(t) * self.rise.q(t));
        let top = rule.integrate_panels(b1, b2, TOP_PANELS, |t| g(t) * self.top.q(t - b1));
        let fall =
            rule.integrate_graded_to_end(b2, b3, FALL_LEVELS, |t| g(t) * self.fall.q(t - b2));
        rise + top + fall
    }
}
