//! Frequency response of the valve by the trapezoid method
//! (Sec. 3 (3), Eqs. 24–33, Figs. 4–5).
//!
//! The sinusoidal spool motion y₀ sin θ is replaced by the optimal trapezoid
//! ([`crate::analysis::trapezoid`]); the exact response to each straight range
//! (Eqs. 25, 27, 29) gives q(θ) over a half period, and its Fourier
//! fundamental q₁ sin(θ + φ₁) is the valve's gain and phase. Both depend on
//! mΩ only (Eq. 26).

use core::f64::consts::{FRAC_1_SQRT_2, PI};

use thiserror::Error;

use crate::analysis::pulse::{
    m_omega_in_range, HalfWave, HalfWaveResponse, MAX_M_OMEGA, MIN_M_OMEGA,
};
use crate::analysis::quadrature::{GaussLegendre, Two};
use crate::analysis::segment::SegmentError;
use crate::analysis::trapezoid::Trapezoid;

/// Why a frequency response point cannot be computed.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum FrequencyResponseError {
    /// mΩ must lie in [`MIN_M_OMEGA`, `MAX_M_OMEGA`].
    #[error("m_omega = {m_omega} must be a finite number in [{MIN_M_OMEGA:e}, {MAX_M_OMEGA:e}]")]
    InvalidMOmega {
        /// The rejected mΩ.
        m_omega: f64,
    },
    /// A trapezoid's side θ_s must lie in (0, π/2].
    #[error("ramp angle theta_s = {ramp_angle_rad} rad must be a finite number in (0, pi/2]")]
    InvalidRampAngle {
        /// The rejected θ_s, rad.
        ramp_angle_rad: f64,
    },
    /// A segment could not be solved (cannot happen for valid mΩ).
    #[error(transparent)]
    Segment(#[from] SegmentError),
}

/// One point of Fig. 5.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrequencyPoint {
    /// mΩ of Eq. 26.
    pub m_omega: f64,
    /// q₁, the fundamental amplitude of q per unit input amplitude y₀.
    pub gain: f64,
    /// φ₁, the phase of the fundamental relative to the input, rad
    /// (negative: lag).
    pub phase_rad: f64,
}

/// The half wave 0 ≤ θ ≤ π of the optimal trapezoid (Fig. 3).
pub fn sine_half_wave(trapezoid: &Trapezoid) -> HalfWave {
    HalfWave {
        peak: trapezoid.height_ratio,
        slope: trapezoid.height_ratio / trapezoid.ramp_angle_rad,
        plateau_rad: PI - 2.0 * trapezoid.ramp_angle_rad,
    }
}

/// Computes frequency response points; holds the trapezoid and the
/// quadrature rule so that a sweep builds them once.
#[derive(Debug, Clone, Copy)]
pub struct FrequencyResponse {
    half_wave: HalfWave,
    rule: GaussLegendre<12>,
}

impl FrequencyResponse {
    /// For the optimal trapezoid of Eq. 23.
    pub fn new() -> Self {
        FrequencyResponse {
            half_wave: sine_half_wave(&Trapezoid::optimal()),
            rule: GaussLegendre::new(),
        }
    }

    /// For the trapezoid with sides of θ_s = `ramp_angle_rad` whose
    /// fundamental is y₀ (height y₀ · [`crate::analysis::trapezoid::height_ratio`],
    /// Eq. 20): the spool motion a rectangular current pulse train gives
    /// through a pilot that slews at a fixed rate (θ_s = ω y_m / slew), as on
    /// a rig whose pilot pressure cannot be set for the optimal θ_s of
    /// Eq. 23. q₁ and φ₁ stay per unit y₀ and depend on mΩ and θ_s.
    pub fn with_ramp_angle(ramp_angle_rad: f64) -> Result<Self, FrequencyResponseError> {
        if !(ramp_angle_rad > 0.0 && ramp_angle_rad <= PI / 2.0) {
            return Err(FrequencyResponseError::InvalidRampAngle { ramp_angle_rad });
        }
        let trapezoid = Trapezoid {
            ramp_angle_rad,
            height_ratio: crate::analysis::trapezoid::height_ratio(ramp_angle_rad),
        };
        Ok(FrequencyResponse {
            half_wave: sine_half_wave(&trapezoid),
            rule: GaussLegendre::new(),
        })
    }

