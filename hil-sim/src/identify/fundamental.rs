//! The measurements of the tests: the fundamental of the piston velocity
//! of a frequency test (Sec. 6, Fig. 12) from the sampled positions, and
//! the steady velocity and 63 % time of a step (Eq. 15); and the same
//! figures predicted by the exact analysis for a rig.
//!
//! **Fundamental from positions.** Over whole periods the position x(t)
//! is periodic plus a constant, so its first Fourier coefficient from the
//! samples x_k = x(kT), X₁ = (2/N) Σ x_k e^{−iωkT}, is the continuous one
//! up to aliasing of the harmonics N ± 1 (which fall as 1/k³ for the
//! trapezoid's response), and the velocity's fundamental is V₁ = iω X₁.
//! The spool's trapezoid crosses zero upwards y_m/v_max after the current
//! turns positive (the pilot slews at v_max), so its fundamental is
//! y₀ sin(ω(t − y_m/v_max)); the measured gain is |V₁|/y₀ (1/s) and the
//! phase arg V₁ − arg of that sine.
//!
//! **Predicted.** K_q √Δ/A_a · q₁(mΩ, θ_s) and φ₁ of
//! [`FrequencyResponse::with_ramp_angle`] for the rig (Eqs. 24–32 with the
//! pulse train's θ_s; y₀ from Eq. 20).

use core::f64::consts::PI;

use firmware_model::analysis::frequency_response::{FrequencyResponse, FrequencyResponseError};
use firmware_model::analysis::normalize::Normalization;
use firmware_model::rig_file::RigFile;

use super::plan::{pulse_trapezoid, TestKind};
use super::session::TestRecord;

/// One frequency-response point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrequencyPoint {
    /// The input's frequency, Hz.
    pub frequency_hz: f64,
    /// θ_s of the spool's trapezoid, rad.
    pub ramp_angle_rad: f64,
    /// y₀, the amplitude of the spool's fundamental, m.
    pub y0_m: f64,
    /// |V₁| / y₀, 1/s.
    pub gain_per_s: f64,
    /// Phase of V₁ relative to the spool's fundamental, rad.
    pub phase_rad: f64,
}

/// `positions_m` with each missing sample (NaN) interpolated linearly
/// between its finite neighbours (held at the ends).
fn filled(positions_m: &[f64]) -> Vec<f64> {
    let mut out = positions_m.to_vec();
    let known: Vec<usize> = (0..out.len()).filter(|&i| out[i].is_finite()).collect();
    let (Some(&first), Some(&last)) = (known.first(), known.last()) else {
        return out;
    };
    for (i, x) in out.iter_mut().enumerate() {
        if x.is_finite() {
            continue;
        }
        *x = if i < first {
            positions_m[first]
        } else if i > last {
            positions_m[last]
        } else {
            let after = known.partition_point(|&k| k < i);
            let (a, b) = (known[after - 1], known[after]);
            let w = (i - a) as f64 / (b - a) as f64;
            positions_m[a] + w * (positions_m[b] - positions_m[a])
        };
    }
    out
}

/// Samples (SYNC cycles) of one period of a frequency test.
fn period_samples(record: &TestRecord) -> Option<usize> {
    match record.test.kind {
        TestKind::Frequency {
            half_period_cycles, ..
        } => Some(2 * half_period_cycles as usize),
        TestKind::Step { .. } => None,
    }
}

/// The pilot's slew limit of a rig file, m/s.
pub fn slew_m_s(file: &RigFile) -> f64 {
    file.pilot.slew_limit_m_s()
}

