//! Choosing the dither for a rig and a loop rate (`servod tune dither`).
//!
//! The candidates are the dither frequencies servod's rectangular dither
//! can play at the loop rate, f = loop_hz / (2n), n = 1 … [`MAX_HALF_PERIOD_CYCLES`]
//! (the current flips every n cycles; [`ControlConfig::validate`] decides
//! which are allowed, the rules are not repeated here), times the
//! amplitudes the caller lists. For each, [`evaluate`] computes what the
//! scheduler would ([`dither_model`]: the pilot's spool trapezoid,
//! mΩ of Eq. 26, α and β of Eq. 46, K_v and T_v of Eq. 49) and the
//! position ripple of the piston while it holds ([`ripple_amplitude_m`]),
//! and checks it against five constraints:
//!
//! 1. **mΩ ≥ the valve's corner** ([`MIN_M_OMEGA`]): the piston's mass
//!    filters the dither, so that it moves with the average velocity that
//!    the equivalent transfer function G_v = K_v/(1 + T_v s) of Eq. 48
//!    describes (the paper's advice; what the Pair shows is in the
//!    constant's docs and docs/analysis-dither.md §8).
//! 2. **ripple ≤ the bound** the caller gives.
//! 3. **the spool crosses null** at the working offset: |y_w| < H, the
//!    fitted trapezoid's height (r = y_d/y_m < 1, the analysis' own limit,
//!    `DitherError::OffsetRatioOutOfRange`). y_w is the offset current the
//!    caller gives times the pilot's gain, plus the offset that holds the
//!    rig's static load, y_d/y₀ = βλ/α (Eq. 46 with q_T = 0).
//! 4. **the stroke holds it**: dither and working offset within
//!    [`schedule::SPOOL_LIMIT_FRACTION`] of the spool stroke.
//! 5. **the loop is slow against the dither**: the scheduled loop gain K
//!    ([`schedule::compute`] with this dither) at most
//!    [`MAX_LOOP_GAIN_PER_DITHER_RAD`] times ω, Eq. 47's premise that the
//!    average motion changes slowly over a dither period.
//!
//! [`select`] takes, of those that pass, the one with the **smallest
//! predicted ripple** (ties: the larger amplitude, which keeps the spool
//! crossing null over a wider range of offsets). The ripple is what the
//! dither costs at the output; the other constraints are what it must do.
//!
//! # The ripple (derived here)
//!
//! Holding (q_T = 0), the spool moves as y_d + T(θ). In each half wave the
//! valve opens one way and closes again at η = 0, and the closed valve stops
//! the piston (Eq. 3: q = 0 where η = 0), so the velocity keeps one sign
//! over each half and returns to 0 at its end. The position therefore rises
//! monotonically over the positive half and falls back over the negative
//! one: its peak-to-peak is the displacement of one half wave, which the
//! dither analysis already has, ζ(r, λ) being that displacement divided by
//! the normalized period τ_T = 2π/Ω (Eqs. 34–41):
//!
//! ```text
//! x_pp = y₀ · ξ_half = y₀ · ζ(r, λ) · 2π/Ω,    ripple amplitude = x_pp / 2
//! ```
//!
//! with ζ(r, λ) of the positive half (equal to the negative half's while
//! holding). Its limits (r = 0, no static load; tests check both):
//!
//! * mΩ → 0, a massless piston, q = η/√2: ξ_half is the half wave's area
//!   over √2 Ω, x_pp = H (π − θ_s) K_q √Δ / (√2 A_a ω): ∝ amplitude/f.
//! * mΩ → ∞, a heavy piston accelerated by the full pressure while the
//!   valve is open, q = θ/mΩ over the half period π: ξ_half = π²/(2 mΩ Ω),
//!   x_pp = π² A_a Δ / (2 M_l ω²): independent of the amplitude, ∝ 1/f².
//!
//! So the ripple falls with the frequency and, once mΩ is large, no longer
//! grows with the amplitude: the paper's advice (Sec. 5(2)) that y₀ be
//! small, ω high and mΩ above 10.

use crate::analysis::dither::Dither;
use crate::analysis::normalize::Normalization;
use crate::analysis::trapezoid::{height_ratio, Trapezoid};
use crate::control::config::{ConfigError, ControlConfig, DitherConfig};
use crate::control::dither_signal::DitherTrapezoid;
use crate::control::schedule::{self, AlphaBeta, Schedule, SPOOL_LIMIT_FRACTION};
pub use crate::control::schedule::{dither_model, DitherModel};
use crate::plant::PilotConfig;
use crate::rig::Rig;