    /// The exact response over one half period at mΩ (Fig. 4).
    pub fn half_period(&self, m_omega: f64) -> Result<HalfWaveResponse, FrequencyResponseError> {
        if !m_omega_in_range(m_omega) {
            return Err(FrequencyResponseError::InvalidMOmega { m_omega });
        }
        Ok(self.half_wave.respond(m_omega, 0.0)?)
    }

    /// q₁ and φ₁ at mΩ (Fig. 5). The response is half-wave antisymmetric,
    /// so the fundamental's coefficients are (2/π)∫₀^π q (sin θ, cos θ) dθ.
    pub fn point(&self, m_omega: f64) -> Result<FrequencyPoint, FrequencyResponseError> {
        let response = self.half_period(m_omega)?;
        // One pass: q once per node, both weights (sin θ, cos θ) at once.
        let Two(sin_part, cos_part) = response.integrate_weighted(&self.rule, |t| {
            let (sin, cos) = libm::sincos(t);
            Two(sin, cos)
        });
        let (a1, b1) = (2.0 / PI * sin_part, 2.0 / PI * cos_part);
        Ok(FrequencyPoint {
            m_omega,
            gain: libm::hypot(a1, b1),
            phase_rad: libm::atan2(b1, a1),
        })
    }

    /// q₁ and φ₁ at mΩ with a static load λ (Eqs. 43–45): the half wave
    /// on η > 0 meets κ = 1 − λ, the one on η < 0 (mirrored) κ = 1 + λ, so
    /// the response is no longer half-wave antisymmetric and the
    /// fundamental's coefficients are (1/π) of the sum of both halves'
    /// ∫₀^π q (sin θ, cos θ) dθ. The mean velocity (the drift against the
    /// load) is not part of the fundamental. λ = 0 is [`Self::point`].
    pub fn point_with_load(
        &self,
        m_omega: f64,
        load_ratio: f64,
    ) -> Result<FrequencyPoint, FrequencyResponseError> {
        if !m_omega_in_range(m_omega) {
            return Err(FrequencyResponseError::InvalidMOmega { m_omega });
        }
        let weights = |t: f64| {
            let (sin, cos) = libm::sincos(t);
            Two(sin, cos)
        };
        let plus = self.half_wave.respond(m_omega, load_ratio)?;
        let minus = self.half_wave.respond(m_omega, -load_ratio)?;
        let Two(s1, c1) = plus.integrate_weighted(&self.rule, weights);
        let Two(s2, c2) = minus.integrate_weighted(&self.rule, weights);
        let (a1, b1) = ((s1 + s2) / PI, (c1 + c2) / PI);
        Ok(FrequencyPoint {
            m_omega,
            gain: libm::hypot(a1, b1),
            phase_rad: libm::atan2(b1, a1),
        })
    }

