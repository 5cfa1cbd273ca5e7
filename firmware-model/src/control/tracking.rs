//! Online tracking of the equivalent first-order model (Eqs. 33, 49) from
//! the loop's own cycle data: a recursive least-squares estimate of K_v and
//! T_v of v = K_v/(1 + T_v s) · y_d, x = v/s, where y_d is the average
//! spool opening the law commands (`CycleRecord::spool_demand_m`) and x the
//! measured piston position. With dither the estimate is the equivalent
//! model of Eq. 49, K_v α and T_v β, which is what the schedule holds.
//!
//! **The regression.** With a zero-order hold on y_d and sample period h,
//! the position of K_v/(s(1 + T_v s)) obeys exactly
//!
//! ```text
//! Δx[k+1] = a Δx[k] + b₀ u[k] + b₁ u[k−1] + b₂ u[k−2],   a = e^(−h/T_v),
//! ```
//!
//! Δx[k] = x[k] − x[k−1], for a command that takes effect part-way through
//! a cycle (the valve applies it when its frame arrives, after the SYNC at
//! which the position was sampled): the three b's absorb that fraction and
//! the pilot's lag. The steady gain is Δx/u = (b₀ + b₁ + b₂)/(1 − a) = K_v h,
//! so
//!
//! ```text
//! K_v = (b₀ + b₁ + b₂) / (h (1 − a)),   T_v = −h / ln a.
//! ```
//!
//! **The dither.** Its ripple is periodic in the dither period (N cycles)
//! and not explained by y_d. Both x and u pass the same N-cycle moving
//! average first: that nulls the ripple and its harmonics, and since the
//! relation above is linear and time-invariant it holds unchanged between
//! the filtered signals.
//!
//! **Forgetting and excitation.** Exponential forgetting with memory
//! `memory_s` follows a drifting rig; a sample is used only while the loop
//! is active with fresh feedback and the piston moves (filtered velocity
//! at least `min_velocity_m_s` in one of the two differences), so a
//! holding loop neither learns nothing nor forgets what it learnt (no
//! covariance wind-up).
//!
//! **Resolution.** T_v is visible only when it is not much shorter than h:
//! a = e^(−h/T_v) is 0.2 at T_v = h·0.62 and 0.007 at T_v = h/5. Below
//! `a` = [`MIN_POLE`], or when its uncertainty is more than
//! [`RESOLVED_FRACTION`] of it, T_v is reported as unresolved (`None`);
//! K_v, the steady gain, is determined either way. The sensor's
//! quantization (0.1 µm) is noise in the regressor Δx[k−1] and biases a,
//! hence T_v, low (errors in variables): on an exact first-order model at
//! 1 kHz with T_v = 4 ms, −44 % without the moving average and −7 % with a
//! 4-cycle one, while K_v is within 0.6 % and 0.1 % (the unit tests).
//!
//! Sans-IO, no allocation; the daemon's supervisor runs it on the records it
//! drains (never the real-time thread).

/// Longest moving-average filter, cycles (dither periods up to this many
/// cycles; a longer one is clamped).
pub const MAX_FILTER_CYCLES: usize = 64;

/// Below this discrete pole a = e^(−h/T_v) (T_v < h/4.6) T_v is reported
/// as not resolved at this loop rate (also when its standard deviation
/// exceeds [`RESOLVED_FRACTION`] of it).
pub const MIN_POLE: f64 = 0.01;

/// T_v counts as resolved when its standard deviation is at most this
/// fraction of it.
pub const RESOLVED_FRACTION: f64 = 0.25;

/// How many of its standard deviations an estimate must be away from the
/// model to count as drift ([`Estimate::drifted_from`]).
pub const DRIFT_SIGMAS: f64 = 2.0;

/// Bound on the trace of the (dimensionless) covariance, against wind-up.
const MAX_COVARIANCE_TRACE: f64 = 1e4;

/// The internal unit of x and y_d: 1 µm, so that the regression's numbers
/// are of order one.
const SCALE_PER_M: f64 = 1e6;

/// Settings of the tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// Loop rate, Hz.
    pub loop_hz: f64,
    /// Length of the moving average, cycles: the dither period in cycles
    /// (1 without dither).
    pub filter_cycles: u32,
    /// Memory of the exponential forgetting, s (the time constant over
    /// which older samples fade).
    pub memory_s: f64,
    /// Filtered piston speed below which a sample carries no information
    /// and is skipped, m/s.
    pub min_velocity_m_s: f64,
}

/// One estimate, with one-sigma uncertainties from the covariance and the
/// residual variance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// K_v (with dither: K_v α), 1/s.
    pub kv_per_s: f64,
    /// Its standard deviation, 1/s.
    pub kv_std_per_s: f64,
    /// T_v (with dither: T_v β), s; `None` when shorter than the loop rate
    /// resolves ([`MIN_POLE`]).
    pub tv_s: Option<f64>,
    /// Its standard deviation, s (0 when unresolved).
    pub tv_std_s: f64,
    /// Samples used so far.
    pub samples: u64,
}

