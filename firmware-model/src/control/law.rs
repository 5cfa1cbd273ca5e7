//! The control law of one cycle: position error → average spool opening
//! y_d → torque-motor current, with the dither superimposed.
//!
//! ```text
//! y_d = clamp(K_p (r − x) + v_r / K_v, ± spool_limit)     (velocity feed-forward)
//! i   = y_d / gain + dither_sign · dither_amplitude       (clamped to ± current_limit)
//! ```
//!
//! The current that holds the spool at y_d is y_d divided by the pilot's
//! gain (m/A); the rectangular dither on top becomes the trapezoid of
//! [`crate::control::dither_signal`], and its average is the y_d the
//! transfer function of Eq. 48 responds to.

use crate::control::schedule::Schedule;

/// Inputs of one evaluation of the law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawInput {
    /// Reference position r, m.
    pub reference_m: f64,
    /// Reference velocity (for feed-forward), m/s.
    pub reference_velocity_m_s: f64,
    /// Measured actuator position x, m.
    pub position_m: f64,
    /// The dither's sign this cycle (+1/−1), or 0 without dither.
    pub dither_sign: f64,
    /// Dither current amplitude, A.
    pub dither_amplitude_a: f64,
    /// Largest current ever commanded, A.
    pub current_limit_a: f64,
    /// Scale on the offset current (1 normally; ramps to 0 on shutdown).
    pub offset_scale: f64,
}

/// What the law commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LawOutput {
    /// Average spool opening y_d, m.
    pub spool_demand_m: f64,
    /// The current that gives y_d, A.
    pub offset_current_a: f64,
    /// Total commanded current (offset + dither), A.
    pub current_a: f64,
    /// Whether y_d or the current hit its limit.
    pub saturated: bool,
}

/// Evaluates the law. Pure: no state, no allocation.
pub fn evaluate(schedule: &Schedule, input: &LawInput) -> LawOutput {
    let error = input.reference_m - input.position_m;
    let feed_forward = if schedule.kv_per_s > 0.0 {
        input.reference_velocity_m_s / schedule.kv_per_s
    } else {
        0.0
    };
    let wanted = schedule.kp * error + feed_forward;
    let limit = schedule.spool_limit_m;
    let spool = wanted.clamp(-limit, limit);
    let offset = spool / schedule.gain_m_per_a * input.offset_scale;
    let total = offset + input.dither_sign * input.dither_amplitude_a;
    let current = total.clamp(-input.current_limit_a, input.current_limit_a);
    LawOutput {
        spool_demand_m: spool,
        offset_current_a: offset,
        current_a: current,
        saturated: spool != wanted || current != total,
    }
}
