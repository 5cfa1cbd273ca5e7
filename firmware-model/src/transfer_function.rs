//! The equivalent first-order transfer functions G_v(s) = K_v/(1 + T_v s)
//! from spool displacement to piston velocity, in one place: step (Eq. 15),
//! ramp (Eq. 18), sinusoid (Eq. 33).
//!
//! All take a valid [`Rig`] and the reference spool displacement y₀ of the
//! input (the step height, or the sinusoid's amplitude).

use core::f64::consts::SQRT_2;

use crate::normalize::Normalization;
use crate::rig::Rig;
use crate::step_ramp::{ramp_q_over_nu_tau, step_t63_over_m};

/// A first-order lag from spool displacement (m) to piston velocity (m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirstOrder {
    /// K_v: velocity per spool displacement, 1/s.
    pub gain_per_s: f64,
    /// T_v: time constant, s.
    pub time_constant_s: f64,
}

impl FirstOrder {
    /// |G_v(jω)| at `omega_rad_s`.
    pub fn magnitude(&self, omega_rad_s: f64) -> f64 {
        let x = omega_rad_s * self.time_constant_s;
        self.gain_per_s / libm::sqrt(1.0 + x * x)
    }

    /// arg G_v(jω), rad.
    pub fn phase_rad(&self, omega_rad_s: f64) -> f64 {
        -libm::atan(omega_rad_s * self.time_constant_s)
    }
}

/// K_v of Eqs. 15 and 33: K_q √(p_s − F_l/A_a) / (√2 A_a), 1/s.
pub fn no_dither_gain_per_s(rig: &Rig) -> f64 {
    rig.tau_per_second() / SQRT_2
}

/// Eq. 15: the step of height `y0_m`, T_v from the computed 63.2 % time
/// (0.526 75 m, printed 0.527).
pub fn step(rig: &Rig, y0_m: f64) -> FirstOrder {
    let n = Normalization::new(rig, y0_m);
    FirstOrder {
        gain_per_s: no_dither_gain_per_s(rig),
        time_constant_s: n.time_from_tau(step_t63_over_m() * n.m()),
    }
}

/// Eq. 33: the sinusoid of amplitude `y0_m`, T_v = m/(3Ω) so that the
/// gain is −3 dB at mΩ = 3 (the paper's choice; the computed curve's
/// −3 dB point is [`crate::frequency_response::FrequencyResponse::minus_3db_m_omega`]).
pub fn sinusoid(rig: &Rig, y0_m: f64) -> FirstOrder {
    sinusoid_with_corner(rig, y0_m, 3.0)
}

/// Eq. 33 with the −3 dB point placed at `corner_m_omega` instead of 3.
pub fn sinusoid_with_corner(rig: &Rig, y0_m: f64, corner_m_omega: f64) -> FirstOrder {
    let n = Normalization::new(rig, y0_m);
    // T_v ω = mΩ / corner ⇒ T_v = m / (corner · τ-per-second).
    FirstOrder {
        gain_per_s: no_dither_gain_per_s(rig),
        time_constant_s: n.time_from_tau(n.m() / corner_m_omega),
    }
}

/// Eq. 18: the pure gain K_v = v/y on a spool ramp at `spool_speed_m_s`
/// (w of Eq. 17), 1/s. It depends on w but not on any reference y₀.
///
/// **Misprint.** As printed, Eq. 18 is
/// (K_q M_l w / 4A_a³){√(1 + ((p_s − F_l/A_a)/2)(4A_a²/(wM_l))²) − 1},
/// which has neither the unit 1/s nor a dimensionless root. Eq. 16 with
/// mν = K_q M_l w/(A_a² √(p_s − F_l/A_a)) (Eqs. 2, 17) gives
/// (K_q² M_l w / 4A_a³){√(1 + ((p_s − F_l/A_a)/2)(4A_a²/(K_q w M_l))²) − 1}:
/// one factor K_q is missing in front and one under the square. This
/// function implements the corrected form.
pub fn ramp_gain_per_s(rig: &Rig, spool_speed_m_s: f64) -> f64 {
    // q/(ντ) is dimensionless velocity per η; v/y = (q/(ντ)) · τ-per-second.
    // mν = K_q M_l w / A_a³ · ... is independent of y₀ (Eqs. 2, 17).
    let n = Normalization::new(rig, 1.0);
    let m_nu = n.m() * n.nu_from_spool_speed(spool_speed_m_s);
    ramp_q_over_nu_tau(m_nu) * rig.tau_per_second()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq_18_written_out() {
        let rig = Rig::FIG11;
        let w = 0.3; // m/s spool speed
        let (kq, a, m) = (
            rig.orifice_coefficient(),
            rig.piston_area_m2,
            rig.load_mass_kg,
        );
        let d = rig.effective_pressure_pa();
        // Eq. 18 with the K_q that the print drops under the root.
        let ratio = 4.0 * a * a / (kq * w * m);
        let eq18 =
            kq * kq * m * w / (4.0 * a * a * a) * (libm::sqrt(1.0 + d / 2.0 * ratio * ratio) - 1.0);
        assert!((ramp_gain_per_s(&rig, w) / eq18 - 1.0).abs() < 1e-12);
    }

    #[test]
    fn eq_15_and_eq_33_written_out() {
        let rig = Rig::FIG11;
        let y0 = 0.5e-3;
        let (kq, a, m) = (
            rig.orifice_coefficient(),
            rig.piston_area_m2,
            rig.load_mass_kg,
        );
        let sd = libm::sqrt(rig.effective_pressure_pa());
        let kv = kq * sd / (SQRT_2 * a);
        let s = step(&rig, y0);
        assert!((s.gain_per_s / kv - 1.0).abs() < 1e-12);
        let t15 = step_t63_over_m() * kq * y0 * m / (a * a * sd);
        assert!((s.time_constant_s / t15 - 1.0).abs() < 1e-12);
        let t33 = kq * y0 * m / (3.0 * a * a * sd);
        assert!((sinusoid(&rig, y0).time_constant_s / t33 - 1.0).abs() < 1e-12);
    }
}
