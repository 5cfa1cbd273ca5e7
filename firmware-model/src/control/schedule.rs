//! Gain scheduling from the equivalent transfer function (Eqs. 33, 49).
//!
//! The valve + piston is modelled as v = K_v/(1 + T_v s) · y_d and the
//! position as x = v/s. A proportional position law y_d = K_p e closes the
//! loop on `T_v s² + s + K = 0` with loop gain K = K_p K_v, whose damping is
//! ζ = 1/(2√(K T_v)). The scheduler picks
//!
//! ```text
//! K = min( 1/(4 ζ² T_v),               the configured damping
//!          φ_budget / T_delay )         the phase the delay may take at crossover
//! ```
//!
//! with T_delay = `delay_cycles` / loop rate. K_v and T_v come from Eq. 33
//! without dither (with y₀ = the usable stroke: the slowest case) and from
//! Eq. 49 with dither (α, β at the dither's mΩ), using the measured supply
//! pressure when there is one. The schedule is recomputed off the real-time
//! path (supply drift, dither or mass change, reload) and handed over whole.

use crate::analysis::normalize::Normalization;
use crate::analysis::response::{Breakpoint, Propagator};
use crate::analysis::transfer_function;
use crate::control::config::{ControlConfig, DitherConfig};
use crate::control::dither_signal::{self, DitherTrapezoid, PilotResponse};
use crate::plant::PilotConfig;
use crate::rig::Rig;

/// Why the gain was bounded where it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GainLimit {
    /// The configured damping ratio sets the gain.
    Damping,
    /// The transport delay's phase budget sets the gain (the loop is then
    /// better damped than configured).
    Delay,
}

/// α and β of Eqs. 46/49 at a given mΩ for a dither trapezoid whose sides
/// take `ramp_angle_rad`: supplied by the caller (the daemon computes them
/// exactly off the real-time path, tests may pass fixed values).
pub trait AlphaBeta {
    /// (α, β) at `m_omega` for the trapezoid of side `ramp_angle_rad`.
    fn alpha_beta(&self, m_omega: f64, ramp_angle_rad: f64) -> (f64, f64);
}

impl<F: Fn(f64, f64) -> (f64, f64)> AlphaBeta for F {
    fn alpha_beta(&self, m_omega: f64, ramp_angle_rad: f64) -> (f64, f64) {
        self(m_omega, ramp_angle_rad)
    }
}

/// One gain schedule: everything the law needs, and what it predicts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Schedule {
    /// K_v, 1/s.
    pub kv_per_s: f64,
    /// T_v, s.
    pub tv_s: f64,
    /// The dither's mΩ (0 without dither).
    pub m_omega: f64,
    /// The dither's spool trapezoid (height 0 without dither).
    pub dither: DitherTrapezoid,
    /// K_p: spool opening per position error, m/m.
    pub kp: f64,
    /// The same as a current per position error, A/m.
    pub gain_a_per_m: f64,
    /// Loop gain K = K_p K_v, 1/s.
    pub loop_gain_per_s: f64,
    /// What bounded the gain.
    pub limited_by: GainLimit,
    /// ζ of the closed loop with this gain (≥ the configured one when the
    /// delay bounds the gain).
    pub damping_ratio: f64,
    /// Time constant of the closed loop's slowest pole, s.
    pub closed_loop_time_constant_s: f64,
    /// Largest average spool opening |y_d| the law may command, m
    /// ([`SPOOL_LIMIT_FRACTION`] of the stroke minus the dither's commanded
    /// height).
    pub spool_limit_m: f64,
    /// Spool displacement per torque-motor current, m/A.
    pub gain_m_per_a: f64,
    /// Supply pressure the schedule was computed for, Pa.
    pub supply_pressure_pa: f64,
    /// Load mass the schedule was computed for, kg.
    pub load_mass_kg: f64,
    /// Average piston velocity (m/s) at the spool offsets
    /// y_d = k · `spool_limit_m` / 16, k = 0..=16: the valve's static map
    /// with the dither, from the exact solutions (see [`steady_velocity_map`]).
    pub steady_velocity_m_s: [f64; STEADY_MAP_POINTS],
    /// The step response's time constant per metre of spool opening (Eq. 15:
    /// T = 0.527 K_q y M_l/(A_a² √Δ), proportional to y), s/m. Where the
    /// offset exceeds the dither's height the spool no longer crosses zero and
    /// the velocity lags by this, not by the dither's T_v.
    pub step_time_constant_s_per_m: f64,
}

