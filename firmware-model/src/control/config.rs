//! The controller's configuration: what `servod.toml`'s `[control]` table
//! holds. Every field has a documented default; validation names the key.

use thiserror::Error;

/// Rectangular dither superimposed on the torque-motor current (Sec. 4).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct DitherConfig {
    /// Amplitude of the rectangular dither current, A (0 = no dither).
    /// Default 1.5 mA: with the Fig. 11 pilot (0.06 m/A) a ±90 µm spool
    /// trapezoid.
    pub amplitude_a: f64,
    /// Dither frequency, Hz. Must divide the loop rate into an even number
    /// of cycles (the current flips every `loop_hz / (2 f)` cycles).
    /// Default 250 Hz (4 cycles per half period at 1 kHz).
    pub frequency_hz: f64,
}

impl DitherConfig {
    /// No dither.
    pub const OFF: DitherConfig = DitherConfig {
        amplitude_a: 0.0,
        frequency_hz: 250.0,
    };
    /// The documented default.
    pub const DEFAULT: DitherConfig = DitherConfig {
        amplitude_a: 1.5e-3,
        frequency_hz: 250.0,
    };

    /// Whether a dither is superimposed.
    pub fn is_on(&self) -> bool {
        self.amplitude_a > 0.0
    }
}

impl Default for DitherConfig {
    fn default() -> Self {
        DitherConfig::DEFAULT
    }
}

/// Everything the control cycle needs besides the rig.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct ControlConfig {
    /// Loop (SYNC) rate, Hz. Default 1000.
    pub loop_hz: f64,
    /// Damping ratio ζ of the closed position loop that the gain scheduler
    /// aims for. Default 0.8.
    pub damping_ratio: f64,
    /// Phase the loop's transport delay may take at the crossover
    /// frequency, rad; bounds the gain (K_p K_v T_delay ≤ this). Default
    /// 0.35 rad (20°).
    pub delay_phase_budget_rad: f64,
    /// Transport delay from feedback sample to applied command, in cycles
    /// (one cycle of computation and transmission, half a cycle of
    /// zero-order hold). Default 1.0: servod sends the command as soon as the
    /// feedback is in, about half a period after the SYNC.
    pub delay_cycles: f64,
    /// Actuator positions beyond ± this are a fault, m. Default 0.045.
    pub position_limit_m: f64,
    /// Largest current ever commanded (clamp), A. Default 0.02 (2× rated).
    pub current_limit_a: f64,
    /// Missing or stale feedback cycles in a row that make a fault. Default 3.
    pub feedback_timeout_cycles: u32,
    /// Deadline overruns within `overrun_window_cycles` that make a fault.
    /// Default 10.
    pub overrun_fault_count: u32,
    /// Window for counting overruns, cycles. Default 1000.
    pub overrun_window_cycles: u32,
    /// Consistent feedback cycles in `ready` before `active`. Default 20.
    pub ready_cycles: u32,
    /// Time to ramp the current to zero on SIGTERM, s. Default 0.05.
    pub ramp_down_s: f64,
    /// Relative change of the measured supply pressure that triggers a new
    /// gain schedule. Default 0.05.
    pub supply_drift_fraction: f64,
    /// `controller_status` every this many cycles. Default 10.
    pub status_every_cycles: u32,
    /// Heartbeat period, cycles. Default 100 (100 ms at 1 kHz).
    pub heartbeat_every_cycles: u32,
    /// The dither.
    pub dither: DitherConfig,
}

impl ControlConfig {
    /// The documented defaults.
    pub const DEFAULT: ControlConfig = ControlConfig {
        loop_hz: 1000.0,
        damping_ratio: 0.8,
        delay_phase_budget_rad: 0.35,
        delay_cycles: 1.0,
        position_limit_m: 0.045,
        current_limit_a: 0.02,
        feedback_timeout_cycles: 3,
        overrun_fault_count: 10,
        overrun_window_cycles: 1000,
        ready_cycles: 20,
        ramp_down_s: 0.05,
        supply_drift_fraction: 0.05,
        status_every_cycles: 10,
        heartbeat_every_cycles: 100,
        dither: DitherConfig::DEFAULT,
    };

