//! A static load with dither (Sec. 4, Eqs. 43–46, Figs. 9–10).
//!
//! A static load P_l adds −sgn(y) P_l/A_a under the root of Eq. 1 (Eq. 43):
//! with λ = (P_l/A_a)/(p_s − F_l/A_a) (Eq. 45) the pressure difference
//! Δ = p_s − F_l/A_a becomes κΔ with κ = 1 − λ while the spool is positive
//! and κ = 1 + λ while it is negative.
//!
//! **Exact treatment.** Normalizing one half wave with κΔ instead of Δ
//! turns Eq. 43 back into Eq. 3 in q' = q/√κ and τ' = √κ τ, with the same m
//! (m of Eq. 2 has no Δ in it) and the same η. The dither's normalized
//! frequency becomes Ω' = Ω/√κ, which is Eq. 44's (mΩ)' = mΩ/√(1 − λ) and
//! (mΩ)'' = mΩ/√(1 + λ). But **the velocity is rescaled as well as the
//! time base**: ζ is a displacement divided by τ_T = 2π/Ω, and
//! τ_T = τ'_T/√κ, so
//!
//! ```text
//! ζ(r, λ; mΩ) = √κ · ζ(r, 0; mΩ/√κ).
//! ```
//!
//! Reading the ordinates of Fig. 7 at (mΩ)' and (mΩ)'' as Eq. 44 suggests
//! omits the factor √(1 ∓ λ): at mΩ = 5, λ = 0.6, y_d = 0 the exact
//! q_T = −0.1197 while the unscaled reading gives −0.0521 (both from a
//! direct integration of Eq. 43 in `tests/dither_ode.rs`). The code does not rescale by hand: it passes λ to
//! [`crate::analysis::pulse::HalfWave::respond`], whose segments
//! ([`crate::analysis::segment::Segment::solve`]) apply q = √κ q̃, τ = τ̃/√κ with
//! κ = 1 − sgn(η) λ. The negative half D–G is solved mirrored to η > 0, so
//! it is passed −λ (κ = 1 + λ), and
//! q_T(r, λ) = ζ(r, λ) − ζ(−r, −λ)
//! ([`crate::analysis::dither::Dither::average_velocity`]).
//!
//! **Slope β** (Eq. 46, Fig. 10). Near the q_T axis of Fig. 9,
//! q_T ≈ α y_d/y₀ − β λ; β = −∂q_T/∂λ at y_d = 0, λ = 0, computed like α by
//! a symmetric difference (q_T(0, λ) is odd in λ) with one Richardson step.
//! By the identity above β = Z − mΩ Z′ with Z(mΩ) = ζ(0, 0; mΩ), so as
//! mΩ → 0, β → Z(0) = (y_m/y₀)(π − θ_s)/(2√2 π) = 0.2231, and as mΩ → ∞,
//! where q = κθ/mΩ, β → π/(2mΩ) (tests check both limits and
//! `tests/dither_ode.rs` checks β against a direct integration).

use crate::analysis::dither::{odd_slope_at_zero, Dither, DitherError, SLOPE_STEP};

/// β(mΩ) of Eq. 46 and Fig. 10: −∂q_T/∂λ at y_d = 0, λ = 0.
pub fn beta(dither: &Dither, m_omega: f64) -> Result<f64, DitherError> {
    let slope = odd_slope_at_zero(SLOPE_STEP, |load| {
        dither.average_velocity(m_omega, 0.0, load)
    })?;
    Ok(-slope)
}

/// (mΩ)' and (mΩ)'' of Eq. 44: the mΩ at which each half wave is solved in
/// its own normalization (the velocity scale changes too, see the module
/// doc). `load_ratio` must satisfy |λ| < 1.
pub fn eq44_m_omega(m_omega: f64, load_ratio: f64) -> (f64, f64) {
    (
        m_omega / libm::sqrt(1.0 - load_ratio),
        m_omega / libm::sqrt(1.0 + load_ratio),
    )
}

