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
//! omits the factor √(1 ∓ λ) (a test here shows the identity; at mΩ = 5,
//! λ = 0.6, y_d = 0 the exact q_T = −0.1197 while the unscaled reading gives
//! −0.0521). The code does not rescale by hand: it passes λ to
//! [`crate::analysis::pulse::HalfWave::respond`], whose segments
//! ([`crate::analysis::segment::Segment::solve`]) apply q = √κ q̃, τ = τ̃/√κ with
//! κ = 1 − sgn(η) λ. The negative half D–G is solved mirrored to η > 0, so
//! it is passed −λ (κ = 1 + λ), and
//! q_T(r, λ) = ζ(r, λ) − ζ(−r, −λ).
//!
//! **Slope β** (Eq. 46, Fig. 10). Near the q_T axis of Fig. 9,
//! q_T ≈ α y_d/y₀ − β λ; β = −∂q_T/∂λ at y_d = 0, λ = 0, computed like α by
//! a symmetric difference (q_T(0, λ) is odd in λ) with one Richardson step.
//! By the identity above β = Z − mΩ Z′ with Z(mΩ) = ζ(0, 0; mΩ), so as
//! mΩ → 0, β → Z(0) = (y_m/y₀)(π − θ_s)/(2√2 π) = 0.2231 (a test checks
//! both).

use crate::analysis::dither::{odd_slope_at_zero, Dither, DitherError, SLOPE_STEP};

/// The average velocity over one dither period under the load ratio λ
/// (Fig. 9): q_T(r, λ) = ζ(r, λ) − ζ(−r, −λ), r = y_d/y_m, in units of
/// K_q y₀ √Δ/A_a.
pub fn average_velocity(
    dither: &Dither,
    m_omega: f64,
    offset_ratio: f64,
    load_ratio: f64,
) -> Result<f64, DitherError> {
    let positive = dither.zeta_loaded(m_omega, offset_ratio, load_ratio)?;
    let negative = dither.zeta_loaded(m_omega, -offset_ratio, -load_ratio)?;
    Ok(positive.total() - negative.total())
}

/// β(mΩ) of Eq. 46 and Fig. 10: −∂q_T/∂λ at y_d = 0, λ = 0.
pub fn beta(dither: &Dither, m_omega: f64) -> Result<f64, DitherError> {
    let slope = odd_slope_at_zero(SLOPE_STEP, |load| {
        average_velocity(dither, m_omega, 0.0, load)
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

    #[test]
    fn load_is_the_rescaling_of_eq_44_with_the_velocity_scaled() {
        let d = Dither::new();
        for (m_omega, r, load) in [(5.0, 0.0, 0.6), (0.5, 0.3, -0.4), (20.0, -0.5, 0.2)] {
            let loaded = d.zeta_loaded(m_omega, r, load).unwrap().total();
            let kappa: f64 = 1.0 - load;
            let rescaled =
                libm::sqrt(kappa) * d.zeta(m_omega / libm::sqrt(kappa), r).unwrap().total();
            assert!(
                (loaded / rescaled - 1.0).abs() < 1e-12,
                "{loaded} {rescaled}"
            );
        }
        // The number quoted in the module doc, and the unscaled reading.
        let exact = average_velocity(&d, 5.0, 0.0, 0.6).unwrap();
        let (mp, mpp) = eq44_m_omega(5.0, 0.6);
        let unscaled = d.zeta(mp, 0.0).unwrap().total() - d.zeta(mpp, 0.0).unwrap().total();
        assert!((exact + 0.1197).abs() < 5e-5, "{exact}");
        assert!((unscaled + 0.0521).abs() < 5e-5, "{unscaled}");
    }

    #[test]
    fn beta_is_z_minus_m_omega_z_prime() {
        let d = Dither::new();
        for m_omega in [0.05, 1.0, 5.0, 50.0] {
            let z = |m: f64| d.zeta(m, 0.0).unwrap().total();
            let e = 1e-4 * m_omega;
            let z_prime = (z(m_omega + e) - z(m_omega - e)) / (2.0 * e);
            let expected = z(m_omega) - m_omega * z_prime;
            let b = beta(&d, m_omega).unwrap();
            assert!(
                (b / expected - 1.0).abs() < 1e-7,
                "{m_omega}: {b} vs {expected}"
            );
        }
        let t = d.trapezoid();
        let z0 = t.height_ratio * (PI - t.ramp_angle_rad) / (2.0 * SQRT_2 * PI);
        assert!((beta(&d, 1e-4).unwrap() / z0 - 1.0).abs() < 1e-3);
    }

    #[test]
    fn load_slows_the_piston_and_rejects_bad_ratios() {
        let d = Dither::new();
        let free = average_velocity(&d, 5.0, 0.4, 0.0).unwrap();
        let loaded = average_velocity(&d, 5.0, 0.4, 0.4).unwrap();
        assert!(loaded < free && free > 0.0);
        assert!(matches!(
            average_velocity(&d, 5.0, 0.4, -1.0),
            Err(DitherError::LoadRatioOutOfRange { .. })
        ));
    }
}