/// The fraction of the stroke the law may command (offset plus dither).
pub const SPOOL_LIMIT_FRACTION: f64 = 0.98;

/// Points of [`Schedule::steady_velocity_m_s`].
pub const STEADY_MAP_POINTS: usize = 17;

/// Most periods evaluated in search of the periodic steady state.
const MAP_MAX_PERIODS: usize = 60;

/// The periodic steady state of a period map `(q, mean?) ↦ (q_end, mean)`: the
/// fixed point q* = q_end(q*), solved directly by the secant method on
/// q_end(q) − q (from q = 0 and one step of the map), and the mean velocity
/// of the period that starts there. Where the spool crosses zero in each
/// period the valve closes and q_end does not depend on q: the second
/// evaluation is already the fixed point. Where it does not cross, q_end is
/// a smooth contraction whose rate may be close to 1 (the mass's lag spans
/// many dither periods): iterating the map would take hundreds of periods,
/// the secant a handful. None when a period cannot be solved or no fixed
/// point is found.
fn periodic_mean(period: impl Fn(f64, bool) -> Option<(f64, f64)>) -> Option<f64> {
    let settled = |a: f64, b: f64| libm::fabs(a - b) <= 1e-13 * libm::fmax(libm::fabs(b), 1e-9);
    let end = |q: f64| period(q, false).map(|(q_end, _)| q_end);
    let (x0, f0) = (0.0, end(0.0)?);
    let f1 = end(f0)?;
    if settled(f1, f0) {
        // The period from f0 ends at f0: it is the periodic one.
        return Some(period(f0, true)?.1);
    }
    let (mut x0, mut x1) = (x0, f0);
    let (mut g0, mut g1) = (f0 - x0, f1 - x1);
    for _ in 0..MAP_MAX_PERIODS {
        let x2 = if g1 != g0 {
            x1 - g1 * (x1 - x0) / (g1 - g0)
        } else {
            x1 + g1
        };
        let f2 = end(x2)?;
        if settled(f2, x2) {
            return Some(period(x2, true)?.1);
        }
        (x0, g0) = (x1, g1);
        (x1, g1) = (x2, f2 - x2);
    }
    None
}

/// The valve's static map with the dither: the average piston velocity over
/// one period of the periodic response to the spool motion y_d + trapezoid
/// (height `dither.height_m`, sides `dither.ramp_angle_rad`, at
/// `frequency_hz`), for each offset of the map. Exact solutions on every
/// straight piece ([`crate::analysis::response`]); where the offset exceeds the
/// dither's height the spool no longer crosses zero and the map tends to
/// Eq. 33's K_v (no dither). Without dither it is exactly v = K_v y_d.
pub fn steady_velocity_map(
    rig: &Rig,
    dither: &DitherTrapezoid,
    frequency_hz: f64,
    spool_limit_m: f64,
) -> [f64; STEADY_MAP_POINTS] {
    let mut map = [0.0; STEADY_MAP_POINTS];
    let kv0 = transfer_function::no_dither_gain_per_s(rig);
    if dither.height_m <= 0.0 {
        for (k, v) in map.iter_mut().enumerate() {
            *v = kv0 * spool_limit_m * k as f64 / (STEADY_MAP_POINTS - 1) as f64;
        }
        return map;
    }
    let n = Normalization::new(rig, dither.height_m);
    let omega_tau = n.omega_from_rad_s(2.0 * core::f64::consts::PI * frequency_hz);
    let period_tau = 2.0 * core::f64::consts::PI / omega_tau;
    let side_tau = 2.0 * dither.ramp_angle_rad / omega_tau;
    for (k, slot) in map.iter_mut().enumerate().skip(1) {
        let offset = n.eta_from_spool(spool_limit_m * k as f64 / (STEADY_MAP_POINTS - 1) as f64);
        // One period: −1 → +1 over 2θ, hold, +1 → −1, hold (about the offset).
        let bps = [
            Breakpoint {
                tau: 0.0,
                eta: offset - 1.0,
            },
            Breakpoint {
                tau: side_tau,
                eta: offset + 1.0,
            },
            Breakpoint {
                tau: 0.5 * period_tau,
                eta: offset + 1.0,
            },
            Breakpoint {
                tau: 0.5 * period_tau + side_tau,
                eta: offset - 1.0,
            },
            Breakpoint {
                tau: period_tau,
                eta: offset - 1.0,
            },
        ];
        // One period from the velocity q at its start: q at its end and,
        // when asked (the displacements cost most), the mean velocity over
        // it; None where a segment cannot be solved.
        let period = |q: f64, mean: bool| -> Option<(f64, f64)> {
            let mut propagator = Propagator::new(&bps, n.m(), rig.load_ratio(), q).ok()?;
            if !mean {
                propagator = propagator.velocity_only();
            }
            let (mut q_end, mut xi) = (q, 0.0);
            for piece in propagator {
                let p = piece.ok()?;
                q_end = p.segment.q_end();
                if mean {
                    xi = p.xi_start + p.segment.displacement_end();
                }
            }
            Some((q_end, xi / period_tau))
        };
        if let Some(mean_q) = periodic_mean(period) {
            *slot = n.velocity_from_q(mean_q);
        }
    }
    map
}