/// The smallest mΩ taken: the corner of the valve's frequency response
/// (Eq. 33 puts it at mΩ = 3, the exact −3 dB point is 2.898, Fig. 5).
/// Above it the piston's mass filters the dither (the first harmonic of
/// its velocity falls as 1/mΩ) and the piston moves with the average
/// velocity of Eqs. 46–48, as Eq. 47 assumes; below it the piston follows
/// the dither's spool motion at full flow. This is the paper's criterion,
/// not a failure measured here: in the Pair (default rig, 1 kHz) the
/// closed loop's 1 mm step follows the equivalent model within 8.1 % at
/// every mΩ tried (0.04 to 14; 4.3 % where K/ω ≤ 0.9), and [`ripple_amplitude_m`] holds within
/// 10 % down to mΩ = 0.47 at 500 Hz; what breaks the prediction is the
/// loop's speed ([`MAX_LOOP_GAIN_PER_DITHER_RAD`]). Docs:
/// docs/analysis-dither.md §8.
pub const MIN_M_OMEGA: f64 = 3.0;

/// The largest loop gain per dither angular frequency, K/ω: Eq. 47 needs
/// the average motion slow against the dither period. Measured in the Pair
/// (default rig, 1 kHz), the closed-loop ripple departs from
/// [`ripple_amplitude_m`] by −10 … −1 % at K/ω = 0.11 (500 Hz), +3 … +19 %
/// at 0.22 (250 Hz), +15 … +39 % at 0.45 (125 Hz; the loop answers the
/// ripple it samples) and −8 … −24 % at 0.89 (62.5 Hz; it suppresses part
/// of it).
pub const MAX_LOOP_GAIN_PER_DITHER_RAD: f64 = 0.25;

/// The slowest candidate frequency: loop_hz / (2 · this).
pub const MAX_HALF_PERIOD_CYCLES: u32 = 16;

/// What the tuning is asked for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Request {
    /// The valve and actuator.
    pub rig: Rig,
    /// The pilot stage that turns the dither current into spool motion.
    pub pilot: PilotConfig,
    /// The controller's configuration (loop rate, current limit, …); its
    /// dither is replaced by each candidate's.
    pub control: ControlConfig,
    /// Largest allowed ripple amplitude of the piston while holding, m.
    pub ripple_bound_m: f64,
    /// Offset current at which the spool must still cross null, A (added
    /// to the offset that holds the rig's static load).
    pub offset_a: f64,
    /// The validity threshold on mΩ (normally [`MIN_M_OMEGA`]).
    pub min_m_omega: f64,
}

impl Request {
    /// A request for `rig` and `pilot` at `control`'s loop rate, with the
    /// ripple bound and offset given and the measured thresholds.
    pub fn new(
        rig: Rig,
        pilot: PilotConfig,
        control: ControlConfig,
        ripple_bound_m: f64,
        offset_a: f64,
    ) -> Request {
        Request {
            rig,
            pilot,
            control,
            ripple_bound_m,
            offset_a,
            min_m_omega: MIN_M_OMEGA,
        }
    }
}

/// Why a candidate was not taken.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// Meets every constraint.
    Pass,
    /// servod would refuse the configuration (not a divisor of the loop
    /// rate, amplitude not below the current limit).
    Refused(ConfigError),
    /// α, β or the ripple could not be computed (mΩ outside the analysis).
    NotComputable,
    /// mΩ below the validity threshold.
    MOmegaBelow {
        /// The threshold.
        threshold: f64,
    },
    /// The dither and the working offset leave no room in the stroke.
    Stroke {
        /// Dither command plus working offset, m.
        needed_m: f64,
        /// What the stroke allows, m.
        allowed_m: f64,
    },
    /// The spool no longer crosses null at the working offset.
    NullNotCrossed {
        /// Working offset over the trapezoid's height (≥ 1).
        offset_ratio: f64,
    },
    /// The predicted ripple exceeds the bound.
    RippleAbove {
        /// The bound, m.
        bound_m: f64,
    },
    /// The scheduled loop is too fast for the dither: K/ω above
    /// [`MAX_LOOP_GAIN_PER_DITHER_RAD`].
    LoopTooFast {
        /// K/ω of this candidate.
        ratio: f64,
    },
}

