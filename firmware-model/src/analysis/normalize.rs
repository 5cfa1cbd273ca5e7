//! The normalization of Eq. 2, both ways, with Ω and mΩ (Eq. 26), ν (Eq. 17,
//! 24), ξ (Eq. 34) and λ (Eq. 45).
//!
//! With Δ = p_s − F_l/A_a and a reference spool displacement y₀:
//!
//! ```text
//! q = A_a v / (K_q y₀ √Δ)     η = y / y₀
//! τ = K_q √Δ t / A_a          m = K_q² y₀ M_l / A_a³
//! Ω = A_a ω / (K_q √Δ)        mΩ = K_q y₀ M_l ω / (A_a² √Δ)
//! ν = A_a (dy/dt) / (K_q y₀ √Δ)
//! ξ = x / y₀                  λ = (P_l/A_a) / Δ
//! ```
//!
//! Eq. 1 then reads `q = (η/√2) √(1 − sgn(η) m dq/dτ)` (Eq. 3).

use crate::rig::Rig;

/// Converts between physical quantities of one rig and the paper's
/// normalized ones, for one reference spool displacement y₀.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Normalization {
    /// Reference spool displacement y₀ (Eq. 2), m.
    pub y0_m: f64,
    /// Piston speed per unit q: K_q y₀ √Δ / A_a, m/s.
    velocity_scale_m_s: f64,
    /// τ per second: K_q √Δ / A_a, 1/s.
    tau_per_s: f64,
    /// m of Eq. 2, dimensionless.
    m: f64,
}

impl Normalization {
    /// The normalization of `rig` about the reference displacement `y0_m`
    /// (must be > 0; the rig must be valid).
    pub fn new(rig: &Rig, y0_m: f64) -> Self {
        let tau_per_s = rig.tau_per_second();
        let kq = rig.orifice_coefficient();
        let a = rig.piston_area_m2;
        Normalization {
            y0_m,
            velocity_scale_m_s: tau_per_s * y0_m,
            tau_per_s,
            m: kq * kq * y0_m * rig.load_mass_kg / (a * a * a),
        }
    }

    /// The mass parameter m of Eq. 2.
    pub fn m(&self) -> f64 {
        self.m
    }

    /// q from a piston velocity in m/s.
    pub fn q_from_velocity(&self, velocity_m_s: f64) -> f64 {
        velocity_m_s / self.velocity_scale_m_s
    }

    /// Piston velocity in m/s from q.
    pub fn velocity_from_q(&self, q: f64) -> f64 {
        q * self.velocity_scale_m_s
    }

    /// η from a spool displacement in m.
    pub fn eta_from_spool(&self, spool_m: f64) -> f64 {
        spool_m / self.y0_m
    }

    /// Spool displacement in m from η.
    pub fn spool_from_eta(&self, eta: f64) -> f64 {
        eta * self.y0_m
    }

    /// τ from a time in s.
    pub fn tau_from_time(&self, time_s: f64) -> f64 {
        time_s * self.tau_per_s
    }

    /// Time in s from τ.
    pub fn time_from_tau(&self, tau: f64) -> f64 {
        tau / self.tau_per_s
    }

    /// ν (Eqs. 17, 24) from a spool speed in m/s.
    pub fn nu_from_spool_speed(&self, spool_speed_m_s: f64) -> f64 {
        spool_speed_m_s / self.velocity_scale_m_s
    }

    /// Spool speed in m/s from ν.
    pub fn spool_speed_from_nu(&self, nu: f64) -> f64 {
        nu * self.velocity_scale_m_s
    }

    /// ξ (Eq. 34) from a piston displacement in m.
    pub fn xi_from_displacement(&self, displacement_m: f64) -> f64 {
        displacement_m / self.y0_m
    }

    /// Piston displacement in m from ξ.
    pub fn displacement_from_xi(&self, xi: f64) -> f64 {
        xi * self.y0_m
    }

    /// Ω (Eq. 26) from an angular frequency in rad/s.
    pub fn omega_from_rad_s(&self, omega_rad_s: f64) -> f64 {
        omega_rad_s / self.tau_per_s
    }

    /// mΩ (Eq. 26) from an angular frequency in rad/s.
    pub fn m_omega_from_rad_s(&self, omega_rad_s: f64) -> f64 {
        self.m * self.omega_from_rad_s(omega_rad_s)
    }

    /// Angular frequency in rad/s whose mΩ is `m_omega`.
    pub fn rad_s_from_m_omega(&self, m_omega: f64) -> f64 {
        m_omega / self.m * self.tau_per_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_matches_eq_26() {
        let rig = Rig::FIG11;
        let n = Normalization::new(&rig, 0.6e-3 / 0.962_54);
        for x in [-1.5, 0.0, 0.3, 7.0] {
            assert!((n.q_from_velocity(n.velocity_from_q(x)) - x).abs() < 1e-12);
            assert!((n.eta_from_spool(n.spool_from_eta(x)) - x).abs() < 1e-12);
            assert!((n.tau_from_time(n.time_from_tau(x)) - x).abs() < 1e-12);
            assert!((n.nu_from_spool_speed(n.spool_speed_from_nu(x)) - x).abs() < 1e-12);
            assert!((n.xi_from_displacement(n.displacement_from_xi(x)) - x).abs() < 1e-12);
        }
        // mΩ written out as in Eq. 26.
        let omega = 100.0;
        let kq = rig.orifice_coefficient();
        let direct = kq * n.y0_m * rig.load_mass_kg * omega
            / (rig.piston_area_m2 * rig.piston_area_m2 * libm::sqrt(rig.effective_pressure_pa()));
        assert!((n.m_omega_from_rad_s(omega) / direct - 1.0).abs() < 1e-12);
        assert!((n.rad_s_from_m_omega(n.m_omega_from_rad_s(omega)) - omega).abs() < 1e-9);
    }
}