/// The measured point of a frequency test (`None` for a step test), with
/// the pilot of `prior` (the valve's data: its slew limit fixes θ_s).
pub fn measured_point(
    record: &TestRecord,
    period_s: f64,
    prior: &RigFile,
) -> Option<FrequencyPoint> {
    let omega = record.test.omega_rad_s(period_s)?;
    let start = record.test.measure_from as usize;
    let end = record.test.cycles as usize;
    let filled = filled(&record.positions_m);
    let xs = filled.get(start..end)?;
    // Against a static load the piston drifts by the same distance d each
    // period: periodic plus a line. x(t + period) − x(t) = d at every
    // sample, so d is their mean over the window (its ends included).
    let per_period = period_samples(record)?;
    let window = filled.get(start..=end)?;
    let pairs = window.len().checked_sub(per_period)?;
    if pairs == 0 {
        return None;
    }
    let d: f64 = (0..pairs)
        .map(|k| window[k + per_period] - window[k])
        .sum::<f64>()
        / pairs as f64;
    let drift = d / per_period as f64;
    let n = xs.len() as f64;
    let (mut re, mut im) = (0.0, 0.0);
    for (k, x) in xs.iter().enumerate() {
        let x = x - drift * k as f64;
        let (sin, cos) = (omega * k as f64 * period_s).sin_cos();
        re += x * cos;
        im -= x * sin;
    }
    let (re, im) = (2.0 * re / n, 2.0 * im / n);
    // V₁ = iω X₁.
    let (v_re, v_im) = (-omega * im, omega * re);
    let y_m = prior.hydraulics.spool_stroke_m;
    let slew = slew_m_s(prior);
    let (ramp, y0) = pulse_trapezoid(omega, y_m, slew);
    // y₀ sin(ω(t − t_z)) = Re(−i y₀ e^{−iω t_z} e^{iωt}): phase −π/2 − ω t_z,
    // t_z the command's mean delay after the sample plus y_m/v_max.
    let delays = &record.command_delays_s;
    let delay = if delays.is_empty() {
        0.0
    } else {
        delays.iter().sum::<f64>() / delays.len() as f64
    };
    let spool_phase = -PI / 2.0 - omega * (delay + y_m / slew);
    let mut phase = v_im.atan2(v_re) - spool_phase;
    while phase > PI {
        phase -= 2.0 * PI;
    }
    while phase <= -PI {
        phase += 2.0 * PI;
    }
    Some(FrequencyPoint {
        frequency_hz: omega / (2.0 * PI),
        ramp_angle_rad: ramp,
        y0_m: y0,
        gain_per_s: v_re.hypot(v_im) / y0,
        phase_rad: phase,
    })
}

/// The point the exact analysis predicts for `rig` at `omega_rad_s`, with
/// the pilot's slew of `pilot_of` (the valve's data).
pub fn predicted_point(
    rig: &RigFile,
    omega_rad_s: f64,
    pilot_of: &RigFile,
) -> Result<FrequencyPoint, FrequencyResponseError> {
    let y_m = pilot_of.hydraulics.spool_stroke_m;
    let (ramp, y0) = pulse_trapezoid(omega_rad_s, y_m, slew_m_s(pilot_of));
    let n = Normalization::new(&rig.hydraulics, y0);
    let m_omega = n.m_omega_from_rad_s(omega_rad_s);
    let p = FrequencyResponse::with_ramp_angle(ramp)?
        .point_with_load(m_omega, rig.hydraulics.load_ratio())?;
    Ok(FrequencyPoint {
        frequency_hz: omega_rad_s / (2.0 * PI),
        ramp_angle_rad: ramp,
        y0_m: y0,
        gain_per_s: rig.hydraulics.tau_per_second() * p.gain,
        phase_rad: p.phase_rad,
    })
}

/// The figures of one step test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepFigures {
    /// Spool opening / y_m (negative: a step the other way).
    pub opening: f64,
    /// The steady velocity: least-squares slope of the last third of the
    /// held cycles, m/s.
    pub steady_velocity_m_s: f64,
    /// Time from the current step to 63.2 % of the steady velocity (the
    /// sampled velocity interpolated), s.
    pub t63_s: f64,
}