/// One candidate dither and what it predicts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// The dither (frequency, amplitude).
    pub dither: DitherConfig,
    /// Loop cycles per half period of the dither.
    pub half_period_cycles: u32,
    /// Spool trapezoid, mΩ, α, β, K_v, T_v (Eq. 49).
    pub model: DitherModel,
    /// Working offset over the trapezoid's height, y_w/H.
    pub offset_ratio: f64,
    /// Predicted ripple amplitude of the piston while holding (half its
    /// peak-to-peak), m; NaN when it cannot be computed.
    pub ripple_m: f64,
    /// The gain schedule it gives ([`schedule::compute`]), computed once
    /// the other constraints pass.
    pub schedule: Option<Schedule>,
    /// The schedule's loop gain per dither angular frequency, K/ω (with
    /// the schedule).
    pub loop_gain_per_dither_rad: Option<f64>,
    /// The outcome.
    pub verdict: Verdict,
}

/// The candidate frequencies at `loop_hz`: (n, loop_hz / (2n)) for
/// n = 1 … [`MAX_HALF_PERIOD_CYCLES`], fastest first.
pub fn frequencies(loop_hz: f64) -> impl Iterator<Item = (u32, f64)> {
    (1..=MAX_HALF_PERIOD_CYCLES).map(move |n| (n, loop_hz / (2.0 * f64::from(n))))
}

/// The position ripple amplitude (half the peak-to-peak, m) of the piston
/// of `rig` holding under the dither whose spool trapezoid is `trapezoid`
/// at `frequency_hz` (mΩ `m_omega`), the spool offset by `offset_ratio`
/// (y_d/H) under the rig's static load: y₀ ζ(r, λ) 2π/Ω / 2 (module docs).
/// None when the analysis cannot compute it (mΩ or r outside its range).
pub fn ripple_amplitude_m(
    rig: &Rig,
    trapezoid: &DitherTrapezoid,
    frequency_hz: f64,
    m_omega: f64,
    offset_ratio: f64,
) -> Option<f64> {
    let y0 = trapezoid.equivalent_amplitude_m;
    if !(y0 > 0.0 && frequency_hz > 0.0) {
        return None;
    }
    let dither = Dither::with_trapezoid(Trapezoid {
        ramp_angle_rad: trapezoid.ramp_angle_rad,
        height_ratio: height_ratio(trapezoid.ramp_angle_rad),
    });
    let n = Normalization::new(rig, y0);
    let omega = n.omega_from_rad_s(2.0 * core::f64::consts::PI * frequency_hz);
    let zeta = dither
        .zeta_loaded(m_omega, offset_ratio, rig.load_ratio())
        .ok()?
        .total();
    let half_wave_xi = zeta * 2.0 * core::f64::consts::PI / omega;
    Some(0.5 * n.displacement_from_xi(half_wave_xi))
}

