//! The loop's counters, named once: the controller's receive and fault
//! counters plus the bus's own. [`LoopCounters`] holds them as atomics for
//! the real-time thread to publish; [`CounterSnapshot`] is a copy with the
//! same named fields for the summary, the SIGUSR1 log and `--summary-json`.
//! Both types and their one ordered list ([`CounterSnapshot::named`]) come
//! from the single table in the `counters!` invocation below, so a counter
//! cannot be added, renamed or misspelt in one place only.

use std::sync::atomic::{AtomicU64, Ordering};

use firmware_model::control::cycle::Counters;
use serde::{Deserialize, Serialize};

/// Counters the bus adds to the controller's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BusCounters {
    /// Error frames received.
    pub bus_errors: u64,
    /// Frames the interface did not take (ENOBUFS or down).
    pub tx_dropped: u64,
    /// Frames the kernel dropped from our full receive queue
    /// (`SO_RXQ_OVFL`, cumulative).
    pub rx_overflow: u64,
    /// Error frames the supervisor's ring had no room for (counted in
    /// `bus_errors`, not classified).
    pub error_frames_lost: u64,
}

macro_rules! counters {
    (
        controller { $($(#[$cdoc:meta])* $c:ident,)* }
        bus { $($(#[$bdoc:meta])* $b:ident,)* }
    ) => {
        /// The counters as the real-time thread publishes them: one atomic
        /// each, stored with `Relaxed` (each is a statistic on its own).
        #[derive(Debug, Default)]
        pub struct LoopCounters {
            $($(#[$cdoc])* pub $c: AtomicU64,)*
            $($(#[$bdoc])* pub $b: AtomicU64,)*
        }

        /// A copy of every counter.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
        pub struct CounterSnapshot {
            $($(#[$cdoc])* pub $c: u64,)*
            $($(#[$bdoc])* pub $b: u64,)*
        }

        impl LoopCounters {
            /// Publishes the controller's and the bus's counters (real-time
            /// thread: stores only).
            pub fn publish(&self, controller: &Counters, bus: &BusCounters) {
                // Exhaustive: a counter the controller gains and this table
                // lacks is a compile error here, not a counter never shown.
                let Counters { $($c,)* } = *controller;
                let BusCounters { $($b,)* } = *bus;
                $(self.$c.store($c, Ordering::Relaxed);)*
                $(self.$b.store($b, Ordering::Relaxed);)*
            }

            /// Reads every counter.
            pub fn snapshot(&self) -> CounterSnapshot {
                CounterSnapshot {
                    $($c: self.$c.load(Ordering::Relaxed),)*
                    $($b: self.$b.load(Ordering::Relaxed),)*
                }
            }
        }

        impl CounterSnapshot {
            /// How many counters there are.
            pub const COUNT: usize = [$(stringify!($c),)* $(stringify!($b),)*].len();

            /// Every counter with its name, in the table's order.
            pub fn named(&self) -> [(&'static str, u64); Self::COUNT] {
                [$((stringify!($c), self.$c),)* $((stringify!($b), self.$b),)*]
            }
        }
    };
}

counters! {
    controller {
        /// Cycles run.
        cycles,
        /// Frames received and parsed.
        frames_received,
        /// Feedback frames of the current cycle.
        fresh,
        /// Feedback frames from earlier cycles.
        stale,
        /// Feedback frames repeating the last fresh counter.
        repeated,
        /// Feedback frames with a counter not yet sent.
        future,
        /// Frames with an id outside the protocol.
        unknown_id,
        /// Frames of a known id with the wrong length.
        wrong_length,
        /// Frames with out-of-range values, reserved bits, RTR or extended ids.
        malformed,
        /// Valid frames the controller does not consume.
        ignored,
        /// Cycles that ended without complete feedback.
        missing_feedback,
        /// EMCYs received from other nodes.
        emcy_received,
        /// Cycles whose deadline was missed.
        overruns,
        /// Gain schedules installed.
        schedules,
        /// Frames that could not be encoded (a non-finite value).
        encode_errors,
    }
    bus {
        /// Error frames received.
        bus_errors,
        /// Frames the interface did not take.
        tx_dropped,
        /// Frames the kernel dropped from the full receive queue.
        rx_overflow,
        /// Error frames not handed to the supervisor (its ring full).
        error_frames_lost,
    }
}

impl CounterSnapshot {
    /// `name=value` pairs separated by spaces, for a log line.
    pub fn log_line(&self) -> String {
        self.named()
            .iter()
            .map(|(name, value)| format!("{name}={value}"))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn publish_and_snapshot_keep_every_counter_under_its_own_name() {
        // Distinct values per field: a counter stored into its neighbour's
        // slot, or listed under another name, shows.
        let controller = Counters {
            cycles: 1,
            frames_received: 2,
            fresh: 3,
            stale: 4,
            repeated: 5,
            future: 6,
            unknown_id: 7,
            wrong_length: 8,
            malformed: 9,
            ignored: 10,
            missing_feedback: 11,
            emcy_received: 12,
            overruns: 13,
            schedules: 14,
            encode_errors: 15,
        };
        let bus = BusCounters {
            bus_errors: 16,
            tx_dropped: 17,
            rx_overflow: 18,
            error_frames_lost: 19,
        };
        let shared = LoopCounters::default();
        shared.publish(&controller, &bus);
        let s = shared.snapshot();
        assert_eq!((s.stale, s.unknown_id, s.overruns), (4, 7, 13));
        assert_eq!(s.encode_errors, 15);
        assert_eq!((s.bus_errors, s.tx_dropped), (16, 17));
        let named = s.named();
        assert_eq!(named.len(), 19);
        assert_eq!(named[0], ("cycles", 1));
        assert_eq!(named[10], ("missing_feedback", 11));
        assert_eq!(named[14], ("encode_errors", 15));
        assert_eq!(named[16], ("tx_dropped", 17));
        assert_eq!(named[17], ("rx_overflow", 18));
        assert_eq!(named[18], ("error_frames_lost", 19));
        assert!(s.log_line().contains("wrong_length=8 malformed=9"));
        let json = serde_json::to_value(s).unwrap();
        assert_eq!(json["future"], 6);
        assert_eq!(json["schedules"], 14);
    }
}
