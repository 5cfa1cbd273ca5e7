//! The trapezoid that approximates a sinusoid (Eqs. 19–23, Fig. 3).
//!
//! A trapezoid of height y_m whose sides take θ_s of each half period has
//! the Fourier series (4 y_m/π) Σ_odd sin(nθ_s) sin(nπ/2) sin(nθ)/(n² θ_s).
//! Requiring its fundamental to equal the sinusoid y₀ sin θ fixes
//! y_m = (π θ_s / (4 sin θ_s)) y₀ (Eq. 20). The squared error of one period
//! (Parseval, Eq. 21) is then I(θ_s) = π y₀² Σ_{n=3,5,…} (sin nθ_s/(n² sin θ_s))².
//!
//! **Closed form.** With Σ_odd cos(nx)/n⁴ = π⁴/96 − π²x²/16 + π|x|³/24 for
//! |x| ≤ π, the series sums to
//!
//! ```text
//! I(θ_s) / (π y₀²) = (π² θ_s²/8 − π θ_s³/6) / sin² θ_s − 1,
//! ```
//!
//! and dI/dθ_s = 0 (Eq. 22) becomes `1/θ_s − 2/(3π − 4θ_s) = cot θ_s`,
//! solved here by bisection to machine precision. Result:
//! θ_s = 1.082 276 5 rad = 62.009 88° = 62° 0′ 35.6″ and
//! y_m/y₀ = 0.962 617; the paper prints 62° 0′ 20″ and 0.962 54 (Eq. 23):
//! 15.6″ (7.5e-5 rad) and 8e-5 (relative) below. The series form of Eq. 22,
//! summed directly to n = 20 001, vanishes at this root to 1e-9 (test), so
//! the printed values look like a truncated sum. The printed y_m/y₀ is also
//! not Eq. 20's value at the printed θ_s (0.962 59). The constants of
//! Eqs. 25–40 recomputed from these values agree with the printed ones to
//! within one unit of the fourth significant digit for Eqs. 25–31, see
//! [`Trapezoid::printed_constants`]; Eq. 31's 1.4361 is the largest
//! difference (computed 1.4354) and is not consistent with the paper's own
//! θ_s and y_m either (they give 1.4357). The dither constants of Eqs. 35–36
//! (0.018433, 0.073727, 0.036864, 2.1587) follow from the printed
//! y_m/y₀ = 0.96254 and differ from the recomputed ones by 1–1.6e-4.

use core::f64::consts::{PI, SQRT_2};

/// The optimal trapezoid of Eq. 23, as computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trapezoid {
    /// θ_s, the projection of one side on the θ axis, rad.
    pub ramp_angle_rad: f64,
    /// y_m / y₀: height of the trapezoid per sinusoid amplitude.
    pub height_ratio: f64,
}

/// The printed Eq. 23, for comparison.
pub const PRINTED_RAMP_ANGLE_DEG: f64 = 62.0 + 0.0 / 60.0 + 20.0 / 3600.0;
/// The printed y_m/y₀ of Eq. 23.
pub const PRINTED_HEIGHT_RATIO: f64 = 0.962_54;

/// y_m/y₀ for a trapezoid with sides of θ_s whose fundamental is y₀ (Eq. 20).
pub fn height_ratio(ramp_angle_rad: f64) -> f64 {
    PI * ramp_angle_rad / (4.0 * libm::sin(ramp_angle_rad))
}

/// I(θ_s)/(π y₀²), the squared error of one period (Eq. 21) in closed form.
pub fn squared_error_ratio(ramp_angle_rad: f64) -> f64 {
    let t = ramp_angle_rad;
    let s = libm::sin(t);
    (PI * PI * t * t / 8.0 - PI * t * t * t / 6.0) / (s * s) - 1.0
}