/// Evaluates the dither `dither` for `request` (see the module docs).
pub fn evaluate(
    request: &Request,
    dither: DitherConfig,
    coefficients: &impl AlphaBeta,
) -> Candidate {
    let mut control = request.control;
    control.dither = dither;
    let half_period_cycles = control.dither_half_period_cycles();
    let model = dither_model(&request.rig, &request.pilot, &dither, coefficients);
    let height = model.trapezoid.height_m;
    let y0 = model.trapezoid.equivalent_amplitude_m;
    // The offset that holds the static load: q_T = 0 in Eq. 46.
    let hold_m = model.beta / model.alpha * request.rig.load_ratio() * y0;
    let gain = schedule::pilot_gain_m_per_a(&request.rig, &request.pilot);
    let working_m = libm::fabs(hold_m) + libm::fabs(request.offset_a) * gain;
    let offset_ratio = working_m / height;
    let ripple_m = ripple_amplitude_m(
        &request.rig,
        &model.trapezoid,
        dither.frequency_hz,
        model.m_omega,
        hold_m / height,
    )
    .unwrap_or(f64::NAN);
    let needed_m = dither.amplitude_a * gain + working_m;
    let allowed_m = SPOOL_LIMIT_FRACTION * request.rig.spool_stroke_m;
    let mut verdict = if let Err(e) = control.validate() {
        Verdict::Refused(e)
    } else if !(model.alpha.is_finite()
        && model.beta.is_finite()
        && model.alpha > 0.0
        && ripple_m.is_finite())
    {
        Verdict::NotComputable
    } else if model.m_omega < request.min_m_omega {
        Verdict::MOmegaBelow {
            threshold: request.min_m_omega,
        }
    } else if needed_m > allowed_m {
        Verdict::Stroke {
            needed_m,
            allowed_m,
        }
    } else if offset_ratio >= 1.0 {
        Verdict::NullNotCrossed { offset_ratio }
    } else if ripple_m > request.ripple_bound_m {
        Verdict::RippleAbove {
            bound_m: request.ripple_bound_m,
        }
    } else {
        Verdict::Pass
    };
    let mut schedule = None;
    let mut loop_gain_per_dither_rad = None;
    if verdict == Verdict::Pass {
        let s = schedule::compute(&request.rig, &request.pilot, &control, None, coefficients);
        let ratio = s.loop_gain_per_s / (2.0 * core::f64::consts::PI * dither.frequency_hz);
        if ratio > MAX_LOOP_GAIN_PER_DITHER_RAD {
            verdict = Verdict::LoopTooFast { ratio };
        }
        schedule = Some(s);
        loop_gain_per_dither_rad = Some(ratio);
    }
    Candidate {
        dither,
        half_period_cycles,
        model,
        offset_ratio,
        ripple_m,
        schedule,
        loop_gain_per_dither_rad,
        verdict,
    }
}

/// The amplitudes tried by default: k/40 of the pilot's rated current,
/// k = 1 … 16 (0.25 mA to 4 mA on the Fig. 11 pilot).
pub fn default_amplitudes_a(pilot: &PilotConfig) -> impl Iterator<Item = f64> {
    let step = pilot.rated_current_a / 40.0;
    (1..=16).map(move |k| f64::from(k) * step)
}

