//! The rectangular dither current and the spool motion it produces.
//!
//! The controller adds ± `amplitude_a` to the current, flipping every half
//! period. The pilot stage follows each new target with its first-order lag
//! τ, limited to its slew rate (firmware-model's `plant::PilotStage`), so
//! the spool traces a rounded trapezoid (Sec. 6: "when a rectangular pulse
//! current is applied to the torque motor, the spool moves in the shape of a
//! trapezoidal pulse train").
//!
//! The analysis of Sec. 4 needs a trapezoid. Following the paper's own
//! principle (Sec. 3: the approximation of least integrated squared error),
//! [`trapezoid`] fits the steady periodic spool motion by the trapezoid
//! that rises from −H at the current's flip to +H in 2θ_s of phase and stays
//! there: H in closed form for each θ_s, θ_s by golden-section search. The
//! sinusoid that trapezoid stands for has the same fundamental (Eq. 20),
//! y₀ = (4H/π) sin θ_s/θ_s; y₀ and ω give the dither's mΩ (Eq. 26), and
//! α, β follow for that trapezoid's shape.
//!
//! Measured on the default Fig. 11 plant (1.5 mA at 250 Hz, τ = 0.25 ms):
//! the fit gives θ_s = 19.5°, and α of that trapezoid is 0.2546 where the
//! simulated valve's average velocity gives 0.256; the optimal trapezoid's
//! α at the same mΩ would be 0.389, a slew-only trapezoid's 0.163.

use core::f64::consts::{FRAC_PI_2, PI};

use crate::analysis::quadrature::GaussLegendre;

/// The trapezoid that stands for the spool's dither motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DitherTrapezoid {
    /// Height H of the trapezoid (half its peak-to-peak), m.
    pub height_m: f64,
    /// θ_s: phase taken by one side from 0 to H, rad.
    pub ramp_angle_rad: f64,
    /// y₀ of the sinusoid with the same fundamental (Eq. 20), m.
    pub equivalent_amplitude_m: f64,
}

/// The pilot as the dither sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PilotResponse {
    /// Spool displacement per current, m/A.
    pub gain_m_per_a: f64,
    /// First-order time constant, s.
    pub time_constant_s: f64,
    /// Slew limit, m/s.
    pub slew_m_s: f64,
}

impl PilotResponse {
    /// When the slewing after a jump from `start` to `target` ends (0 when
    /// it never slews), s, and the error left then, m.
    fn slew_end(&self, start: f64, target: f64) -> (f64, f64) {
        let e0 = libm::fabs(target - start);
        let band = self.slew_m_s * self.time_constant_s;
        if e0 > band {
            ((e0 - band) / self.slew_m_s, band)
        } else {
            (0.0, e0)
        }
    }

    /// y(t) after the target jumps to `target` from `start`: slewing while
    /// the error exceeds v·τ, then exponential.
    fn response(&self, start: f64, target: f64, t: f64) -> f64 {
        let dir = if target >= start { 1.0 } else { -1.0 };
        let (slew_end, e1) = self.slew_end(start, target);
        if t <= slew_end {
            start + dir * self.slew_m_s * t
        } else {
            target - dir * e1 * libm::exp(-(t - slew_end) / self.time_constant_s)
        }
    }
}