/// The figures of a step test from `positions_m` (one per cycle, the
/// record's or a model's), `None` for a frequency test or a step that
/// does not rise.
pub fn step_figures(
    record: &TestRecord,
    positions_m: &[f64],
    period_s: f64,
) -> Option<StepFigures> {
    let TestKind::Step {
        opening,
        held_cycles,
    } = record.test.kind
    else {
        return None;
    };
    let held = (held_cycles as usize).min(positions_m.len().saturating_sub(1));
    let from = held - held / 3;
    // A step against (or with) the load may go either way: in its own
    // direction every figure is positive.
    let sign = opening.signum();
    let along: Vec<f64> = filled(positions_m).iter().map(|x| sign * x).collect();
    let positions_m = along.as_slice();
    let pts = &positions_m[from..=held];
    let m = pts.len() as f64;
    let t_mean = (m - 1.0) / 2.0;
    let x_mean = pts.iter().sum::<f64>() / m;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (k, x) in pts.iter().enumerate() {
        let dt = k as f64 - t_mean;
        sxy += dt * (x - x_mean);
        sxx += dt * dt;
    }
    let steady = sxy / sxx / period_s;
    // Reported with the step's sign.
    if !(steady.is_finite() && steady > 0.0) {
        return None;
    }
    // Velocity of each cycle (x_{k+1} − x_k)/T, at mid-cycle.
    let target = (1.0 - (-1.0f64).exp()) * steady;
    let mut previous = (0.0, 0.0);
    for k in 0..held {
        let v = (positions_m[k + 1] - positions_m[k]) / period_s;
        let t = (k as f64 + 0.5) * period_s;
        if v >= target {
            let (t0, v0) = previous;
            let t63 = if v > v0 {
                t0 + (target - v0) * (t - t0) / (v - v0)
            } else {
                t
            };
            return Some(StepFigures {
                opening,
                steady_velocity_m_s: sign * steady,
                t63_s: t63,
            });
        }
        previous = (t, v);
    }
    None
}

/// [`predicted_point`] at `n` log-spaced frequencies from `lo_hz` to
/// `hi_hz`, the top clipped where θ_s would pass π/2 (the spool could no
/// longer cross its stroke in a half period); for drawing the curves.
pub fn predicted_curve(
    rig: &RigFile,
    pilot_of: &RigFile,
    lo_hz: f64,
    hi_hz: f64,
    n: usize,
) -> Result<Vec<FrequencyPoint>, FrequencyResponseError> {
    let top_hz = 0.25 * slew_m_s(pilot_of) / pilot_of.hydraulics.spool_stroke_m;
    let hi = hi_hz.min(top_hz);
    let n = n.max(2);
    (0..n)
        .map(|i| {
            let f = lo_hz * (hi / lo_hz).powf(i as f64 / (n - 1) as f64);
            predicted_point(rig, 2.0 * PI * f, pilot_of)
        })
        .collect()
}

/// One-sigma uncertainty of a measured point `(gain 1/s, phase rad)`:
/// the sensor noise `noise_std_m` (white: each Fourier coefficient of the
/// window's N samples has σ = noise √(2/N); the drift's estimate adds
/// noise √(2/(N + 1 − period))/π) and, in quadrature, the
/// sampling error of the method itself (the aliased harmonics, the
/// velocity known only at the SYNCs), estimated as the difference between
/// the same extraction on the fitted model's sampled positions
/// `model_positions_m` and the exact analysis `fitted`.
pub fn point_uncertainty(
    record: &TestRecord,
    model_positions_m: &[f64],
    period_s: f64,
    prior: &RigFile,
    noise_std_m: f64,
    fitted: &FrequencyPoint,
) -> Option<(f64, f64)> {
    let measured = measured_point(record, period_s, prior)?;
    let model = TestRecord {
        positions_m: model_positions_m.to_vec(),
        ..record.clone()
    };
    let sampled = measured_point(&model, period_s, prior)?;
    let omega = 2.0 * PI * measured.frequency_hz;
    let n = f64::from(record.test.cycles - record.test.measure_from);
    // The drift's estimate (a mean of n + 1 − period differences) leaves a
    // ramp whose fundamental is about its per-period error over π.
    let pairs = n + 1.0 - period_samples(record)? as f64;
    let drift = noise_std_m * (2.0 / pairs).sqrt() / PI;
    let sigma_x = (noise_std_m * (2.0 / n).sqrt()).hypot(drift);
    let amplitude_m = measured.gain_per_s * measured.y0_m / omega;
    let gain = (omega * sigma_x / measured.y0_m).hypot(sampled.gain_per_s - fitted.gain_per_s);
    let phase = (sigma_x / amplitude_m).hypot(sampled.phase_rad - fitted.phase_rad);
    Some((gain, phase))
}
