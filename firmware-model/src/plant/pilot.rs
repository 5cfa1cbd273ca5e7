//! The torque motor and flapper-nozzle pilot of the two-stage valve
//! (Fig. 11, Sec. 6), integrated exactly.
//!
//! ```text
//! y_cmd = K_i · i              K_i = spool_stroke_m / rated_current_a   (m/A)
//! dy/dt = sat((y_cmd − y)/T, ±v_max)     v_max = v_ref √(p_pilot / p_ref)
//! −y_m ≤ y ≤ y_m                          (stoppers at ± Rig::spool_stroke_m)
//! ```
//!
//! For |y_cmd − y| > v_max·T the spool slews at ± v_max (the flapper-nozzle
//! flow limit), then approaches y_cmd exponentially with time constant T.
//! When y_cmd lies beyond a stopper by more than v_max·T the spool reaches
//! the stopper still slewing, so a rectangular current pulse train gives the
//! trapezoidal spool motion of Figs. 3, 4 and 6 with sides of slope ± v_max.
//! Disabled (control word off) means zero torque-motor current: the spool
//! returns to its fail-safe centre with the same dynamics.
//!
//! The solution of this piecewise-linear ODE is closed form (a line, then
//! an exponential, then rest at a stopper), so [`PilotStage::advance`] is
//! exact for any step and reports its path as a few straight pieces for the
//! hydraulics. The one exception is the end of the exponential: within
//! [`SETTLED_FRACTION`] of the stroke of its target the spool is put on the
//! target. Otherwise a spool returning to centre would decay for ever through
//! ever smaller (and, for the `paper` hydraulics, ever stiffer) openings into
//! subnormal numbers, and a disabled valve would cost the integrator some
//! 30 times more than an open one.

use crate::plant::config::PilotConfig;
use crate::rig::Rig;

/// Most points a [`SpoolPath`] holds: start, end of slewing, stopper
/// contact, end.
pub const SPOOL_PATH_POINTS: usize = 4;

/// Distance from its target, as a fraction of the spool stroke, at which
/// the spool's exponential approach is taken as arrived (1e-9: 0.6 pm for
/// the Fig. 11 valve, 10⁻⁵ of the default sensor's resolution).
pub const SETTLED_FRACTION: f64 = 1.0e-9;

/// The spool's motion during one step as a polyline: times (from the start
/// of the step, s) and positions (m). Exact at every point; between points
/// it is exact for the slewing and resting pieces (marked straight) and the
/// chord of the exponential otherwise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpoolPath {
    time_s: [f64; SPOOL_PATH_POINTS],
    spool_m: [f64; SPOOL_PATH_POINTS],
    /// Whether the piece ending at point i is an exact straight line of the
    /// pilot (slewing at ± v_max, or at rest), not a chord.
    straight: [bool; SPOOL_PATH_POINTS],
    len: usize,
}

impl SpoolPath {
    /// A path that starts at `spool_m` at time 0.
    fn start(spool_m: f64) -> Self {
        SpoolPath {
            time_s: [0.0; SPOOL_PATH_POINTS],
            spool_m: [spool_m; SPOOL_PATH_POINTS],
            straight: [true; SPOOL_PATH_POINTS],
            len: 1,
        }
    }

    /// Appends a point if it lies strictly after the last one (the caller
    /// appends at most [`SPOOL_PATH_POINTS`] − 1 points, so the array
    /// cannot overflow; a further point replaces the last one). `straight`:
    /// the piece up to it is an exact line (slewing or at rest).
    fn push(&mut self, time_s: f64, spool_m: f64, straight: bool) {
        let last = self.len - 1;
        if time_s <= self.time_s[last] {
            self.spool_m[last] = spool_m;
            return;
        }
        let index = if self.len < SPOOL_PATH_POINTS {
            self.len += 1;
            self.len - 1
        } else {
            last
        };
        self.time_s[index] = time_s;
        self.spool_m[index] = spool_m;
        self.straight[index] = straight;
    }

    /// A straight path from `start_m` to `end_m` over `dt_s`.
    pub fn line(dt_s: f64, start_m: f64, end_m: f64) -> Self {
        let mut path = SpoolPath::start(start_m);
        path.push(dt_s, end_m, true);
        if dt_s <= 0.0 {
            path.spool_m[0] = end_m;
        }
        path
    }

    /// The points `(time_s, spool_m)`, first at time 0.
    pub fn points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.time_s[..self.len]
            .iter()
            .copied()
            .zip(self.spool_m[..self.len].iter().copied())
    }

    /// The straight pieces `(duration_s, start_m, end_m, straight)`, in
    /// order; `straight` is true where the piece is the spool's exact path
    /// (slewing or at rest), false for a chord of the exponential.
    pub fn pieces(&self) -> impl Iterator<Item = (f64, f64, f64, bool)> + '_ {
        (1..self.len).map(move |i| {
            (
                self.time_s[i] - self.time_s[i - 1],
                self.spool_m[i - 1],
                self.spool_m[i],
                self.straight[i],
            )
        })
    }

    /// The position at the end of the step, m.
    pub fn end_m(&self) -> f64 {
        self.spool_m[self.len - 1]
    }
}