/// The left side of Eq. 22 summed term by term up to n = `terms` (odd n ≥ 3).
pub fn eq22_series(ramp_angle_rad: f64, terms: usize) -> f64 {
    let t = ramp_angle_rad;
    let (s, cot) = (libm::sin(t), libm::cos(t) / libm::sin(t));
    let mut sum = 0.0;
    let mut n = 3;
    while n <= terms {
        let nf = n as f64;
        let snt = libm::sin(nf * t);
        sum += 2.0 * snt / (nf * nf * nf * nf * s * s) * (nf * libm::cos(nf * t) - snt * cot);
        n += 2;
    }
    sum
}

/// The closed form of Eq. 22 (proportional to dI/dθ_s, same roots).
fn eq22_closed(t: f64) -> f64 {
    1.0 / t - 2.0 / (3.0 * PI - 4.0 * t) - libm::cos(t) / libm::sin(t)
}

impl Trapezoid {
    /// Solves Eq. 22 for the trapezoid of least squared error.
    pub fn optimal() -> Trapezoid {
        // eq22_closed < 0 at 0.5 rad and > 0 at 1.4 rad: the minimum lies
        // between. (θ_s = π/2, the triangle, is a second root: a maximum.)
        let (mut lo, mut hi) = (0.5, 1.4);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if eq22_closed(mid) < 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
            if hi - lo < 1e-16 {
                break;
            }
        }
        let ramp_angle_rad = 0.5 * (lo + hi);
        Trapezoid {
            ramp_angle_rad,
            height_ratio: height_ratio(ramp_angle_rad),
        }
    }

    /// θ_s in degrees.
    pub fn ramp_angle_deg(&self) -> f64 {
        self.ramp_angle_rad.to_degrees()
    }

    /// The trapezoid's value at phase θ, per unit sinusoid amplitude y₀.
    pub fn value(&self, theta_rad: f64) -> f64 {
        let theta = libm::fmod(libm::fmod(theta_rad, 2.0 * PI) + 2.0 * PI, 2.0 * PI);
        let (sign, theta) = if theta > PI {
            (-1.0, theta - PI)
        } else {
            (1.0, theta)
        };
        let ts = self.ramp_angle_rad;
        let unit = if theta < ts {
            theta / ts
        } else if theta > PI - ts {
            (PI - theta) / ts
        } else {
            1.0
        };
        sign * self.height_ratio * unit
    }

    /// The constants printed in Eqs. 25–40, recomputed from θ_s and y_m/y₀.
    pub fn printed_constants(&self) -> [PrintedConstant; 10] {
        let (ts, h) = (self.ramp_angle_rad, self.height_ratio);
        [
            PrintedConstant::new(
                "Eq. 26: 8 theta_s^2 / (y_m/y0)^2",
                10.111,
                8.0 * ts * ts / (h * h),
            ),
            PrintedConstant::new(
                "Eqs. 25, 28: (y_m/y0)^2 / (4 theta_s)",
                0.214_05,
                h * h / (4.0 * ts),
            ),
            PrintedConstant::new("Eqs. 27, 31: (y_m/y0) / sqrt 2", 0.680_62, h / SQRT_2),
            PrintedConstant::new("Eq. 27: sqrt 2 theta_s / (y_m/y0)", 1.5899, SQRT_2 * ts / h),
            PrintedConstant::new("Eqs. 27, 31: sqrt 2 / (y_m/y0)", 1.4693, SQRT_2 / h),
            PrintedConstant::new(
                "Eqs. 31, 36, 40: sqrt 2 (pi - 2 theta_s) / (y_m/y0)",
                1.4361,
                SQRT_2 * (PI - 2.0 * ts) / h,
            ),
            PrintedConstant::new(
                "Eq. 35: (y_m/y0)^2 / (16 pi)",
                0.018_433,
                h * h / (16.0 * PI),
            ),
            PrintedConstant::new("Eq. 36: (y_m/y0)^2 / (4 pi)", 0.073_727, h * h / (4.0 * PI)),
            PrintedConstant::new("Eq. 36: (y_m/y0)^2 / (8 pi)", 0.036_864, h * h / (8.0 * PI)),
            PrintedConstant::new("Eq. 36: 2 / (y_m/y0)^2", 2.1587, 2.0 / (h * h)),
        ]
    }
}

