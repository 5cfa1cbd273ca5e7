//! The nodes' diagnostic counts.

/// Diagnostic counts. They change on every frame, bad ones included.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// SYNCs answered.
    pub syncs: u64,
    /// Valve commands applied (or received while latched in FAULT).
    pub commands: u64,
    /// Commands whose counter was not that of the last SYNC.
    pub command_counter_mismatches: u64,
    /// Frames rejected for their length.
    pub wrong_length: u64,
    /// Frames with an id the protocol does not use.
    pub unknown_id: u64,
    /// Frames rejected otherwise (out-of-range value, reserved bits,
    /// remote or extended frame).
    pub malformed: u64,
    /// Valid frames of the protocol the nodes do not consume.
    pub ignored: u64,
    /// SYNCs left unanswered and commands not applied because the node
    /// was not operational or the PDO was disabled over SDO.
    pub pdo_ignored: u64,
    /// NMT and SDO frames taken (requests, commands; their effect is the
    /// stacks').
    pub canopen_frames: u64,
    /// Values that could not be put in a frame (NaN): frame not sent.
    pub emit_errors: u64,
    /// Receive timeouts (FAULT trips).
    pub timeouts: u64,
}
