//! The general solutions of Eqs. 5 and 11 on one segment (opening and
//! closing), and the ratio r of τ₁ or τ₂ at a segment's end to its start
//! on which they turn (see [`super::Segment`]).

use core::f64::consts::LOG2_E;

use crate::analysis::beta_integral::{
    integral_t_over_one_plus_power, integral_t_over_one_plus_power_series,
};

/// Opening, general solution Eq. 5: q = ν τ₁ (w₊ − 2Aφ / (1 + u)), with
/// u = u₀ (τ₁/τ₁₀)^φ (Eq. 7 times τ₁A^φ).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Opening {
    pub(super) nu: f64,
    pub(super) tau1_start: f64,
    pub(super) w_plus: f64,
    pub(super) two_a_phi: f64,
    pub(super) phi: f64,
    pub(super) u_start: f64,
    /// u_start as the fraction it was formed from (numerator, denominator).
    pub(super) u_fraction: (f64, f64),
}

impl Opening {
    /// q at τ; φ's power as in [`EndRatio`] (not `pow` of the rounded
    /// ratio τ₁/τ₁₀, whose rounding φ amplifies).
    pub(super) fn q(&self, tau: f64) -> f64 {
        let tau1 = self.tau1_start + tau;
        let u = self.u_start * EndRatio::opening(tau, self.tau1_start, self.phi).power;
        self.nu * tau1 * (self.w_plus - self.two_a_phi / (1.0 + u))
    }

    pub(super) fn displacement(&self, tau: f64) -> f64 {
        let t0 = self.tau1_start;
        let j = integral_t_over_one_plus_power(self.u_start, t0, self.phi, t0, t0 + tau);
        self.nu * (self.w_plus * tau * (t0 + 0.5 * tau) - self.two_a_phi * j)
    }

    /// q at τ and, where the series converges fast, ξ, from r = 1 + τ/τ₁₀
    /// prepared as `end` (see [`Segment::end`]).
    #[inline(always)]
    pub(super) fn end(&self, tau: f64, end: EndRatio) -> (f64, Option<f64>) {
        let t0 = self.tau1_start;
        let u = self.u_start * end.power;
        let (n, d) = self.u_fraction;
        let q = self.nu * (t0 + tau) * (self.w_plus - self.two_a_phi * d / (d + end.power * n));
        let xi =
            integral_t_over_one_plus_power_series(t0, self.phi, end.x, end.ln_r, self.u_start, u)
                .map(|j| self.nu * (self.w_plus * tau * (t0 + 0.5 * tau) - self.two_a_phi * j));
        (q, xi)
    }
}

/// Closing, general solution Eq. 11: q = ν τ₂ (2Aφ / (1 + u) − (Aφ − 1)),
/// with u = u₀ (τ₂/τ₂₀)^φ (Eq. 12 times τ₂C^φ).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Closing {
    pub(super) nu: f64,
    pub(super) tau2_start: f64,
    pub(super) a_phi_minus_one: f64,
    pub(super) two_a_phi: f64,
    pub(super) phi: f64,
    pub(super) u_start: f64,
    /// u_start as the fraction it was formed from (numerator, denominator).
    pub(super) u_fraction: (f64, f64),
}

impl Closing {
    /// q at τ, φ's power as in [`Opening::q`].
    pub(super) fn q(&self, tau: f64) -> f64 {
        let tau2 = libm::fmax(self.tau2_start - tau, 0.0);
        let u = self.u_start * EndRatio::closing(tau, self.tau2_start, self.phi).power;
        self.nu * tau2 * (self.two_a_phi / (1.0 + u) - self.a_phi_minus_one)
    }

    pub(super) fn displacement(&self, tau: f64) -> f64 {
        let t0 = self.tau2_start;
        let tau2 = libm::fmax(t0 - tau, 0.0);
        let j = integral_t_over_one_plus_power(self.u_start, t0, self.phi, tau2, t0);
        let mean_tau2 = 0.5 * (t0 + tau2);
        self.nu * (self.two_a_phi * j - self.a_phi_minus_one * (t0 - tau2) * mean_tau2)
    }