/// One constant as printed in the paper next to its value recomputed here.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrintedConstant {
    /// Where it appears and what it is.
    pub what: &'static str,
    /// As printed.
    pub printed: f64,
    /// As computed from the optimal trapezoid.
    pub computed: f64,
}

impl PrintedConstant {
    fn new(what: &'static str, printed: f64, computed: f64) -> Self {
        PrintedConstant {
            what,
            printed,
            computed,
        }
    }

    /// (computed − printed) / printed.
    pub fn relative_difference(&self) -> f64 {
        (self.computed - self.printed) / self.printed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::FRAC_PI_2;

    #[test]
    fn optimum_solves_eq_22_and_is_a_minimum() {
        let t = Trapezoid::optimal();
        assert!(eq22_series(t.ramp_angle_rad, 20_001).abs() < 1e-9);
        let i0 = squared_error_ratio(t.ramp_angle_rad);
        assert!(squared_error_ratio(t.ramp_angle_rad + 1e-3) > i0);
        assert!(squared_error_ratio(t.ramp_angle_rad - 1e-3) > i0);
        // The closed form of Eq. 21 equals its series.
        let mut series = 0.0;
        let s = libm::sin(t.ramp_angle_rad);
        let mut n = 3.0;
        while n < 20_001.0 {
            let term = libm::sin(n * t.ramp_angle_rad) / (n * n * s);
            series += term * term;
            n += 2.0;
        }
        assert!((series - i0).abs() < 1e-12);
    }

    #[test]
    fn optimum_is_near_the_printed_eq_23() {
        let t = Trapezoid::optimal();
        assert!((t.ramp_angle_deg() - PRINTED_RAMP_ANGLE_DEG).abs() < 0.01);
        assert!((t.height_ratio - PRINTED_HEIGHT_RATIO).abs() < 1e-4);
    }

    #[test]
    fn printed_constants_agree_to_four_significant_digits() {
        // The first six are those of Eqs. 25–31.
        for c in &Trapezoid::optimal().printed_constants()[..6] {
            // Four significant digits: within one unit of the 4th digit.
            let digit = libm::pow(10.0, libm::floor(libm::log10(c.printed)) - 3.0);
            assert!(
                (c.computed - c.printed).abs() < digit,
                "{}: printed {} computed {}",
                c.what,
                c.printed,
                c.computed
            );
        }
    }

    /// Eq. 31's 1.4361 does not follow from the paper's own Eq. 23 either:
    /// √2 (π − 2θ_s)/(y_m/y₀) with θ_s = 62°0′20″, y_m/y₀ = 0.96254 is
    /// 1.4357. Every other constant matches the printed θ_s, y_m to the
    /// printed digits.
    #[test]
    fn eq_31_constant_is_a_slip_in_the_paper() {
        let (ts, h) = (PRINTED_RAMP_ANGLE_DEG.to_radians(), PRINTED_HEIGHT_RATIO);
        let from_printed = SQRT_2 * (PI - 2.0 * ts) / h;
        assert!((from_printed - 1.4357).abs() < 5e-5, "{from_printed}");
        assert!((h / SQRT_2 - 0.680_62).abs() < 5e-6);
    }

    #[test]
    fn trapezoid_values() {
        let t = Trapezoid::optimal();
        assert_eq!(t.value(0.0), 0.0);
        assert!((t.value(FRAC_PI_2) - t.height_ratio).abs() < 1e-15);
        assert!((t.value(-FRAC_PI_2) + t.height_ratio).abs() < 1e-15);
        assert!((t.value(0.5 * t.ramp_angle_rad) - 0.5 * t.height_ratio).abs() < 1e-15);
    }
}