/// The index of the chosen candidate: of those that pass, the smallest
/// predicted ripple, ties to the larger amplitude. None when none passes.
pub fn select(candidates: &[Candidate]) -> Option<usize> {
    let mut best: Option<usize> = None;
    for (i, c) in candidates.iter().enumerate() {
        if c.verdict != Verdict::Pass {
            continue;
        }
        let better = match best {
            None => true,
            Some(b) => {
                let o = &candidates[b];
                c.ripple_m < o.ripple_m
                    || (c.ripple_m == o.ripple_m && c.dither.amplitude_a > o.dither.amplitude_a)
            }
        };
        if better {
            best = Some(i);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::transfer_function::alpha_beta;
    use core::f64::consts::{PI, SQRT_2};

    fn request(ripple_bound_m: f64, offset_a: f64) -> Request {
        Request::new(
            Rig::FIG11,
            PilotConfig::DEFAULT,
            ControlConfig::DEFAULT,
            ripple_bound_m,
            offset_a,
        )
    }

    fn trapezoid(height_m: f64, ramp_angle_rad: f64) -> DitherTrapezoid {
        DitherTrapezoid {
            height_m,
            ramp_angle_rad,
            equivalent_amplitude_m: height_m / height_ratio(ramp_angle_rad),
        }
    }

    /// mΩ of a dither of the trapezoid `t` at `frequency_hz` on `rig`.
    fn m_omega(rig: &Rig, t: &DitherTrapezoid, frequency_hz: f64) -> f64 {
        Normalization::new(rig, t.equivalent_amplitude_m)
            .m_omega_from_rad_s(2.0 * PI * frequency_hz)
    }

    #[test]
    fn ripple_meets_the_massless_limit() {
        let mut rig = Rig::FIG11;
        rig.load_mass_kg = 1e-6;
        let t = trapezoid(50e-6, 0.5);
        let f = 250.0;
        let mo = m_omega(&rig, &t, f);
        assert!(mo < 1e-4, "{mo}");
        let got = ripple_amplitude_m(&rig, &t, f, mo, 0.0).unwrap();
        let pp =
            t.height_m * (PI - t.ramp_angle_rad) * rig.tau_per_second() / (SQRT_2 * 2.0 * PI * f);
        assert!(
            (got / (0.5 * pp) - 1.0).abs() < 1e-6,
            "{got} vs {}",
            0.5 * pp
        );
    }

    #[test]
    fn ripple_meets_the_heavy_piston_limit() {
        let mut rig = Rig::FIG11;
        rig.load_mass_kg = 1e5;
        let t = trapezoid(50e-6, 0.5);
        let f = 250.0;
        let mo = m_omega(&rig, &t, f);
        assert!(mo > 1e4, "{mo}");
        let got = ripple_amplitude_m(&rig, &t, f, mo, 0.0).unwrap();
        let w = 2.0 * PI * f;
        let pp = PI * PI * rig.piston_area_m2 * rig.effective_pressure_pa()
            / (2.0 * rig.load_mass_kg * w * w);
        assert!(
            (got / (0.5 * pp) - 1.0).abs() < 1e-3,
            "{got} vs {}",
            0.5 * pp
        );
    }

    #[test]
    fn every_candidate_frequency_is_one_servod_accepts() {
        for loop_hz in [1000.0, 2000.0, 500.0] {
            let mut c = ControlConfig::DEFAULT;
            c.loop_hz = loop_hz;
            for (n, f) in frequencies(loop_hz) {
                c.dither.frequency_hz = f;
                assert_eq!(c.validate(), Ok(()), "{f} Hz at {loop_hz} Hz");
                assert_eq!(c.dither_half_period_cycles(), n);
            }
        }
    }

    #[test]
    fn each_constraint_rejects_with_its_reason() {
        let r = request(1.0, 0.0);
        let at = |amplitude_a: f64, frequency_hz: f64| {
            evaluate(
                &r,
                DitherConfig {
                    amplitude_a,
                    frequency_hz,
                },
                &alpha_beta,
            )
            .verdict
        };
        assert!(matches!(
            at(1.5e-3, 300.0),
            Verdict::Refused(ConfigError::DitherNotDivisor { .. })
        ));
        assert!(matches!(at(0.02, 500.0), Verdict::Refused(_)));
        assert_eq!(at(0.25e-3, 500.0), Verdict::MOmegaBelow { threshold: 3.0 });
        assert!(matches!(at(3e-3, 125.0), Verdict::LoopTooFast { ratio } if ratio > 0.3));
        assert_eq!(at(1.5e-3, 500.0), Verdict::Pass);
        let tight = request(1e-6, 0.0);
        assert_eq!(
            evaluate(
                &tight,
                DitherConfig {
                    amplitude_a: 1.5e-3,
                    frequency_hz: 500.0
                },
                &alpha_beta
            )
            .verdict,
            Verdict::RippleAbove { bound_m: 1e-6 }
        );
        // 2 mA of offset is 120 µm of spool, beyond a 1.5 mA dither's
        // 75 µm trapezoid.
        let offset = request(1.0, 2e-3);
        let c = evaluate(
            &offset,
            DitherConfig {
                amplitude_a: 1.5e-3,
                frequency_hz: 500.0,
            },
            &alpha_beta,
        );
        assert!(
            matches!(c.verdict, Verdict::NullNotCrossed { offset_ratio } if offset_ratio > 1.0),
            "{c:?}"
        );
        let wide = request(1.0, 8e-3);
        let c = evaluate(
            &wide,
            DitherConfig {
                amplitude_a: 4e-3,
                frequency_hz: 500.0,
            },
            &alpha_beta,
        );
        assert!(matches!(c.verdict, Verdict::Stroke { .. }), "{c:?}");
    }

    #[test]
    fn select_takes_the_smallest_ripple_that_passes() {
        let r = request(1e-5, 0.0);
        let all: [Candidate; 4] = [
            (1.5e-3, 500.0),
            (0.25e-3, 500.0),
            (1.0e-3, 500.0),
            (1.5e-3, 250.0),
        ]
        .map(|(amplitude_a, frequency_hz)| {
            evaluate(
                &r,
                DitherConfig {
                    amplitude_a,
                    frequency_hz,
                },
                &alpha_beta,
            )
        });
        // 0.25 mA ripples least but is below the mΩ threshold.
        assert!(all[1].ripple_m < all[2].ripple_m);
        assert_eq!(select(&all), Some(2));
        assert!(all[2].schedule.is_some());
        let none = request(1e-9, 0.0);
        let c = [evaluate(
            &none,
            DitherConfig {
                amplitude_a: 1e-3,
                frequency_hz: 500.0,
            },
            &alpha_beta,
        )];
        assert_eq!(select(&c), None);
    }
}