impl Schedule {
    /// The velocity's time constant at spool offset `y_d_m`, s: the
    /// scheduled T_v near the origin, Eq. 15's for large openings.
    pub fn velocity_time_constant_s(&self, y_d_m: f64) -> f64 {
        let dither_tv = if self.dither.height_m > 0.0 {
            self.tv_s
        } else {
            0.0
        };
        libm::fmax(
            dither_tv,
            self.step_time_constant_s_per_m * libm::fabs(y_d_m),
        )
        .max(1e-9)
    }

    /// The average piston velocity at spool offset `y_d_m` (odd; linear
    /// between map points, m/s).
    pub fn steady_velocity(&self, y_d_m: f64) -> f64 {
        let x = libm::fabs(y_d_m) / self.spool_limit_m * (STEADY_MAP_POINTS - 1) as f64;
        let i = (libm::floor(x) as usize).min(STEADY_MAP_POINTS - 2);
        let w = libm::fmin(x - i as f64, 1.0);
        let v = self.steady_velocity_m_s[i]
            + w * (self.steady_velocity_m_s[i + 1] - self.steady_velocity_m_s[i]);
        if y_d_m < 0.0 {
            -v
        } else {
            v
        }
    }
}

/// The pilot's spool displacement per current, m/A.
pub fn pilot_gain_m_per_a(rig: &Rig, pilot: &PilotConfig) -> f64 {
    rig.spool_stroke_m / pilot.rated_current_a
}

/// Computes the schedule for `rig` (with `supply_pressure_pa` in place of
/// the rig's when measured) and `config`.
pub fn compute(
    rig: &Rig,
    pilot: &PilotConfig,
    config: &ControlConfig,
    supply_pressure_pa: Option<f64>,
    coefficients: &impl AlphaBeta,
) -> Schedule {
    let mut rig = *rig;
    if let Some(p) = supply_pressure_pa {
        // A measured supply below the friction pressure would make the
        // analysis meaningless; keep the nominal one then.
        if p > rig.friction_n / rig.piston_area_m2 * 1.01 {
            rig.supply_pressure_pa = p;
        }
    }
    let gain_m_per_a = pilot_gain_m_per_a(&rig, pilot);
    let (kv, tv, m_omega, dither) = if config.dither.is_on() {
        let d = dither_model(&rig, pilot, &config.dither, coefficients);
        (d.kv_per_s, d.tv_s, d.m_omega, d.trapezoid)
    } else {
        let g = transfer_function::sinusoid(&rig, rig.spool_stroke_m);
        let none = DitherTrapezoid {
            height_m: 0.0,
            ramp_angle_rad: 0.0,
            equivalent_amplitude_m: 0.0,
        };
        (g.gain_per_s, g.time_constant_s, 0.0, none)
    };
    let gains = Gains::choose(kv, tv, config);
    // The offset may use the stroke less what the dither commands on top
    // (its target height, which the pilot's lag rounds to the fitted H),
    // less 2 % so that the spool never sits on a stopper, which a valve
    // reports as its limit.
    let dither_command_m = if config.dither.is_on() {
        config.dither.amplitude_a * gain_m_per_a
    } else {
        0.0
    };
    let spool_limit_m = libm::fmax(
        SPOOL_LIMIT_FRACTION * rig.spool_stroke_m - dither_command_m,
        0.0,
    );
    let steady_velocity_m_s =
        steady_velocity_map(&rig, &dither, config.dither.frequency_hz, spool_limit_m);
    Schedule {
        kv_per_s: kv,
        tv_s: tv,
        m_omega,
        dither,
        kp: gains.kp,
        gain_a_per_m: gains.kp / gain_m_per_a,
        loop_gain_per_s: gains.loop_gain_per_s,
        limited_by: gains.limited_by,
        damping_ratio: gains.damping_ratio,
        closed_loop_time_constant_s: gains.closed_loop_time_constant_s,
        spool_limit_m,
        gain_m_per_a,
        supply_pressure_pa: rig.supply_pressure_pa,
        load_mass_kg: rig.load_mass_kg,
        steady_velocity_m_s,
        step_time_constant_s_per_m: transfer_function::step(&rig, 1.0).time_constant_s,
    }
}