    /// The mΩ at which q₁ has fallen 3 dB below its low-frequency limit
    /// 1/√2, i.e. q₁ = 1/2: q₁ falls monotonically with mΩ, so the root
    /// of q₁ − 1/2 in log mΩ over [0.1, 100] is found by the Illinois
    /// variant of false position (about a dozen points, where bisection to
    /// the same precision takes 60).
    pub fn minus_3db_m_omega(&self) -> Result<f64, FrequencyResponseError> {
        let target = FRAC_1_SQRT_2 * FRAC_1_SQRT_2;
        let f = |x: f64| -> Result<f64, FrequencyResponseError> {
            Ok(self.point(libm::exp(x))?.gain - target)
        };
        let (mut lo, mut hi) = (libm::log(0.1), libm::log(100.0));
        // The residuals at the bracket's ends as computed (`r_*`), and as
        // Illinois weights them for the next secant (`f_*`).
        let (mut r_lo, mut r_hi) = (f(lo)?, f(hi)?);
        let (mut f_lo, mut f_hi) = (r_lo, r_hi);
        let mut last_side = 0i8;
        for _ in 0..100 {
            let x = hi - f_hi * (hi - lo) / (f_hi - f_lo);
            if !(x > lo && x < hi) || hi - lo <= 1e-15 * libm::fabs(hi) {
                break;
            }
            let fx = f(x)?;
            if fx == 0.0 {
                return Ok(libm::exp(x));
            }
            if (fx > 0.0) == (f_lo > 0.0) {
                lo = x;
                (r_lo, f_lo) = (fx, fx);
                if last_side == -1 {
                    f_hi *= 0.5;
                }
                last_side = -1;
            } else {
                hi = x;
                (r_hi, f_hi) = (fx, fx);
                if last_side == 1 {
                    f_lo *= 0.5;
                }
                last_side = 1;
            }
        }
        // The end of the bracket with the smaller residual.
        let x = if libm::fabs(r_lo) <= libm::fabs(r_hi) {
            lo
        } else {
            hi
        };
        Ok(libm::exp(x))
    }
}

impl Default for FrequencyResponse {
    fn default() -> Self {
        Self::new()
    }
}

/// Gain of the equivalent first-order transfer function of Eq. 33 at mΩ:
/// (1/√2) / √(1 + (mΩ/3)²), −3 dB at mΩ = 3 by construction.
pub fn eq33_gain(m_omega: f64) -> f64 {
    let x = m_omega / 3.0;
    FRAC_1_SQRT_2 / libm::sqrt(1.0 + x * x)
}