/// The dither's spool motion through `pilot`, fitted by a trapezoid.
pub fn trapezoid(amplitude_a: f64, frequency_hz: f64, pilot: &PilotResponse) -> DitherTrapezoid {
    let omega = 2.0 * PI * frequency_hz;
    let half_s = 0.5 / frequency_hz;
    let target = amplitude_a * pilot.gain_m_per_a;
    // Steady periodic start: y(0) = −y(T/2).
    let mut start = -target;
    for _ in 0..50 {
        start = -pilot.response(start, target, half_s);
    }
    let wave = |phase: f64| pilot.response(start, target, phase / omega);
    let rule = GaussLegendre::<12>::new();
    // ∫ over [0, π] split where the integrand has a corner: the wave's, where
    // its slewing ends, and the trapezoid's at 2θ; each piece is smooth, so
    // a few panels reach round-off.
    let kink = libm::fmin(omega * pilot.slew_end(start, target).0, PI);
    let integral = |theta: f64, f: &dyn Fn(f64) -> f64| {
        let corner = libm::fmin(2.0 * theta, PI);
        let (first, second) = if kink < corner {
            (kink, corner)
        } else {
            (corner, kink)
        };
        rule.integrate_panels(0.0, first, 4, f)
            + rule.integrate_panels(first, second, 4, f)
            + rule.integrate_panels(second, PI, 4, f)
    };
    let shape = |theta: f64, phase: f64| {
        if phase < 2.0 * theta {
            -1.0 + phase / theta
        } else {
            1.0
        }
    };
    // Least-squares H for a given θ: H = ∫ w s / ∫ s², with ∫₀^π s² dp =
    // π − 4θ/3 in closed form (s is −1 + p/θ up to 2θ, then 1). The error
    // left, ∫ w² − (∫ w s)²/∫ s², is least where (∫ w s)²/∫ s² is
    // greatest, ∫ w² being the same for every θ: one integral per θ.
    let fit = |theta: f64| {
        let ws = integral(theta, &|p| wave(p) * shape(theta, p));
        let ss = PI - 4.0 * libm::fmin(theta, FRAC_PI_2) / 3.0;
        (ws / ss, -ws * ws / ss)
    };
    // Golden-section search on θ in (0, π/2], to 1e-9 rad (the least
    // squares' minimum is flat: θ is set by the data to about 1e-8).
    let (mut a, mut b) = (1e-4, FRAC_PI_2);
    let g = 0.5 * (libm::sqrt(5.0) - 1.0);
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (fit(c).1, fit(d).1);
    while b - a > 1e-9 {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = fit(c).1;
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = fit(d).1;
        }
    }
    let theta = 0.5 * (a + b);
    let (height, _) = fit(theta);
    DitherTrapezoid {
        height_m: height,
        ramp_angle_rad: theta,
        equivalent_amplitude_m: 4.0 * height / PI * libm::sin(theta) / theta,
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

    /// The test pilot: 0.06 m/A (Fig. 11), this lag and slew limit.
    fn pilot(time_constant_s: f64, slew_m_s: f64) -> PilotResponse {
        PilotResponse {
            gain_m_per_a: 0.06,
            time_constant_s,
            slew_m_s,
        }
    }

    #[test]
    fn a_slew_limited_pilot_gives_back_its_trapezoid() {
        // τ → 0: pure slew limit; the spool is an exact trapezoid with
        // θ_s = ω H / v.
        let pilot = pilot(1e-9, 0.2);
        let t = trapezoid(1.5e-3, 250.0, &pilot);
        let omega = 2.0 * PI * 250.0;
        assert!((t.height_m - 9e-5).abs() < 1e-9, "{t:?}");
        assert!(
            (t.ramp_angle_rad - omega * 9e-5 / 0.2).abs() < 1e-4,
            "{t:?}"
        );
    }

    #[test]
    fn the_default_pilot_rounds_the_dither_into_a_19_degree_trapezoid() {
        let pilot = pilot(2.5e-4, 1.2);
        let t = trapezoid(1.5e-3, 250.0, &pilot);
        assert!((t.ramp_angle_rad.to_degrees() - 19.5).abs() < 0.5, "{t:?}");
        assert!(t.height_m < 9e-5 && t.height_m > 8e-5, "{t:?}");
    }

    #[test]
    fn sign_flips_every_half_period() {
        let s: [f64; 8] = core::array::from_fn(|c| sign(c as u64, 2));
        assert_eq!(s, [1.0, 1.0, -1.0, -1.0, 1.0, 1.0, -1.0, -1.0]);
    }
}
