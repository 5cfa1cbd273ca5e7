//! Responses to a step and to a ramp of the spool from rest
//! (Sec. 3 (1)–(2), Eqs. 13–18).

use core::f64::consts::{FRAC_1_SQRT_2, SQRT_2};

/// 1 − e⁻¹, the fraction of the final value that defines a first-order time
/// constant ("63.2 %").
pub const ONE_TIME_CONSTANT_FRACTION: f64 = 0.632_120_558_828_557_7;

/// q(τ) after a unit step of η from rest (Eq. 13): (1/√2) tanh(√2 τ/m).
pub fn step_q(m: f64, tau: f64) -> f64 {
    FRAC_1_SQRT_2 * libm::tanh(SQRT_2 * tau / m)
}

/// τ at which the step response reaches 63.2 % of its final value, per
/// unit m: artanh(1 − e⁻¹)/√2 = 0.526 75…, printed as 0.527 in Eq. 15.
pub fn step_t63_over_m() -> f64 {
    libm::atanh(ONE_TIME_CONSTANT_FRACTION) / SQRT_2
}

/// q/(ν τ) on a ramp η = ν τ from rest (Eq. 16 with Eq. 6): the velocity
/// gain (mν/4)(φ(mν) − 1), a function of mν alone; → 1/√2 as mν → 0.
pub fn ramp_q_over_nu_tau(m_nu: f64) -> f64 {
    // (x/4)(√(1 + 8/x²) − 1) = 2 / (√(x² + 8) + x), without cancellation;
    // beyond x = 1e150, where x² overflows, it is 1/x to rounding.
    if m_nu > 1e150 {
        return 1.0 / m_nu;
    }
    2.0 / (libm::sqrt(m_nu * m_nu + 8.0) + m_nu)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::segment::phi;

    #[test]
    fn step_time_constant_is_the_printed_0_527() {
        let t = step_t63_over_m();
        assert!((t - 0.527).abs() < 5e-4, "{t}");
        let m = 2.5;
        assert!((step_q(m, t * m) / FRAC_1_SQRT_2 - ONE_TIME_CONSTANT_FRACTION).abs() < 1e-14);
    }

    #[test]
    fn ramp_gain_matches_eq_16_and_its_limits() {
        for x in [0.01, 0.3, 1.0, 10.0] {
            let direct = x / 4.0 * (phi(x) - 1.0);
            assert!((ramp_q_over_nu_tau(x) - direct).abs() < 1e-12);
        }
        assert!((ramp_q_over_nu_tau(1e-9) - FRAC_1_SQRT_2).abs() < 1e-9);
        // Heavy load: q/(ντ) → 1/(mν) (all the supply pressure accelerates the mass).
        assert!((ramp_q_over_nu_tau(1e4) * 1e4 - 1.0).abs() < 1e-6);
        assert_eq!(ramp_q_over_nu_tau(1e300) * 1e300, 1.0);
    }
}