/// What a dither makes of the valve: the spool trapezoid the pilot gives
/// it, its mΩ and the equivalent first-order model of Eq. 49.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DitherModel {
    /// The least-squares trapezoid of the spool's dither motion.
    pub trapezoid: DitherTrapezoid,
    /// mΩ of Eq. 26 with y₀ = the trapezoid's equivalent amplitude.
    pub m_omega: f64,
    /// α of Eq. 46 (Fig. 8) for that trapezoid at that mΩ.
    pub alpha: f64,
    /// β of Eq. 46 (Fig. 10) for that trapezoid at that mΩ.
    pub beta: f64,
    /// K_v of Eq. 49, 1/s.
    pub kv_per_s: f64,
    /// T_v of Eq. 49, s.
    pub tv_s: f64,
}

/// The dither `dither` (amplitude > 0) through `pilot` on `rig`: the fitted
/// spool trapezoid ([`dither_signal::trapezoid`]), its mΩ (Eq. 26) and
/// K_v = α K_q √Δ/A_a, T_v = β m/τ-per-second (Eq. 49): the model
/// [`compute`] schedules with dither, and `servod tune dither` evaluates
/// each candidate with (`control::dither_tuning`).
pub fn dither_model(
    rig: &Rig,
    pilot: &PilotConfig,
    dither: &DitherConfig,
    coefficients: &impl AlphaBeta,
) -> DitherModel {
    let trapezoid = dither_signal::trapezoid(
        dither.amplitude_a,
        dither.frequency_hz,
        &PilotResponse {
            gain_m_per_a: pilot_gain_m_per_a(rig, pilot),
            time_constant_s: pilot.time_constant_s,
            slew_m_s: pilot.slew_limit_m_s(),
        },
    );
    let n = Normalization::new(rig, trapezoid.equivalent_amplitude_m);
    let m_omega = n.m_omega_from_rad_s(2.0 * core::f64::consts::PI * dither.frequency_hz);
    let (alpha, beta) = coefficients.alpha_beta(m_omega, trapezoid.ramp_angle_rad);
    DitherModel {
        trapezoid,
        m_omega,
        alpha,
        beta,
        // Eq. 49.
        kv_per_s: alpha * rig.tau_per_second(),
        tv_s: n.time_from_tau(beta * n.m()),
    }
}

/// The gain choice of the module doc for one model K_v, T_v.
struct Gains {
    kp: f64,
    loop_gain_per_s: f64,
    limited_by: GainLimit,
    damping_ratio: f64,
    closed_loop_time_constant_s: f64,
}

impl Gains {
    fn choose(kv: f64, tv: f64, config: &ControlConfig) -> Gains {
        let zeta = config.damping_ratio;
        let k_damping = 1.0 / (4.0 * zeta * zeta * tv);
        let t_delay = config.delay_cycles / config.loop_hz;
        let k_delay = if t_delay > 0.0 {
            config.delay_phase_budget_rad / t_delay
        } else {
            f64::INFINITY
        };
        let (k, limited_by) = if k_damping <= k_delay {
            (k_damping, GainLimit::Damping)
        } else {
            (k_delay, GainLimit::Delay)
        };
        let disc = 1.0 - 4.0 * tv * k;
        Gains {
            kp: k / kv,
            loop_gain_per_s: k,
            limited_by,
            damping_ratio: 1.0 / (2.0 * libm::sqrt(k * tv)),
            closed_loop_time_constant_s: if disc > 0.0 {
                2.0 * tv / (1.0 - libm::sqrt(disc))
            } else {
                2.0 * tv
            },
        }
    }
}

