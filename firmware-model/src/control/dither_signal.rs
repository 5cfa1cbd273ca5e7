//! The rectangular dither current and the spool trapezoid it produces.
//!
//! The controller adds ± `amplitude_a` to the current, flipping every half
//! period. The pilot stage moves the spool towards each new target at its
//! slew limit, so the spool traces a trapezoid (Sec. 6: "when a rectangular
//! pulse current is applied to the torque motor, the spool moves in the
//! shape of a trapezoidal pulse train"). Its height is h = gain · amplitude;
//! one side (from −h to +h) takes 2h/v_slew, i.e. θ_s = ω h / v_slew of
//! phase, or the wave becomes a triangle of height v_slew π/(2ω) when that
//! exceeds π/2.
//!
//! The analysis (Sec. 4) works with the sinusoid y₀ sin ωt whose trapezoid
//! has the same fundamental (Eq. 20): y₀ = (4h/π) sin θ_s / θ_s. That y₀ and
//! ω give the dither's mΩ (Eq. 26). The pilot's first-order lag rounds the
//! corners; it is ignored here (its corner frequency is well above the
//! dither's for the Fig. 11 pilot).

use core::f64::consts::{FRAC_PI_2, PI};

/// The spool motion that a rectangular dither current produces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DitherTrapezoid {
    /// Height h of the trapezoid (half its peak-to-peak), m.
    pub height_m: f64,
    /// θ_s: phase taken by one side from 0 to h, rad (π/2: a triangle).
    pub ramp_angle_rad: f64,
    /// y₀ of the sinusoid with the same fundamental (Eq. 20), m.
    pub equivalent_amplitude_m: f64,
}

/// The trapezoid for a dither of `amplitude_a` at `frequency_hz` through a
/// pilot of `gain_m_per_a` and slew limit `slew_m_s`.
pub fn trapezoid(
    amplitude_a: f64,
    frequency_hz: f64,
    gain_m_per_a: f64,
    slew_m_s: f64,
) -> DitherTrapezoid {
    let omega = 2.0 * PI * frequency_hz;
    let mut height = amplitude_a * gain_m_per_a;
    let mut theta = omega * height / slew_m_s;
    if theta > FRAC_PI_2 {
        theta = FRAC_PI_2;
        height = slew_m_s * FRAC_PI_2 / omega;
    }
    let fundamental = if theta > 0.0 {
        4.0 * height / PI * libm::sin(theta) / theta
    } else {
        4.0 * height / PI
    };
    DitherTrapezoid {
        height_m: height,
        ramp_angle_rad: theta,
        equivalent_amplitude_m: fundamental,
    }
}

/// The sign (+1/−1) of the dither current in cycle `cycle` for a half
/// period of `half_period_cycles` cycles.
pub fn sign(cycle: u64, half_period_cycles: u32) -> f64 {
    if (cycle / u64::from(half_period_cycles.max(1))) % 2 == 0 {
        1.0
    } else {
        -1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_slow_slew_gives_a_triangle_a_fast_one_a_square() {
        let tri = trapezoid(1e-3, 250.0, 0.06, 0.01);
        assert_eq!(tri.ramp_angle_rad, FRAC_PI_2);
        assert!((tri.height_m - 0.01 * FRAC_PI_2 / (2.0 * PI * 250.0)).abs() < 1e-15);
        let square = trapezoid(1e-3, 250.0, 0.06, 1e6);
        assert!((square.equivalent_amplitude_m - 4.0 / PI * 6e-5).abs() < 1e-9);
        // The optimal trapezoid of Eq. 23: θ_s = 62.01°, y_m/y₀ = 0.962617.
        let h = 6e-5;
        let slew = 2.0 * PI * 250.0 * h / 1.082_276_5;
        let opt = trapezoid(1e-3, 250.0, 0.06, slew);
        assert!((h / opt.equivalent_amplitude_m - 0.962_617).abs() < 1e-6);
    }

    #[test]
    fn sign_flips_every_half_period() {
        let s: [f64; 8] = core::array::from_fn(|c| sign(c as u64, 2));
        assert_eq!(s, [1.0, 1.0, -1.0, -1.0, 1.0, 1.0, -1.0, -1.0]);
    }
}