/// The linear law of Eq. 46 near the q_T axis: q_T ≈ α y_d/y₀ − β λ.
pub fn eq46_average_velocity(
    alpha: f64,
    beta: f64,
    offset_over_amplitude: f64,
    load_ratio: f64,
) -> f64 {
    alpha * offset_over_amplitude - beta * load_ratio
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::{PI, SQRT_2};

    /// q_T(r, λ) of the massless valve (mΩ → 0, Eq. 43 with m = 0):
    /// q = √κ η/√2, so each half contributes √κ/(2√2 π) times its area
    /// (1 + r) y_m/y₀ (π − θ_s + θ_s r).
    fn massless_q_t(d: &Dither, r: f64, load: f64) -> f64 {
        let t = d.trapezoid();
        let (ts, h) = (t.ramp_angle_rad, t.height_ratio);
        let half = |r: f64, kappa: f64| {
            libm::sqrt(kappa) * (1.0 + r) * h * (PI - ts + ts * r) / (2.0 * SQRT_2 * PI)
        };
        half(r, 1.0 - load) - half(-r, 1.0 + load)
    }

    /// q_T(r, λ) of the heavy piston (mΩ → ∞): m dq/dτ = κ wherever η ≠ 0,
    /// so q = κ θ/mΩ over each half of length π ± 2θ_s r, and
    /// ζ = κ (π ± 2θ_s r)²/(4π mΩ).
    fn heavy_q_t(d: &Dither, m_omega: f64, r: f64, load: f64) -> f64 {
        let ts = d.trapezoid().ramp_angle_rad;
        let half = |r: f64, kappa: f64| {
            if r == -1.0 {
                return 0.0; // a half wave of height 0: the valve stays closed
            }
            kappa * (PI + 2.0 * ts * r).powi(2) / (4.0 * PI * m_omega)
        };
        half(r, 1.0 - load) - half(-r, 1.0 + load)
    }

    #[test]
    fn loaded_q_t_has_the_closed_form_limits() {
        // The corrections to both limits are O(mΩ²) and O(ln mΩ/mΩ²).
        let d = Dither::new();
        for (r, load) in [(0.0, 0.6), (0.3, -0.4), (-0.5, 0.2), (1.0, 0.9)] {
            let light = d.average_velocity(1e-5, r, load).unwrap();
            let limit = massless_q_t(&d, r, load);
            assert!(
                (light / limit - 1.0).abs() < 1e-9,
                "{r} {load}: {light} {limit}"
            );
            for (m_omega, tolerance) in [(1e5, 5e-8), (1e6, 1e-9)] {
                let heavy = d.average_velocity(m_omega, r, load).unwrap();
                let limit = heavy_q_t(&d, m_omega, r, load);
                assert!(
                    (heavy / limit - 1.0).abs() < tolerance,
                    "{m_omega} {r} {load}: {heavy} {limit}"
                );
            }
        }
    }

    #[test]
    fn beta_has_the_closed_form_limits() {
        // mΩ → 0: −∂/∂λ of the massless q_T(0, λ) = Z(0) (√(1−λ) − √(1+λ))
        // is Z(0) = (y_m/y₀)(π − θ_s)/(2√2 π); mΩ → ∞: −∂/∂λ of
        // −λπ/(2mΩ) is π/(2mΩ).
        let d = Dither::new();
        let t = d.trapezoid();
        let z0 = t.height_ratio * (PI - t.ramp_angle_rad) / (2.0 * SQRT_2 * PI);
        assert!((beta(&d, 1e-5).unwrap() / z0 - 1.0).abs() < 1e-10);
        for (m_omega, tolerance) in [(1e6, 1e-9), (1e7, 1e-11)] {
            let b = beta(&d, m_omega).unwrap();
            assert!(
                (b * m_omega / (PI / 2.0) - 1.0).abs() < tolerance,
                "{m_omega}: {b}"
            );
        }
    }

    #[test]
    fn load_slows_the_piston_and_rejects_bad_ratios() {
        let d = Dither::new();
        let free = d.average_velocity(5.0, 0.4, 0.0).unwrap();
        let loaded = d.average_velocity(5.0, 0.4, 0.4).unwrap();
        assert!(loaded < free && free > 0.0);
        assert!(matches!(
            d.average_velocity(5.0, 0.4, -1.0),
            Err(DitherError::LoadRatioOutOfRange { .. })
        ));
    }
}