impl Estimate {
    /// Whether the estimate differs from the model (`kv_per_s`, `tv_s`) by
    /// more than `fraction` in K_v, or in T_v where T_v is resolved and the
    /// model's T_v is resolvable at `loop_hz`, and in either case by more
    /// than [`DRIFT_SIGMAS`] of its own standard deviation: an estimate
    /// still too uncertain to tell (early, or after a change, when the
    /// forgotten samples leave it loose) is not a drift.
    pub fn drifted_from(&self, kv_per_s: f64, tv_s: f64, loop_hz: f64, fraction: f64) -> bool {
        let off = |est: f64, std: f64, model: f64| {
            let by = libm::fabs(est - model);
            by > fraction * libm::fabs(model) && by > DRIFT_SIGMAS * std
        };
        let tv_visible = libm::exp(-1.0 / (loop_hz * tv_s)) >= MIN_POLE;
        off(self.kv_per_s, self.kv_std_per_s, kv_per_s)
            || (tv_visible && self.tv_s.is_some_and(|t| off(t, self.tv_std_s, tv_s)))
    }
}

/// The recursive least-squares tracker.
#[derive(Debug, Clone, PartialEq)]
pub struct Tracker {
    config: TrackerConfig,
    h_s: f64,
    forgetting: f64,
    filter: usize,
    x_ring: [f64; MAX_FILTER_CYCLES],
    u_ring: [f64; MAX_FILTER_CYCLES],
    ring_at: usize,
    ring_len: usize,
    /// Filtered x[k], x[k−1] and u[k], u[k−1], u[k−2], µm; `history` of
    /// them are valid.
    x_hist: [f64; 2],
    u_hist: [f64; 3],
    history: usize,
    theta: [f64; 4],
    p: [[f64; 4]; 4],
    residual_var: f64,
    samples: u64,
}

impl Tracker {
    /// A tracker that starts from the model (`kv_per_s`, `tv_s`), e.g. the
    /// running schedule's.
    pub fn new(config: TrackerConfig, kv_per_s: f64, tv_s: f64) -> Tracker {
        let h_s = 1.0 / config.loop_hz;
        let a = if tv_s > 0.0 {
            libm::exp(-h_s / tv_s)
        } else {
            0.0
        };
        let memory_cycles = libm::fmax(config.memory_s * config.loop_hz, 10.0);
        let mut p = [[0.0; 4]; 4];
        for (i, row) in p.iter_mut().enumerate() {
            row[i] = 1.0;
        }
        Tracker {
            config,
            h_s,
            forgetting: 1.0 - 1.0 / memory_cycles,
            filter: (config.filter_cycles.max(1) as usize).min(MAX_FILTER_CYCLES),
            x_ring: [0.0; MAX_FILTER_CYCLES],
            u_ring: [0.0; MAX_FILTER_CYCLES],
            ring_at: 0,
            ring_len: 0,
            x_hist: [0.0; 2],
            u_hist: [0.0; 3],
            history: 0,
            theta: [a, kv_per_s * h_s * (1.0 - a), 0.0, 0.0],
            p,
            residual_var: 0.0,
            samples: 0,
        }
    }

    /// The settings.
    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    /// One cycle: the measured position (NaN when none arrived), the spool
    /// opening the law commanded, and whether the loop was active. A cycle
    /// without fresh feedback or outside `active` restarts the filter (the
    /// estimate is kept).
    pub fn add(&mut self, position_m: f64, spool_demand_m: f64, active: bool) {
        if !active || !position_m.is_finite() || !spool_demand_m.is_finite() {
            self.ring_len = 0;
            self.history = 0;
            return;
        }
        self.x_ring[self.ring_at] = position_m * SCALE_PER_M;
        self.u_ring[self.ring_at] = spool_demand_m * SCALE_PER_M;
        self.ring_at = (self.ring_at + 1) % self.filter;
        self.ring_len = (self.ring_len + 1).min(self.filter);
        if self.ring_len < self.filter {
            return;
        }
        let n = self.filter as f64;
        let x = self.x_ring[..self.filter].iter().sum::<f64>() / n;
        let u = self.u_ring[..self.filter].iter().sum::<f64>() / n;
        if self.history >= 2 {
            let y = x - self.x_hist[0];
            let phi = [
                self.x_hist[0] - self.x_hist[1],
                self.u_hist[0],
                self.u_hist[1],
                self.u_hist[2],
            ];
            let min_step = self.config.min_velocity_m_s * SCALE_PER_M * self.h_s;
            if self.history >= 4 && (libm::fabs(y) >= min_step || libm::fabs(phi[0]) >= min_step) {
                self.update(phi, y);
            }
        }
        self.x_hist = [x, self.x_hist[0]];
        self.u_hist = [u, self.u_hist[0], self.u_hist[1]];
        self.history = (self.history + 1).min(4);
    }