/// Phase of Eq. 33 at mΩ, rad: −atan(mΩ/3).
pub fn eq33_phase_rad(m_omega: f64) -> f64 {
    -libm::atan(m_omega / 3.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn with_ramp_angle_is_the_optimal_one_at_eq_23_and_checks_its_angle() {
        let optimal = Trapezoid::optimal();
        let a = FrequencyResponse::new().point(2.0).unwrap();
        let b = FrequencyResponse::with_ramp_angle(optimal.ramp_angle_rad)
            .unwrap()
            .point(2.0)
            .unwrap();
        assert!((a.gain - b.gain).abs() < 1e-12 && (a.phase_rad - b.phase_rad).abs() < 1e-12);
        // Massless (low mOmega), q = eta/sqrt(2) whatever the shape, and
        // eta's fundamental is y0 for every theta_s (Eq. 20): q1 -> 1/sqrt(2).
        let steep = FrequencyResponse::with_ramp_angle(0.05).unwrap();
        let p = steep.point(1e-4).unwrap();
        assert!((p.gain - FRAC_1_SQRT_2).abs() < 1e-3, "{p:?}");
        for bad in [0.0, -0.1, 1.6, f64::NAN] {
            assert!(matches!(
                FrequencyResponse::with_ramp_angle(bad),
                Err(FrequencyResponseError::InvalidRampAngle { .. })
            ));
        }
    }

    #[test]
    fn a_static_load_averages_the_two_half_waves() {
        let fr = FrequencyResponse::new();
        let a = fr.point(1.5).unwrap();
        let b = fr.point_with_load(1.5, 0.0).unwrap();
        assert!((a.gain - b.gain).abs() < 1e-14 && (a.phase_rad - b.phase_rad).abs() < 1e-14);
        // Massless: q = sqrt(kappa) eta/sqrt(2) on each side, so q1 is the
        // mean of sqrt(1 - lambda) and sqrt(1 + lambda) over sqrt(2).
        let lambda = 0.4;
        let p = fr.point_with_load(1e-6, lambda).unwrap();
        let expected = 0.5 * (libm::sqrt(1.0 - lambda) + libm::sqrt(1.0 + lambda)) * FRAC_1_SQRT_2;
        assert!((p.gain - expected).abs() < 1e-5, "{p:?} vs {expected}");
        assert!(fr.point_with_load(1.0, 1.0).is_err());
    }

    #[test]
    fn low_frequency_limit_is_one_over_root_two_in_phase() {
        let fr = FrequencyResponse::new();
        let p = fr.point(1e-3).unwrap();
        assert!((p.gain - FRAC_1_SQRT_2).abs() < 1e-3, "{p:?}");
        assert!(p.phase_rad.abs() < 1e-3, "{p:?}");
    }

    #[test]
    fn gain_falls_and_lag_grows_with_m_omega() {
        let fr = FrequencyResponse::new();
        let mut last = fr.point(0.05).unwrap();
        for m_omega in [0.1, 0.3, 1.0, 3.0, 10.0, 30.0] {
            let p = fr.point(m_omega).unwrap();
            assert!(
                p.gain < last.gain && p.phase_rad < last.phase_rad,
                "{p:?} after {last:?}"
            );
            last = p;
        }
    }

    #[test]
    fn quadrature_is_converged() {
        // Same point with a much finer rule on every panel.
        let fr = FrequencyResponse::new();
        for m_omega in [0.1, 3.0, 20.0] {
            let p = fr.point(m_omega).unwrap();
            let response = fr.half_period(m_omega).unwrap();
            let fine = GaussLegendre::<12>::new();
            let [_, b1, b2, b3] = response.boundaries_rad();
            let f = |g: fn(f64) -> f64| {
                fine.integrate_panels(0.0, b1, 64, |t| response.rise.q(t) * g(t))
                    + fine.integrate_panels(b1, b2, 256, |t| response.top.q(t - b1) * g(t))
                    + fine.integrate_graded_to_end(b2, b3, 40, |t| response.fall.q(t - b2) * g(t))
            };
            let (a1, b1c) = (2.0 / PI * f(libm::sin), 2.0 / PI * f(libm::cos));
            assert!((libm::hypot(a1, b1c) - p.gain).abs() < 1e-12 * p.gain);
        }
    }

    #[test]
    fn the_range_ends_meet_the_closed_form_limits() {
        // mΩ → ∞: q = θ/mΩ on (0, π), a sawtooth whose fundamental has
        // (a₁, b₁) = (2, −4/π)/mΩ. mΩ → 0: q = η/√2 of the trapezoid,
        // a₁ = (2/π)(1/√2) ∫₀^π η sin θ dθ = 4 (y_m/y₀) sin θ_s/(√2 π θ_s), b₁ = 0.
        let fr = FrequencyResponse::new();
        let heavy = fr.point(MAX_M_OMEGA).unwrap();
        let gain = libm::sqrt(4.0 + 16.0 / (PI * PI)) / MAX_M_OMEGA;
        assert!((heavy.gain / gain - 1.0).abs() < 1e-11, "{heavy:?}");
        assert!(
            (heavy.phase_rad + libm::atan(2.0 / PI)).abs() < 1e-11,
            "{heavy:?}"
        );
        let light = fr.point(MIN_M_OMEGA).unwrap();
        let t = Trapezoid::optimal();
        let (ts, h) = (t.ramp_angle_rad, t.height_ratio);
        let gain = 4.0 * h * libm::sin(ts) / (core::f64::consts::SQRT_2 * PI * ts);
        assert!((light.gain / gain - 1.0).abs() < 1e-11, "{light:?} {gain}");
        assert!(light.phase_rad.abs() < 1e-11, "{light:?}");
    }

    #[test]
    fn rejects_bad_m_omega() {
        let fr = FrequencyResponse::new();
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e-13, 1.1e12, 1e300] {
            assert!(matches!(
                fr.point(bad),
                Err(FrequencyResponseError::InvalidMOmega { .. })
            ));
        }
    }
}