impl Schedule {
    /// This schedule for a measured model (`control::tracking`): K_v and,
    /// where resolved, T_v replaced, the gains chosen for them as
    /// [`compute`] chooses them for the analysis' model; the valve's
    /// static map scaled by the ratio of the gains. `None` when the
    /// estimate is not a model (K_v or T_v not finite and > 0).
    pub fn retuned(
        &self,
        kv_per_s: f64,
        tv_s: Option<f64>,
        config: &ControlConfig,
    ) -> Option<Schedule> {
        let tv = tv_s.unwrap_or(self.tv_s);
        if !(kv_per_s.is_finite() && kv_per_s > 0.0 && tv.is_finite() && tv > 0.0) {
            return None;
        }
        let gains = Gains::choose(kv_per_s, tv, config);
        let ratio = kv_per_s / self.kv_per_s;
        let mut s = *self;
        s.kv_per_s = kv_per_s;
        s.tv_s = tv;
        s.kp = gains.kp;
        s.gain_a_per_m = gains.kp / self.gain_m_per_a;
        s.loop_gain_per_s = gains.loop_gain_per_s;
        s.limited_by = gains.limited_by;
        s.damping_ratio = gains.damping_ratio;
        s.closed_loop_time_constant_s = gains.closed_loop_time_constant_s;
        s.steady_velocity_m_s.iter_mut().for_each(|v| *v *= ratio);
        Some(s)
    }

    /// Whether a newly measured supply pressure has drifted far enough from
    /// the one this schedule used to warrant a new schedule.
    pub fn supply_drifted(&self, measured_pa: f64, fraction: f64) -> bool {
        libm::fabs(measured_pa - self.supply_pressure_pa) > fraction * self.supply_pressure_pa
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn retuned_for_the_same_model_is_the_same_schedule_and_scales_the_gain() {
        let rig = crate::rig::Rig::FIG11;
        let pilot = PilotConfig::default();
        let config = ControlConfig::DEFAULT;
        let s = compute(&rig, &pilot, &config, None, &|_: f64, _: f64| (0.4, 0.9));
        assert_eq!(s.retuned(s.kv_per_s, Some(s.tv_s), &config), Some(s));
        // Half the gain, same lag: the loop gain K = K_p K_v is kept, so
        // K_p doubles.
        let half = s.retuned(s.kv_per_s / 2.0, None, &config).unwrap();
        assert!((half.kp / s.kp - 2.0).abs() < 1e-12);
        assert_eq!(half.loop_gain_per_s, s.loop_gain_per_s);
        assert!((half.steady_velocity_m_s[3] / s.steady_velocity_m_s[3] - 0.5).abs() < 1e-12);
        assert_eq!(s.retuned(f64::NAN, None, &config), None);
        assert_eq!(s.retuned(1.0, Some(0.0), &config), None);
    }

    fn no_dither() -> ControlConfig {
        let mut c = ControlConfig::DEFAULT;
        c.dither.amplitude_a = 0.0;
        c
    }

    /// Peak overshoot (fraction of the step) of T ẍ + ẋ = K_p K_v (1 − x)
    /// from rest, integrated with classical Runge–Kutta at T/2000 for 40 T.
    fn simulated_overshoot(kp: f64, kv: f64, tv: f64) -> f64 {
        let f = |x: f64, v: f64| (v, (kp * kv * (1.0 - x) - v) / tv);
        let dt = tv / 2000.0;
        let (mut x, mut v, mut peak) = (0.0f64, 0.0f64, 0.0f64);
        for _ in 0..80_000 {
            let (a1, b1) = f(x, v);
            let (a2, b2) = f(x + 0.5 * dt * a1, v + 0.5 * dt * b1);
            let (a3, b3) = f(x + 0.5 * dt * a2, v + 0.5 * dt * b2);
            let (a4, b4) = f(x + dt * a3, v + dt * b3);
            x += dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
            v += dt / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4);
            peak = peak.max(x);
        }
        peak - 1.0
    }