    /// One RLS step with forgetting.
    fn update(&mut self, phi: [f64; 4], y: f64) {
        let lambda = self.forgetting;
        let mut p_phi = [0.0; 4];
        for (i, row) in self.p.iter().enumerate() {
            p_phi[i] = (0..4).map(|j| row[j] * phi[j]).sum();
        }
        let denominator = lambda + (0..4).map(|i| phi[i] * p_phi[i]).sum::<f64>();
        if !(denominator.is_finite() && denominator > 0.0) {
            return;
        }
        let error = y - (0..4).map(|i| phi[i] * self.theta[i]).sum::<f64>();
        for (i, t) in self.theta.iter_mut().enumerate() {
            *t += p_phi[i] / denominator * error;
        }
        for i in 0..4 {
            for j in 0..4 {
                self.p[i][j] = (self.p[i][j] - p_phi[i] * p_phi[j] / denominator) / lambda;
            }
        }
        // No wind-up along a direction the data do not excite: the
        // forgetting would grow P there without bound.
        let trace: f64 = (0..4).map(|i| self.p[i][i]).sum();
        if trace > MAX_COVARIANCE_TRACE {
            let scale = MAX_COVARIANCE_TRACE / trace;
            self.p.iter_mut().flatten().for_each(|x| *x *= scale);
        }
        // The a-priori error's variance, with the same memory; the
        // covariance of θ is about σ² P.
        let e2 = error * error / (denominator / lambda);
        self.residual_var = if self.samples == 0 {
            e2
        } else {
            lambda * self.residual_var + (1.0 - lambda) * e2
        };
        self.samples += 1;
    }

