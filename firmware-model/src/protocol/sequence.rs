//! SYNC counters and the freshness of a frame that carries one.
//!
//! The controller produces one SYNC per control cycle with a counter that
//! runs 1, 2, …, 240, 1, … (CiA 301, synchronous counter overflow value
//! 240). Every SYNC-driven frame carries the counter of the SYNC it answers
//! (`valve_status`, `actuator_position`) or belongs to (`valve_command`).
//! The control loop compares that counter with the one it expects:
//!
//! * [`classify`] is the pure comparison: same counter → [`Freshness::Fresh`];
//!   up to [`MAX_STALE_AGE`] cycles behind → [`Freshness::Stale`]; otherwise
//!   ahead → [`Freshness::Future`] (a counter from a SYNC not yet sent: a
//!   second SYNC producer, or a node that lost track).
//! * [`FreshnessTracker`] remembers the last counter it accepted as fresh
//!   from one stream, and reports a frame that carries it again as
//!   [`Freshness::Repeated`] (a duplicate, or a node that re-sent old data):
//!   its data has been used already.

/// A SYNC counter value, always in `1..=240`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SyncCounter(u8);

/// Frames at most this many cycles behind the expected counter are
/// [`Freshness::Stale`]; further behind they count as ahead
/// ([`Freshness::Future`]). With 240 counter values that splits the circle
/// into 119 cycles behind and 120 ahead.
pub const MAX_STALE_AGE: u8 = 119;

impl SyncCounter {
    /// The smallest counter value, 1.
    pub const MIN: u8 = 1;
    /// The largest counter value, 240 (CiA 301 allows 2..=240 as overflow
    /// value; this protocol uses 240).
    pub const MAX: u8 = 240;
    /// The first counter after start-up, 1.
    pub const FIRST: SyncCounter = SyncCounter(1);

    /// The counter `value`, if it is in `1..=240`.
    pub const fn new(value: u8) -> Option<SyncCounter> {
        if value >= Self::MIN && value <= Self::MAX {
            Some(SyncCounter(value))
        } else {
            None
        }
    }

    /// The value, in `1..=240`.
    pub const fn get(self) -> u8 {
        self.0
    }

    /// The counter of the next SYNC: +1, 240 wraps to 1.
    pub const fn next(self) -> SyncCounter {
        if self.0 >= Self::MAX {
            SyncCounter(Self::MIN)
        } else {
            SyncCounter(self.0 + 1)
        }
    }

    /// The counter of the previous SYNC: −1, 1 wraps to 240.
    pub const fn prev(self) -> SyncCounter {
        if self.0 <= Self::MIN {
            SyncCounter(Self::MAX)
        } else {
            SyncCounter(self.0 - 1)
        }
    }

    /// How many SYNCs lie from `earlier` to `self`, modulo 240 (0..=239).
    pub const fn cycles_since(self, earlier: SyncCounter) -> u8 {
        // Both are in 1..=240, so the sum stays below 480 and is exact in u16.
        let d = (self.0 as u16 + Self::MAX as u16 - earlier.0 as u16) % Self::MAX as u16;
        d as u8
    }
}

impl Default for SyncCounter {
    fn default() -> Self {
        SyncCounter::FIRST
    }
}

/// How a received counter relates to the expected one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Freshness {
    /// The expected counter: data of this cycle.
    Fresh,
    /// The counter of the last fresh frame again: data already used (only
    /// [`FreshnessTracker`] can tell).
    Repeated,
    /// An older cycle's data, `age` cycles behind (1..=[`MAX_STALE_AGE`]).
    Stale {
        /// Cycles behind the expected counter.
        age: u8,
    },
    /// A counter the controller has not sent yet, `ahead` cycles ahead
    /// (1..=120).
    Future {
        /// Cycles ahead of the expected counter.
        ahead: u8,
    },
}

/// Compares a `received` counter with the `expected` one (the counter of the
/// SYNC this cycle's data should answer). Never returns
/// [`Freshness::Repeated`]: that needs memory, see [`FreshnessTracker`].
pub const fn classify(expected: SyncCounter, received: SyncCounter) -> Freshness {
    let age = expected.cycles_since(received);
    if age == 0 {
        Freshness::Fresh
    } else if age <= MAX_STALE_AGE {
        Freshness::Stale { age }
    } else {
        Freshness::Future {
            ahead: SyncCounter::MAX - age,
        }
    }
}

/// Classifies the counters of one stream of frames (e.g. `valve_status`),
/// remembering the last counter accepted as fresh so that a frame carrying
/// it again is [`Freshness::Repeated`].
///
/// A stream that stays silent for exactly a multiple of 240 cycles and then
/// sends the remembered counter would be taken for a repeat; the controller's
/// feedback timeout trips long before that.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FreshnessTracker {
    last_fresh: Option<SyncCounter>,
}