/// The pilot stage's state (the main spool position) and its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PilotStage {
    gain_m_per_a: f64,
    time_constant_s: f64,
    slew_limit_m_s: f64,
    stroke_m: f64,
    spool_m: f64,
    /// The last step of a pure exponential approach, s, and
    /// exp(−step/T) for it: consecutive equal steps share one `exp`.
    decay_step_s: f64,
    decay: f64,
}

impl PilotStage {
    /// The pilot of `rig` with `config`, spool at centre. Both must be valid
    /// ([`Rig::validate`], [`PilotConfig::validate`]).
    pub fn new(rig: &Rig, config: &PilotConfig) -> Self {
        PilotStage {
            gain_m_per_a: rig.spool_stroke_m / config.rated_current_a,
            time_constant_s: config.time_constant_s,
            slew_limit_m_s: config.slew_limit_m_s(),
            stroke_m: rig.spool_stroke_m,
            spool_m: 0.0,
            decay_step_s: 0.0,
            decay: 1.0,
        }
    }

    /// exp(−`dt_s`/T), computed once for a run of equal steps.
    fn decay_over(&mut self, dt_s: f64) -> f64 {
        if dt_s != self.decay_step_s {
            self.decay_step_s = dt_s;
            self.decay = libm::exp(-dt_s / self.time_constant_s);
        }
        self.decay
    }

    /// Current-to-position gain K_i, m/A.
    pub fn gain_m_per_a(&self) -> f64 {
        self.gain_m_per_a
    }

    /// Slew limit v_max at the configured pilot pressure, m/s.
    pub fn slew_limit_m_s(&self) -> f64 {
        self.slew_limit_m_s
    }

    /// First-order time constant T, s.
    pub fn time_constant_s(&self) -> f64 {
        self.time_constant_s
    }

    /// Spool position y, m.
    pub fn spool_m(&self) -> f64 {
        self.spool_m
    }

    /// Puts the spool at `spool_m`, clipped to the stoppers (a non-finite
    /// value is taken as centre).
    pub fn set_spool_m(&mut self, spool_m: f64) {
        self.spool_m = self.clip(spool_m);
    }

    /// The commanded position K_i·i for a current in A (0 when disabled or
    /// for a non-finite current). It may lie beyond the stoppers.
    pub fn commanded_spool_m(&self, current_a: f64, enabled: bool) -> f64 {
        if enabled && current_a.is_finite() {
            self.gain_m_per_a * current_a
        } else {
            0.0
        }
    }

    fn clip(&self, spool_m: f64) -> f64 {
        if spool_m.is_finite() {
            spool_m.clamp(-self.stroke_m, self.stroke_m)
        } else {
            0.0
        }
    }

    /// The common steps of [`PilotStage::advance`] without building a path:
    /// when the spool, heading for `target_m` (= [`Self::commanded_spool_m`]),
    /// rests over the whole of `dt_s` > 0 (on its target, or on the stopper
    /// with the target beyond it) or approaches the target exponentially
    /// (no slewing, target within the stoppers), advances exactly as
    /// `advance` would and returns its one piece (start, end, straight);
    /// otherwise changes nothing and returns `None`.
    pub(crate) fn fast_step(&mut self, dt_s: f64, target_m: f64) -> Option<(f64, f64, bool)> {
        // Plant::step's internal step: finite and > 0.
        debug_assert!(dt_s > 0.0 && dt_s.is_finite(), "{dt_s}");
        let y0 = self.spool_m;
        let error0 = target_m - y0;
        if error0 == 0.0 || (y0.abs() == self.stroke_m && error0 * y0 > 0.0) {
            return Some((y0, y0, true));
        }
        let band = self.slew_limit_m_s * self.time_constant_s;
        if error0.abs() > band || target_m.abs() > self.stroke_m {
            return None;
        }
        // `advance`'s target − dir·|error0|·exp(−dt/T), dir·|error0| = error0.
        let mut end = target_m - error0 * self.decay_over(dt_s);
        if (end - target_m).abs() <= SETTLED_FRACTION * self.stroke_m {
            end = target_m;
        }
        self.spool_m = end;
        Some((y0, end, false))
    }