    /// The loop period, s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.loop_hz
    }

    /// Checks every field; the error names the key and the allowed range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = [
            ("control.loop_hz", self.loop_hz),
            ("control.damping_ratio", self.damping_ratio),
            (
                "control.delay_phase_budget_rad",
                self.delay_phase_budget_rad,
            ),
            ("control.position_limit_m", self.position_limit_m),
            ("control.current_limit_a", self.current_limit_a),
            ("control.ramp_down_s", self.ramp_down_s),
            ("control.supply_drift_fraction", self.supply_drift_fraction),
            ("control.dither.frequency_hz", self.dither.frequency_hz),
        ];
        for (key, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ConfigError::Range {
                    key,
                    value,
                    allowed: "a finite number > 0",
                });
            }
        }
        if !(self.delay_cycles.is_finite() && self.delay_cycles >= 0.0) {
            return Err(ConfigError::Range {
                key: "control.delay_cycles",
                value: self.delay_cycles,
                allowed: "a finite number >= 0",
            });
        }
        if !(self.dither.amplitude_a.is_finite() && self.dither.amplitude_a >= 0.0) {
            return Err(ConfigError::Range {
                key: "control.dither.amplitude_a",
                value: self.dither.amplitude_a,
                allowed: "a finite number >= 0",
            });
        }
        if self.loop_hz > 20_000.0 {
            return Err(ConfigError::Range {
                key: "control.loop_hz",
                value: self.loop_hz,
                allowed: "at most 20000",
            });
        }
        let counts = [
            (
                "control.feedback_timeout_cycles",
                self.feedback_timeout_cycles,
            ),
            ("control.overrun_fault_count", self.overrun_fault_count),
            ("control.overrun_window_cycles", self.overrun_window_cycles),
            ("control.ready_cycles", self.ready_cycles),
            ("control.status_every_cycles", self.status_every_cycles),
            (
                "control.heartbeat_every_cycles",
                self.heartbeat_every_cycles,
            ),
        ];
        for (key, value) in counts {
            if value == 0 {
                return Err(ConfigError::Range {
                    key,
                    value: 0.0,
                    allowed: "an integer >= 1",
                });
            }
        }
        if self.dither.is_on() {
            let half = self.loop_hz / (2.0 * self.dither.frequency_hz);
            if libm::fabs(half - libm::round(half)) > 1e-9 || half < 1.0 {
                return Err(ConfigError::DitherNotDivisor {
                    loop_hz: self.loop_hz,
                    frequency_hz: self.dither.frequency_hz,
                });
            }
            if self.dither.amplitude_a >= self.current_limit_a {
                return Err(ConfigError::Range {
                    key: "control.dither.amplitude_a",
                    value: self.dither.amplitude_a,
                    allowed: "below control.current_limit_a",
                });
            }
        }
        Ok(())
    }

    /// Cycles per half period of the dither (≥ 1), valid after `validate`.
    pub fn dither_half_period_cycles(&self) -> u32 {
        // round(x) as u32, x ≥ 0, by truncation (x − trunc(x) is exact):
        // what libm::round gives, without its cost in every cycle.
        let x = self.loop_hz / (2.0 * self.dither.frequency_hz);
        let whole = x as u32;
        if x - f64::from(whole) >= 0.5 {
            whole.saturating_add(1)
        } else {
            whole
        }
    }
}

impl Default for ControlConfig {
    fn default() -> Self {
        ControlConfig::DEFAULT
    }
}

/// Why a [`ControlConfig`] was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum ConfigError {
    /// A value outside its range.
    #[error("`{key}` = {value} is out of range: must be {allowed}")]
    Range {
        /// The key, as in the file.
        key: &'static str,
        /// The rejected value.
        value: f64,
        /// The allowed range.
        allowed: &'static str,
    },
    /// The dither's half period is not a whole number of cycles.
    #[error(
        "`control.dither.frequency_hz` = {frequency_hz} Hz does not divide `control.loop_hz` = {loop_hz} Hz \
         into an even number of cycles (loop_hz / (2 f) must be a whole number >= 1)"
    )]
    DitherNotDivisor {
        /// Loop rate.
        loop_hz: f64,
        /// Dither frequency.
        frequency_hz: f64,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dither_half_period_is_the_rounded_ratio() {
        let mut config = ControlConfig::DEFAULT;
        for loop_hz in [100.0, 250.0, 500.0, 999.0, 1000.0, 2000.0, 4000.0] {
            for k in 1..2000 {
                config.loop_hz = loop_hz;
                config.dither.frequency_hz = 0.37 * f64::from(k);
                let x = loop_hz / (2.0 * config.dither.frequency_hz);
                assert_eq!(
                    config.dither_half_period_cycles(),
                    libm::round(x) as u32,
                    "{x}"
                );
            }
            // Exact halves round up, as libm::round does.
            config.dither.frequency_hz = loop_hz / 5.0;
            assert_eq!(config.dither_half_period_cycles(), 3);
        }
    }
}