    /// The estimate so far (`None` before any sample).
    pub fn estimate(&self) -> Option<Estimate> {
        if self.samples == 0 {
            return None;
        }
        let h = self.h_s;
        let a = self.theta[0];
        let b = self.theta[1] + self.theta[2] + self.theta[3];
        // The steady gain B/(1 − a) is what the data fix even where a and
        // the b's are not separately determined (a lag much shorter than h
        // makes Δx[k−1] and u[k−2] collinear: along that direction both
        // move, their ratio does not).
        let one_minus_a = libm::fmax(1.0 - a, 1e-3);
        let kv = b / (h * one_minus_a);
        // Gradients of K_v and T_v in θ, for σ² gᵀ P g.
        let g_kv = [
            b / (h * one_minus_a * one_minus_a),
            1.0 / (h * one_minus_a),
            1.0 / (h * one_minus_a),
            1.0 / (h * one_minus_a),
        ];
        let var = |g: &[f64; 4]| {
            let mut s = 0.0;
            for i in 0..4 {
                for j in 0..4 {
                    s += g[i] * self.p[i][j] * g[j];
                }
            }
            libm::sqrt(libm::fmax(s * self.residual_var, 0.0))
        };
        // T_v where a is inside (MIN_POLE, 1) and known to a quarter of
        // itself; dT_v/da = h / (a ln²a).
        let (tv, tv_std) = if (MIN_POLE..1.0).contains(&a) {
            let ln_a = libm::log(a);
            let tv = -h / ln_a;
            let std = var(&[h / (a * ln_a * ln_a), 0.0, 0.0, 0.0]);
            if std <= RESOLVED_FRACTION * tv {
                (Some(tv), std)
            } else {
                (None, 0.0)
            }
        } else {
            (None, 0.0)
        };
        Some(Estimate {
            kv_per_s: kv,
            kv_std_per_s: var(&g_kv),
            tv_s: tv,
            tv_std_s: tv_std,
            samples: self.samples,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The exact discrete response of K_v/(s(1 + T_v s)) with a zero-order
    /// hold, the command taking effect at once.
    /// Returns the last position.
    fn simulate(kv: f64, tv: f64, loop_hz: f64, cycles: usize, t: &mut Tracker) -> f64 {
        simulate_with(kv, tv, loop_hz, cycles, t, |_| 0.0)
    }

    /// The position as the sensor reports it: 0.1 µm counts (the
    /// protocol's resolution) plus `ripple(k)`.
    fn simulate_with(
        kv: f64,
        tv: f64,
        loop_hz: f64,
        cycles: usize,
        t: &mut Tracker,
        ripple: impl Fn(usize) -> f64,
    ) -> f64 {
        let h = 1.0 / loop_hz;
        let a = (-h / tv).exp();
        let (mut x, mut v): (f64, f64) = (0.0, 0.0);
        let mut draws = 0x2545_F491_4F6C_DD1Du64;
        let mut step = 0.0;
        for k in 0..cycles {
            // A command as a closed loop makes it: a slow sine and steps of
            // random height held 8 cycles (xorshift draws).
            if k % 8 == 0 {
                draws ^= draws << 13;
                draws ^= draws >> 7;
                draws ^= draws << 17;
                step = 1e-5 * ((draws >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
            }
            let time = k as f64 * h;
            let u = 2e-5 * (2.0 * core::f64::consts::PI * 1.3 * time).sin() + step;
            t.add((x / 1e-7).round() * 1e-7 + ripple(k), u, true);
            // Exact: v → K u with lag; x integrates v.
            let target = kv * u;
            let dx = target * h + (v - target) * tv * (1.0 - a);
            v = target + (v - target) * a;
            x += dx;
        }
        x
    }

    fn config(loop_hz: f64, filter_cycles: u32) -> TrackerConfig {
        TrackerConfig {
            loop_hz,
            filter_cycles,
            memory_s: 2.0,
            min_velocity_m_s: 1e-5,
        }
    }

    #[test]
    fn converges_to_an_exact_first_order_model_from_a_wrong_start() {
        // The position quantized to 0.1 µm: the quantization noise of
        // Δx[k−1], a regressor, biases a (and so T_v) low; the moving
        // average over 4 cycles halves the bias. Measured: K_v −0.55 % and
        // T_v −44 % without the average, −0.07 % and −7 % with it.
        let (kv, tv) = (80.0, 4e-3);
        for (filter, tv_tolerance) in [(1, 0.5), (4, 0.1)] {
            let mut t = Tracker::new(config(1000.0, filter), 134.0, 0.6e-3);
            simulate(kv, tv, 1000.0, 4000, &mut t);
            let e = t.estimate().expect("samples");
            assert!((e.kv_per_s / kv - 1.0).abs() < 0.01, "{e:?}");
            let tv_est = e.tv_s.expect("resolved at 1 kHz");
            assert!((tv_est / tv - 1.0).abs() < tv_tolerance, "{e:?}");
        }
    }

    #[test]
    fn the_moving_average_keeps_the_model_and_drops_a_periodic_ripple() {
        let (kv, tv) = (120.0, 3e-3);
        let mut t = Tracker::new(config(1000.0, 4), 60.0, 1e-3);
        // A ripple of period 4 cycles on the measured position, as a
        // 250 Hz dither leaves it.
        let ripple = |k: usize| [1e-6, 0.5e-6, -1e-6, -0.5e-6][k % 4];
        simulate_with(kv, tv, 1000.0, 6000, &mut t, ripple);
        let e = t.estimate().expect("samples");
        assert!((e.kv_per_s / kv - 1.0).abs() < 0.01, "{e:?}");
        assert!((e.tv_s.expect("resolved") / tv - 1.0).abs() < 0.1, "{e:?}");
    }

    #[test]
    fn a_holding_loop_keeps_its_estimate_and_a_gap_restarts_the_filter() {
        let mut t = Tracker::new(config(1000.0, 1), 100.0, 2e-3);
        let x = simulate(100.0, 2e-3, 1000.0, 2000, &mut t);
        let before = t.estimate().unwrap();
        // A gap, then at rest: nothing learnt, nothing forgotten.
        t.add(f64::NAN, 0.0, true);
        for _ in 0..5000 {
            t.add(x, 0.0, true);
        }
        t.add(x, 0.0, false);
        assert_eq!(t.estimate().unwrap(), before);
    }

    #[test]
    fn a_lag_below_the_loop_period_is_unresolved_but_the_gain_is_not() {
        let (kv, tv) = (134.0, 0.1e-3);
        let mut t = Tracker::new(config(1000.0, 1), 60.0, 1e-3);
        simulate(kv, tv, 1000.0, 4000, &mut t);
        let e = t.estimate().unwrap();
        assert!((e.kv_per_s / kv - 1.0).abs() < 1e-2, "{e:?}");
        assert_eq!(e.tv_s, None);
        assert!(!e.drifted_from(kv, tv, 1000.0, 0.05));
        assert!(e.drifted_from(kv * 1.2, tv, 1000.0, 0.05));
    }

    #[test]
    fn an_estimate_within_two_sigmas_of_the_model_is_no_drift() {
        let e = Estimate {
            kv_per_s: 494.5,
            kv_std_per_s: 273.7,
            tv_s: None,
            tv_std_s: 0.0,
            samples: 1148,
        };
        // 46 % off, but 0.57 sigma: the tracker cannot tell yet.
        assert!(!e.drifted_from(338.7, 0.8e-3, 100.0, 0.25));
        let sure = Estimate {
            kv_std_per_s: 17.9,
            ..e
        };
        assert!(sure.drifted_from(338.7, 0.8e-3, 100.0, 0.25));
    }
}