    /// Advances the spool by `dt_s` (≥ 0) with the current held at
    /// `current_a`, exactly, and returns the path it took.
    pub fn advance(&mut self, dt_s: f64, current_a: f64, enabled: bool) -> SpoolPath {
        let target = self.commanded_spool_m(current_a, enabled);
        let y0 = self.spool_m;
        let mut path = SpoolPath::start(y0);
        if dt_s.is_nan() || dt_s <= 0.0 {
            return path;
        }
        let error0 = target - y0;
        if error0 == 0.0 {
            path.push(dt_s, y0, true);
            return path;
        }
        let dir = error0.signum();
        let t = self.time_constant_s;
        let v = self.slew_limit_m_s;
        let band = v * t;
        // Time at which slewing ends (0 when the error is already within
        // the linear band) and the error magnitude there.
        let (slew_end_s, error1) = if error0.abs() > band {
            ((error0.abs() - band) / v, band)
        } else {
            (0.0, error0.abs())
        };
        // The free trajectory, with no stopper.
        let free = |time_s: f64| -> f64 {
            if time_s <= slew_end_s {
                y0 + dir * v * time_s
            } else {
                target - dir * error1 * libm::exp(-(time_s - slew_end_s) / t)
            }
        };
        // When the free trajectory reaches the stopper it heads for, if ever.
        let stop = dir * self.stroke_m;
        let contact_s = if dir * target <= self.stroke_m {
            f64::INFINITY
        } else if dir * y0 >= self.stroke_m {
            0.0
        } else if dir * free(slew_end_s) >= self.stroke_m {
            (self.stroke_m - dir * y0) / v
        } else {
            // dir·(target − y) = error1·exp(−(t − t_s)/T) = dir·target − stroke.
            slew_end_s + t * libm::log(error1 / (dir * target - self.stroke_m))
        };
        if slew_end_s > 0.0 && slew_end_s < dt_s && slew_end_s < contact_s {
            path.push(slew_end_s, free(slew_end_s), true);
        }
        if contact_s < dt_s {
            // Reached slewing (a line) or in the exponential (a chord).
            path.push(contact_s, stop, contact_s <= slew_end_s);
            path.push(dt_s, stop, true);
            self.spool_m = stop;
        } else {
            let free_end = if slew_end_s == 0.0 {
                // The exponential from the start: exp(−dt/T) as in `free`.
                target - dir * error1 * self.decay_over(dt_s)
            } else {
                free(dt_s)
            };
            let mut end = self.clip(free_end);
            if (end - target).abs() <= SETTLED_FRACTION * self.stroke_m {
                end = target;
            }
            path.push(dt_s, end, dt_s <= slew_end_s);
            self.spool_m = end;
        }
        path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_against_fine_euler() {
        let rig = Rig::FIG11;
        let config = PilotConfig::DEFAULT;
        for current in [-0.03, -0.004, 0.0, 0.002, 0.012, 0.05] {
            let mut exact = PilotStage::new(&rig, &config);
            exact.set_spool_m(-0.2e-3);
            let mut y = exact.spool_m();
            let target = exact.commanded_spool_m(current, true);
            let h = 1.0e-9;
            for _ in 0..40 {
                exact.advance(2.0e-5, current, true);
            }
            for _ in 0..800_000 {
                let rate = ((target - y) / config.time_constant_s)
                    .clamp(-config.max_spool_speed_m_s, config.max_spool_speed_m_s);
                y = (y + h * rate).clamp(-rig.spool_stroke_m, rig.spool_stroke_m);
            }
            assert!(
                (exact.spool_m() - y).abs() < 2e-9,
                "{current}: {} vs {y}",
                exact.spool_m()
            );
        }
    }

    #[test]
    fn a_centring_spool_arrives_at_centre() {
        let mut pilot = PilotStage::new(&Rig::FIG11, &PilotConfig::DEFAULT);
        pilot.advance(1.0e-3, 0.02, true);
        // 0.25 ms slewing, then 0.3 mm · exp(−t/0.25 ms) reaches 0.6 pm
        // after ln(5e8) = 20 time constants.
        let mut steps = 0;
        while pilot.spool_m() != 0.0 {
            pilot.advance(1.0e-5, 0.0, false);
            steps += 1;
            assert!(steps < 1000, "{}", pilot.spool_m());
        }
        assert!((500..=560).contains(&steps), "{steps}");
        // And stays there exactly.
        pilot.advance(1.0, 0.0, true);
        assert_eq!(pilot.spool_m(), 0.0);
    }

    #[test]
    fn path_has_kinks_at_slew_end_and_stopper() {
        let mut pilot = PilotStage::new(&Rig::FIG11, &PilotConfig::DEFAULT);
        // 2x rated from centre: slews all the way, reaching the stopper at
        // 0.6 mm / 1.2 m/s = 0.5 ms.
        let path = pilot.advance(1.0e-3, 0.02, true);
        let points: Vec<_> = path.points().collect();
        assert_eq!(points.len(), 3, "{points:?}");
        assert!((points[1].0 - 0.5e-3).abs() < 1e-15);
        assert_eq!(points[1].1, 0.6e-3);
        assert_eq!(path.end_m(), 0.6e-3);
        // Disabled: back to centre, slewing until 0.3 mm from it.
        let path = pilot.advance(1.0e-3, 0.02, false);
        let points: Vec<_> = path.points().collect();
        assert_eq!(points.len(), 3, "{points:?}");
        assert!((points[1].0 - 0.25e-3).abs() < 1e-15);
        assert!((points[1].1 - 0.3e-3).abs() < 1e-15);
    }
}
