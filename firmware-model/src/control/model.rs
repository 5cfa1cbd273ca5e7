//! What a schedule predicts: the step response of the scheduled model
//! T(y_d) v' + v = V(y_d), x = v/s, where V is the valve's static map with
//! the dither ([`Schedule::steady_velocity`], slope K_v at the origin) and T
//! its lag ([`Schedule::velocity_time_constant_s`]: T_v of Eq. 49 near the
//! origin, Eq. 15's opening-proportional lag for large openings), under
//! the same sampled law as the
//! real loop (y_d = clamp(K_p e, ± spool limit), one cycle of transport
//! delay and a zero-order hold), and the metrics used to compare it with a
//! measured response.
//!
//! The plant is integrated exactly between command changes (it is linear
//! with piecewise-constant input), so the prediction has no step-size
//! error.

use crate::control::schedule::Schedule;

/// Metrics of a step response, accumulated sample by sample (no buffer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepMetrics {
    start_m: f64,
    step_m: f64,
    band_fraction: f64,
    t63_s: Option<f64>,
    last_outside_s: f64,
    peak_fraction: f64,
    last_t_s: f64,
    last_fraction: f64,
}

impl StepMetrics {
    /// For a step of `step_m` from `start_m` at t = 0, settling band
    /// ± `band_fraction` of the step (0.01 for 1 %).
    pub fn new(start_m: f64, step_m: f64, band_fraction: f64) -> Self {
        StepMetrics {
            start_m,
            step_m,
            band_fraction,
            t63_s: None,
            last_outside_s: 0.0,
            peak_fraction: 0.0,
            last_t_s: 0.0,
            last_fraction: 0.0,
        }
    }

    /// Adds the sample x(t), t ≥ 0 increasing.
    pub fn add(&mut self, t_s: f64, x_m: f64) {
        let fraction = (x_m - self.start_m) / self.step_m;
        let target = crate::analysis::step_ramp::ONE_TIME_CONSTANT_FRACTION;
        if self.t63_s.is_none() && fraction >= target {
            // Interpolate between the samples around the crossing.
            let span = fraction - self.last_fraction;
            let t = if span > 0.0 && t_s > self.last_t_s {
                self.last_t_s + (t_s - self.last_t_s) * (target - self.last_fraction) / span
            } else {
                t_s
            };
            self.t63_s = Some(t);
        }
        if libm::fabs(fraction - 1.0) > self.band_fraction {
            self.last_outside_s = t_s;
        }
        self.peak_fraction = libm::fmax(self.peak_fraction, fraction);
        self.last_t_s = t_s;
        self.last_fraction = fraction;
    }

    /// Time to 63.2 % of the step, s, interpolated between samples (None if
    /// never reached).
    pub fn t63_s(&self) -> Option<f64> {
        self.t63_s
    }

    /// Last time the response was outside the band, s: the settling time
    /// if the record is long enough (None if it never settled).
    pub fn settling_s(&self) -> Option<f64> {
        if self.last_outside_s >= self.last_t_s {
            None
        } else {
            Some(self.last_outside_s)
        }
    }

    /// Overshoot beyond the step, fraction of the step (0 if none).
    pub fn overshoot(&self) -> f64 {
        libm::fmax(self.peak_fraction - 1.0, 0.0)
    }
}

/// Predicts the response to a step of `step_m` at loop rate `loop_hz`,
/// sampled at every cycle for `duration_s`. The command computed from the
/// sample at t_k is applied from t_k + (delay_cycles − ½)·T on (the ½ is
/// the zero-order hold's share of the configured delay).
pub fn predict_step(
    schedule: &Schedule,
    step_m: f64,
    loop_hz: f64,
    delay_cycles: f64,
    duration_s: f64,
) -> StepMetrics {
    let period = 1.0 / loop_hz;
    let transport = libm::fmax(delay_cycles - 0.5, 0.0) * period;
    let mut metrics = StepMetrics::new(0.0, step_m, 0.01);
    let (mut x, mut v) = (0.0f64, 0.0f64);
    // Commands waiting to be applied, oldest first: (apply time, y_d).
    let mut queue = [(0.0f64, 0.0f64); 8];
    let (mut head, mut len) = (0usize, 0usize);
    let mut applied = 0.0;
    // Exact solution of T v' + v = V(y) over `dt` with y fixed.
    let advance = |x: &mut f64, v: &mut f64, y: f64, dt: f64| {
        let target = schedule.steady_velocity(y);
        let tv = schedule.velocity_time_constant_s(y);
        let decay = libm::exp(-dt / tv);
        *x += target * dt + (*v - target) * tv * (1.0 - decay);
        *v = target + (*v - target) * decay;
    };
    let cycles = libm::ceil(duration_s * loop_hz) as u64;
    for k in 0..=cycles {
        let t = k as f64 * period;
        metrics.add(t, x);
        let command =
            (schedule.kp * (step_m - x)).clamp(-schedule.spool_limit_m, schedule.spool_limit_m);
        if len < queue.len() {
            queue[(head + len) % queue.len()] = (t + transport, command);
            len += 1;
        }
        // Integrate to the next sample, switching commands as they arrive.
        let mut now = t;
        let end = t + period;
        while len > 0 && queue[head].0 < end {
            let (at, y) = queue[head];
            if at > now {
                advance(&mut x, &mut v, applied, at - now);
                now = at;
            }
            applied = y;
            head = (head + 1) % queue.len();
            len -= 1;
        }
        advance(&mut x, &mut v, applied, end - now);
    }
    metrics
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::config::ControlConfig;
    use crate::control::schedule;
    use crate::plant::PilotConfig;
    use crate::rig::Rig;

    #[test]
    fn a_small_step_without_delay_is_the_closed_loops_first_order_response() {
        // Without dither the valve's lag at a small opening is negligible,
        // so with no transport delay (delay ½ cycle = the hold alone) and a
        // fast sampler the loop is ẋ = K (r − x), K = K_p K_v: 63.2 % at
        // 1/K, no overshoot, and 1 % settling at ln(100)/K.
        let mut c = ControlConfig::DEFAULT;
        c.dither.amplitude_a = 0.0;
        let s = schedule::compute(&Rig::FIG11, &PilotConfig::DEFAULT, &c, None, &|_, _| {
            (0.0, 0.0)
        });
        let k = s.kp * s.kv_per_s;
        let loop_hz = 200.0 * k;
        let m = predict_step(&s, 1e-5, loop_hz, 0.5, 10.0 / k);
        let t63 = m.t63_s().expect("reaches 63 %");
        assert!(
            (t63 * k - 1.0).abs() < 0.01,
            "t63 = {t63} s, 1/K = {} s",
            1.0 / k
        );
        let settle = m.settling_s().expect("settles");
        let expected = libm::log(100.0) / k;
        assert!(
            (settle / expected - 1.0).abs() < 0.01,
            "{settle} vs {expected}"
        );
        assert!(m.overshoot() < 1e-9, "{}", m.overshoot());
    }

    #[test]
    fn saturation_slows_a_large_step() {
        let mut c = ControlConfig::DEFAULT;
        c.dither.amplitude_a = 0.0;
        let s = schedule::compute(&Rig::FIG11, &PilotConfig::DEFAULT, &c, None, &|_, _| {
            (0.0, 0.0)
        });
        let small = predict_step(&s, 1e-4, c.loop_hz, c.delay_cycles, 1.0);
        let large = predict_step(&s, 0.02, c.loop_hz, c.delay_cycles, 1.0);
        assert!(large.t63_s().unwrap() > 2.0 * small.t63_s().unwrap());
    }
}