    #[test]
    fn damping_bound_gives_the_configured_zeta() {
        let mut c = no_dither();
        c.delay_cycles = 0.0;
        let s = compute(&Rig::FIG11, &PilotConfig::DEFAULT, &c, None, &|_, _| {
            (0.0, 0.0)
        });
        assert_eq!(s.limited_by, GainLimit::Damping);
        assert!((s.damping_ratio - c.damping_ratio).abs() < 1e-12);
        // The loop the law closes with K_p on the valve's K_v/(1 + T_v s)
        // and the piston's 1/s overshoots a step as a second-order system
        // of the configured ζ does: exp(−πζ/√(1 − ζ²)), 1.52 % at 0.8.
        let zeta = c.damping_ratio;
        let expected = libm::exp(-core::f64::consts::PI * zeta / libm::sqrt(1.0 - zeta * zeta));
        let got = simulated_overshoot(s.kp, s.kv_per_s, s.tv_s);
        assert!((got - expected).abs() < 1e-6, "{got} vs {expected}");
    }

    #[test]
    fn delay_bound_keeps_the_phase_budget() {
        let mut c = no_dither();
        c.loop_hz = 100.0;
        let s = compute(&Rig::FIG11, &PilotConfig::DEFAULT, &c, None, &|_, _| {
            (0.0, 0.0)
        });
        assert_eq!(s.limited_by, GainLimit::Delay);
        assert!(
            (s.loop_gain_per_s * c.delay_cycles / c.loop_hz - c.delay_phase_budget_rad).abs()
                < 1e-12
        );
        assert!(s.damping_ratio > c.damping_ratio);
    }

    #[test]
    fn supply_pressure_and_mass_change_the_schedule() {
        let c = no_dither();
        let base = compute(&Rig::FIG11, &PilotConfig::DEFAULT, &c, None, &|_, _| {
            (0.0, 0.0)
        });
        let low = compute(
            &Rig::FIG11,
            &PilotConfig::DEFAULT,
            &c,
            Some(1.0e6),
            &|_, _| (0.0, 0.0),
        );
        assert!(low.kv_per_s < base.kv_per_s);
        assert!(base.supply_drifted(1.0e6, 0.05));
        assert!(!base.supply_drifted(Rig::FIG11.supply_pressure_pa * 1.01, 0.05));
        let mut heavy = Rig::FIG11;
        heavy.load_mass_kg *= 4.0;
        let h = compute(&heavy, &PilotConfig::DEFAULT, &c, None, &|_, _| (0.0, 0.0));
        assert!(h.tv_s > 3.9 * base.tv_s);
    }

    #[test]
    fn dither_uses_alpha_and_beta_at_its_m_omega() {
        let c = ControlConfig::DEFAULT;
        let s = compute(&Rig::FIG11, &PilotConfig::DEFAULT, &c, None, &|_, _| {
            (0.5, 0.25)
        });
        assert!(s.m_omega > 0.0);
        // Eq. 49 in the rig's physical quantities: K_v = α K_q √p / A and
        // T_v = β K_q y₀ M / (A² √p), p = p_s − F_l/A (the effective
        // pressure), y₀ the dither's equivalent amplitude.
        let r = Rig::FIG11;
        let (kq, a) = (r.orifice_coefficient(), r.piston_area_m2);
        let root_p = libm::sqrt(r.effective_pressure_pa());
        let y0 = s.dither.equivalent_amplitude_m;
        let kv = 0.5 * kq * root_p / a;
        let tv = 0.25 * kq * y0 * r.load_mass_kg / (a * a * root_p);
        assert!(
            (s.kv_per_s / kv - 1.0).abs() < 1e-12,
            "{} vs {kv}",
            s.kv_per_s
        );
        assert!((s.tv_s / tv - 1.0).abs() < 1e-12, "{} vs {tv}", s.tv_s);
        // And α, β scale them alone.
        let t = compute(&r, &PilotConfig::DEFAULT, &c, None, &|_, _| (1.0, 0.75));
        assert!((t.kv_per_s / s.kv_per_s - 2.0).abs() < 1e-12);
        assert!((t.tv_s / s.tv_s - 3.0).abs() < 1e-12);
        assert!(s.spool_limit_m < Rig::FIG11.spool_stroke_m);
    }
}