impl FreshnessTracker {
    /// A tracker that has accepted nothing yet.
    pub const fn new() -> Self {
        FreshnessTracker { last_fresh: None }
    }

    /// The counter of the last frame accepted as fresh.
    pub const fn last_fresh(&self) -> Option<SyncCounter> {
        self.last_fresh
    }

    /// Classifies `received` against `expected`, and remembers it if fresh.
    pub fn observe(&mut self, expected: SyncCounter, received: SyncCounter) -> Freshness {
        if self.last_fresh == Some(received) {
            return Freshness::Repeated;
        }
        let f = classify(expected, received);
        if f == Freshness::Fresh {
            self.last_fresh = Some(received);
        }
        f
    }

    /// Forgets the last fresh counter (after a restart of the stream).
    pub fn reset(&mut self) {
        self.last_fresh = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(v: u8) -> SyncCounter {
        SyncCounter::new(v).expect("test counter in range")
    }

    #[test]
    fn range() {
        assert_eq!(SyncCounter::new(0), None);
        assert_eq!(SyncCounter::new(241), None);
        assert_eq!(SyncCounter::new(255), None);
        assert_eq!(SyncCounter::new(1).map(SyncCounter::get), Some(1));
        assert_eq!(SyncCounter::new(240).map(SyncCounter::get), Some(240));
    }

    #[test]
    fn next_and_prev_wrap() {
        assert_eq!(c(1).next(), c(2));
        assert_eq!(c(240).next(), c(1));
        assert_eq!(c(1).prev(), c(240));
        let mut k = SyncCounter::FIRST;
        for _ in 0..240 {
            k = k.next();
        }
        assert_eq!(k, SyncCounter::FIRST);
        for v in 1..=240 {
            assert_eq!(c(v).next().prev(), c(v));
        }
    }

    #[test]
    fn classify_cases() {
        assert_eq!(classify(c(5), c(5)), Freshness::Fresh);
        assert_eq!(classify(c(5), c(4)), Freshness::Stale { age: 1 });
        assert_eq!(classify(c(1), c(240)), Freshness::Stale { age: 1 });
        assert_eq!(classify(c(2), c(239)), Freshness::Stale { age: 3 });
        assert_eq!(classify(c(5), c(6)), Freshness::Future { ahead: 1 });
        assert_eq!(classify(c(240), c(1)), Freshness::Future { ahead: 1 });
        assert_eq!(classify(c(120), c(1)), Freshness::Stale { age: 119 });
        assert_eq!(classify(c(121), c(1)), Freshness::Future { ahead: 120 });
    }

    #[test]
    fn classify_is_total_and_consistent() {
        for e in 1..=240u8 {
            for r in 1..=240u8 {
                let f = classify(c(e), c(r));
                match f {
                    Freshness::Fresh => assert_eq!(e, r),
                    Freshness::Stale { age } => {
                        assert!((1..=MAX_STALE_AGE).contains(&age));
                        let mut k = c(r);
                        for _ in 0..age {
                            k = k.next();
                        }
                        assert_eq!(k, c(e));
                    }
                    Freshness::Future { ahead } => {
                        assert!((1..=120).contains(&ahead));
                        let mut k = c(e);
                        for _ in 0..ahead {
                            k = k.next();
                        }
                        assert_eq!(k, c(r));
                    }
                    Freshness::Repeated => panic!("classify never says Repeated"),
                }
            }
        }
    }

    #[test]
    fn tracker_flags_repeats() {
        let mut t = FreshnessTracker::new();
        assert_eq!(t.observe(c(10), c(10)), Freshness::Fresh);
        // Same frame again within the cycle.
        assert_eq!(t.observe(c(10), c(10)), Freshness::Repeated);
        // Next cycle, the node did not answer the new SYNC and re-sent.
        assert_eq!(t.observe(c(11), c(10)), Freshness::Repeated);
        // A late frame that was never accepted.
        assert_eq!(t.observe(c(12), c(11)), Freshness::Stale { age: 1 });
        assert_eq!(t.observe(c(12), c(12)), Freshness::Fresh);
        assert_eq!(t.last_fresh(), Some(c(12)));
        t.reset();
        assert_eq!(t.observe(c(12), c(12)), Freshness::Fresh);
        // Across the wrap.
        let mut t = FreshnessTracker::new();
        assert_eq!(t.observe(c(240), c(240)), Freshness::Fresh);
        assert_eq!(t.observe(c(1), c(1)), Freshness::Fresh);
        assert_eq!(t.observe(c(2), c(1)), Freshness::Repeated);
    }
}