    /// As [`Opening::end`], with r = τ₂/τ₂₀ = 1 − τ/τ₂₀ (0 once η reaches 0).
    #[inline(always)]
    pub(super) fn end(&self, tau: f64, end: EndRatio) -> (f64, Option<f64>) {
        let t0 = self.tau2_start;
        let tau2 = (t0 - tau).max(0.0);
        let u = self.u_start * end.power;
        let (n, d) = self.u_fraction;
        let q = self.nu * tau2 * (self.two_a_phi * d / (d + end.power * n) - self.a_phi_minus_one);
        // ∫ τ₂ dτ over the run, (t0 − τ₂)(t0 + τ₂)/2 with t0 − τ₂ as τ,
        // not as a difference, which loses the digits of τ ≪ t0.
        let run = tau.min(t0);
        let straight = self.a_phi_minus_one * run * (t0 - 0.5 * run);
        // The series integrates from τ₂₀ down to τ₂: −J.
        let xi =
            integral_t_over_one_plus_power_series(t0, self.phi, end.x, end.ln_r, self.u_start, u)
                .map(|j| self.nu * (-self.two_a_phi * j - straight));
        (q, xi)
    }
}

/// The ratio r of τ₁ (opening) or τ₂ (closing) at the segment end to its
/// start, as r − 1, ln r and r^φ: all of the transcendental work of
/// [`Segment::end`], φ's power once as 2^(φ log₂e ln r) (`exp2` is a table
/// and a polynomial; `exp` has a division). It needs no initial velocity,
/// so [`Segment::prepare`] computes it before the velocity is known.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct EndRatio {
    x: f64,
    ln_r: f64,
    power: f64,
}

impl EndRatio {
    /// Opening after τ from τ₁₀ = `t0`: r = 1 + τ/τ₁₀.
    #[inline(always)]
    pub(super) fn opening(tau: f64, t0: f64, phi: f64) -> Self {
        Self::new(Self::opening_x(tau, t0), phi)
    }

    /// Closing after τ from τ₂₀ = `t0`: r = 1 − τ/τ₂₀, 0 once η reaches 0.
    #[inline(always)]
    pub(super) fn closing(tau: f64, t0: f64, phi: f64) -> Self {
        Self::new(Self::closing_x(tau, t0), phi)
    }

    /// r − 1 of [`EndRatio::opening`].
    #[inline(always)]
    pub(super) fn opening_x(tau: f64, t0: f64) -> f64 {
        tau / t0
    }

    /// r − 1 of [`EndRatio::closing`].
    #[inline(always)]
    pub(super) fn closing_x(tau: f64, t0: f64) -> f64 {
        (-tau / t0).max(-1.0)
    }

    /// The whole ratio from r − 1 = `x`.
    #[inline(always)]
    pub(super) fn new(x: f64, phi: f64) -> Self {
        let mut ratio = Self::pending(x);
        ratio.take_log();
        ratio.take_power(phi);
        ratio
    }

    /// The ratio with r − 1 = `x` alone; [`EndRatio::take_log`] and then
    /// [`EndRatio::take_power`] complete it (a batch takes each step for
    /// all of its segments in turn, [`super::Segment::prepare_batch`]).
    #[inline(always)]
    pub(super) fn pending(x: f64) -> Self {
        EndRatio {
            x,
            ln_r: f64::NAN,
            power: f64::NAN,
        }
    }

    /// ln r.
    #[inline(always)]
    pub(super) fn take_log(&mut self) {
        self.ln_r = libm::log1p(self.x);
    }

    /// r^φ, after [`EndRatio::take_log`].
    #[inline(always)]
    pub(super) fn take_power(&mut self, phi: f64) {
        self.power = libm::exp2(phi * self.ln_r * LOG2_E);
    }
}
