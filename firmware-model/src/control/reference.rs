//! Reference trajectories: `hold`, `step`, `ramp`, `sine`, `trapezoid`,
//! and sums of them (e.g. a step, then a sine about the new position).
//!
//! Positions are offsets from the actuator position latched when the loop
//! becomes active. Each part starts at its own time; a sum of parts is
//! their superposition, so `step:0.005@0.5+sine:0.002:5@2` steps 5 mm at
//! 0.5 s and oscillates ±2 mm at 5 Hz about the new position from 2 s on.
//! CSV trajectories and bus setpoints are handled by the daemon, which
//! feeds the sample into the cycle the same way.

use core::f64::consts::PI;

/// One basic reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Basic {
    /// Stay where the loop became active.
    Hold,
    /// A step of `amplitude_m` at `at_s`.
    Step {
        /// Height, m.
        amplitude_m: f64,
        /// Time of the step, s.
        at_s: f64,
    },
    /// Constant speed from `at_s` on.
    Ramp {
        /// Speed, m/s.
        speed_m_s: f64,
        /// Start, s.
        at_s: f64,
    },
    /// `amplitude_m` sin(2π f (t − at_s)) from `at_s` on.
    Sine {
        /// Amplitude, m.
        amplitude_m: f64,
        /// Frequency, Hz.
        frequency_hz: f64,
        /// Start, s.
        at_s: f64,
    },
    /// A periodic trapezoid between 0 and `amplitude_m`: rises in `ramp_s`,
    /// holds, falls in `ramp_s`, holds; period `period_s`, from `at_s` on.
    Trapezoid {
        /// Height, m.
        amplitude_m: f64,
        /// Period, s.
        period_s: f64,
        /// Duration of each side, s.
        ramp_s: f64,
        /// Start, s.
        at_s: f64,
    },
}

impl Basic {
    /// (position offset, velocity) at time `t_s` since activation.
    pub fn sample(&self, t_s: f64) -> (f64, f64) {
        match *self {
            Basic::Hold => (0.0, 0.0),
            Basic::Step { amplitude_m, at_s } => (if t_s >= at_s { amplitude_m } else { 0.0 }, 0.0),
            Basic::Ramp { speed_m_s, at_s } => {
                if t_s >= at_s {
                    (speed_m_s * (t_s - at_s), speed_m_s)
                } else {
                    (0.0, 0.0)
                }
            }
            Basic::Sine {
                amplitude_m,
                frequency_hz,
                at_s,
            } => {
                if t_s < at_s {
                    return (0.0, 0.0);
                }
                let w = 2.0 * PI * frequency_hz;
                let phase = w * (t_s - at_s);
                // One argument reduction for both: libm's sincos gives
                // exactly its sin and cos.
                let (sin, cos) = libm::sincos(phase);
                (amplitude_m * sin, amplitude_m * w * cos)
            }
            Basic::Trapezoid {
                amplitude_m,
                period_s,
                ramp_s,
                at_s,
            } => {
                if t_s < at_s {
                    return (0.0, 0.0);
                }
                let t = libm::fmod(t_s - at_s, period_s);
                let half = 0.5 * period_s;
                let speed = amplitude_m / ramp_s;
                if t < ramp_s {
                    (speed * t, speed)
                } else if t < half {
                    (amplitude_m, 0.0)
                } else if t < half + ramp_s {
                    (amplitude_m - speed * (t - half), -speed)
                } else {
                    (0.0, 0.0)
                }
            }
        }
    }
}

/// Up to [`Reference::MAX_PARTS`] basic references, superposed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    parts: [Basic; Reference::MAX_PARTS],
    len: usize,
}

impl Reference {
    /// How many parts a sum may have.
    pub const MAX_PARTS: usize = 4;

    /// `hold`.
    pub const HOLD: Reference = Reference {
        parts: [Basic::Hold; Reference::MAX_PARTS],
        len: 1,
    };

    /// One basic reference.
    pub fn single(basic: Basic) -> Self {
        let mut r = Reference::HOLD;
        r.parts[0] = basic;
        r
    }

    /// Adds a part; `false` (and no change) when full.
    pub fn push(&mut self, basic: Basic) -> bool {
        if self.len == Self::MAX_PARTS {
            return false;
        }
        if self.len == 1 && self.parts[0] == Basic::Hold {
            self.parts[0] = basic;
        } else {
            self.parts[self.len] = basic;
            self.len += 1;
        }
        true
    }

    /// The parts.
    pub fn parts(&self) -> &[Basic] {
        &self.parts[..self.len]
    }

    /// (position offset, velocity) at `t_s` since activation.
    pub fn sample(&self, t_s: f64) -> (f64, f64) {
        if self.len == 1 {
            // The common single part: the fold below, unrolled.
            let (p, v) = self.parts[0].sample(t_s);
            return (0.0 + p, 0.0 + v);
        }
        self.parts().iter().fold((0.0, 0.0), |(p, v), b| {
            let (bp, bv) = b.sample(t_s);
            (p + bp, v + bv)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sincos_is_sin_and_cos_bit_for_bit() {
        // The sine reference takes both from libm::sincos (one argument
        // reduction); it must give what sin and cos give, at every phase
        // a reference reaches (tiny, around the reduction's thresholds,
        // and hours of a fast sine).
        let mut phase = 1e-300;
        while phase < 1e7 {
            for x in [phase, -phase, phase * 1.000_000_1] {
                let (s, c) = libm::sincos(x);
                assert_eq!((s, c), (libm::sin(x), libm::cos(x)), "{x:e}");
            }
            phase *= 1.01;
        }
    }

    #[test]
    fn step_then_sine_superpose() {
        let mut r = Reference::single(Basic::Step {
            amplitude_m: 0.005,
            at_s: 0.5,
        });
        assert!(r.push(Basic::Sine {
            amplitude_m: 0.002,
            frequency_hz: 5.0,
            at_s: 2.0
        }));
        assert_eq!(r.sample(0.4), (0.0, 0.0));
        assert_eq!(r.sample(1.0).0, 0.005);
        let (p, v) = r.sample(2.05);
        assert!((p - (0.005 + 0.002 * libm::sin(2.0 * PI * 5.0 * 0.05))).abs() < 1e-15);
        assert!(v > 0.0);
    }

    #[test]
    fn trapezoid_shape() {
        let b = Basic::Trapezoid {
            amplitude_m: 1.0,
            period_s: 4.0,
            ramp_s: 1.0,
            at_s: 0.0,
        };
        assert_eq!(b.sample(0.5), (0.5, 1.0));
        assert_eq!(b.sample(1.5), (1.0, 0.0));
        assert_eq!(b.sample(2.5), (0.5, -1.0));
        assert_eq!(b.sample(3.5), (0.0, 0.0));
    }
}
