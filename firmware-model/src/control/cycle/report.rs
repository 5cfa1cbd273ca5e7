//! What a cycle reports: the counters, the record of each cycle and the
//! frames to send.

use crate::control::supervisor::State;
use crate::protocol::Frame;

/// Counters of everything received and everything unusual.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Cycles run.
    pub cycles: u64,
    /// Frames received and parsed.
    pub frames_received: u64,
    /// Feedback frames of the current cycle.
    pub fresh: u64,
    /// Feedback frames from earlier cycles.
    pub stale: u64,
    /// Feedback frames repeating the last fresh counter.
    pub repeated: u64,
    /// Feedback frames with a counter not yet sent.
    pub future: u64,
    /// Frames with an id outside the protocol.
    pub unknown_id: u64,
    /// Frames of a known id with the wrong length.
    pub wrong_length: u64,
    /// Frames with out-of-range values, reserved bits, RTR or extended ids.
    pub malformed: u64,
    /// Valid frames that the controller does not consume (its own kinds
    /// sent by someone else, heartbeats …).
    pub ignored: u64,
    /// Cycles that ended without complete feedback.
    pub missing_feedback: u64,
    /// EMCYs received from other nodes.
    pub emcy_received: u64,
    /// Cycles whose deadline was missed (reported by the caller).
    pub overruns: u64,
    /// Gain schedules installed.
    pub schedules: u64,
    /// Frames that could not be encoded (a non-finite value the law or the
    /// schedule produced); each also stored as
    /// [`Controller::last_encode_error`](super::Controller::last_encode_error). A valve command that fails is
    /// replaced by the disabled one, any other frame is not sent.
    pub encode_errors: u64,
}

/// One row of the cycle record (`--record`), filled by the controller; the
/// daemon adds its timing figures.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleRecord {
    /// Cycle index since start (cycles run, skipped slots not counted).
    pub cycle: u64,
    /// SYNC counter of the cycle.
    pub sync_counter: u8,
    /// Controller state (as on the wire).
    pub state: u8,
    /// Reference position, m (absolute).
    pub reference_m: f64,
    /// Measured position, m (NaN when none arrived).
    pub position_m: f64,
    /// Spool position reported by the valve, m (NaN when none arrived).
    pub spool_m: f64,
    /// Average spool opening the law asked for, m.
    pub spool_demand_m: f64,
    /// Commanded current, A.
    pub current_a: f64,
    /// The dither's sign this cycle (+1, −1, 0 without dither).
    pub dither_sign: f64,
    /// Scheduled gain, A/m.
    pub gain_a_per_m: f64,
}

/// The frames to send at the end of a cycle, in order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleOutput {
    /// valve_command, then EMCY, controller_status, heartbeat as due.
    pub frames: [Option<Frame>; 4],
    /// The record of this cycle.
    pub record: CycleRecord,
    /// The state after this cycle.
    pub state: State,
}

impl CycleOutput {
    /// No frames, an empty record, state `Init`: what a caller of
    /// [`super::Controller::end_cycle_into`] starts from.
    pub const NONE: CycleOutput = CycleOutput {
        frames: [None; 4],
        record: CycleRecord {
            cycle: 0,
            sync_counter: 0,
            state: 0,
            reference_m: 0.0,
            position_m: 0.0,
            spool_m: 0.0,
            spool_demand_m: 0.0,
            current_a: 0.0,
            dither_sign: 0.0,
            gain_a_per_m: 0.0,
        },
        state: State::Init,
    };
}
