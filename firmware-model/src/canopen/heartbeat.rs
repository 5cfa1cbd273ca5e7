//! Heartbeat (CiA 301 §7.2.8.3.2): the producer a node runs (object 0x1017,
//! producer heartbeat time in ms, 0 = off) and the consumer an NMT master
//! runs, one watch per node with its own timeout (object 0x1016 format).
//!
//! The consumer reports a boot-up message (state byte 0x00) as its own
//! event, distinct from a heartbeat: a node that boots while the network is
//! running has reset and must be configured again.

use super::nmt::NmtState;
use super::{frame, function_code, node_of, Duration, Frame, NodeId};

/// The heartbeat producer of one node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Producer {
    node: NodeId,
    period: Option<Duration>,
    next: Duration,
}

impl Producer {
    /// A producer for `node` with the producer heartbeat time `period_ms`
    /// (0x1017; 0 = none); the first heartbeat is due one period after
    /// `now` (the boot-up message stands for the one at `now`).
    pub fn new(node: NodeId, period_ms: u16, now: Duration) -> Producer {
        let mut p = Producer {
            node,
            period: None,
            next: now,
        };
        p.set_period_ms(period_ms, now);
        p
    }

    /// Applies a new 0x1017 value: the next heartbeat is due one new period
    /// after `now`.
    pub fn set_period_ms(&mut self, period_ms: u16, now: Duration) {
        self.period = match period_ms {
            0 => None,
            ms => Some(Duration::from_millis(u64::from(ms))),
        };
        if let Some(p) = self.period {
            self.next = now.saturating_add(p);
        }
    }

    /// The producer heartbeat time in ms (0 = off).
    pub fn period_ms(&self) -> u16 {
        self.period
            .map_or(0, |p| u16::try_from(p.as_millis()).unwrap_or(u16::MAX))
    }

    /// When the next heartbeat is due, if any.
    pub fn poll_timeout(&self) -> Option<Duration> {
        self.period.map(|_| self.next)
    }

    /// The heartbeat to send at `now` reporting `state`, if one is due.
    /// Due times advance by whole periods from the last one (no drift); a
    /// caller late by more than a period gets one frame, not a burst.
    #[must_use = "the heartbeat must be sent"]
    pub fn poll(&mut self, now: Duration, state: NmtState) -> Option<Frame> {
        let period = self.period?;
        if now < self.next {
            return None;
        }
        self.next = self.next.saturating_add(period);
        if self.next <= now {
            self.next = now.saturating_add(period);
        }
        Some(emit(self.node, state))
    }
}

/// The heartbeat (or, with [`NmtState::BootUp`], the boot-up message) of
/// `node`: COB-ID 0x700 + node id, one byte.
#[must_use = "the heartbeat must be sent"]
pub fn emit(node: NodeId, state: NmtState) -> Frame {
    frame(node.cob_id(function_code::HEARTBEAT), &[state.raw()])
}

/// The 0x1016 sub-entry for watching `node` with `timeout_ms`: node id in
/// bits 16..=23, time in bits 0..=15.
pub const fn consumer_entry(node: NodeId, timeout_ms: u16) -> u32 {
    ((node.get() as u32) << 16) | timeout_ms as u32
}

/// What the consumer saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeartbeatEvent {
    /// A boot-up message: the node has (re)started and is pre-operational.
    BootUp {
        /// Who.
        node: NodeId,
    },
    /// The first heartbeat of a watched node, or the first after it was
    /// lost.
    Seen {
        /// Who.
        node: NodeId,
        /// Its state.
        state: NmtState,
    },
    /// A heartbeat with another state than the last.
    Changed {
        /// Who.
        node: NodeId,
        /// Before.
        from: NmtState,
        /// Now.
        to: NmtState,
    },
    /// No heartbeat for longer than the node's consumer time.
    Lost {
        /// Who.
        node: NodeId,
        /// The state it last reported.
        last: NmtState,
        /// When that was.
        last_seen: Duration,
    },
    /// A frame on 0x700 + node that is not one byte with a valid state.
    Malformed {
        /// From whom.
        node: NodeId,
        /// Its first data byte (if any).
        byte: Option<u8>,
        /// Its length.
        len: u8,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Watched {
    /// Nothing heard yet (or lost): no timeout runs.
    Silent,
    /// Heard at `at`, last state `state`.
    Alive { state: NmtState, at: Duration },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Watch {
    node: NodeId,
    timeout: Duration,
    seen: Watched,
}

/// Why a node could not be watched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ConsumerError {
    /// All `N` watches are in use.
    #[error("heartbeat consumer is full ({capacity} nodes); cannot watch node {node}")]
    Full {
        /// The node that did not fit.
        node: NodeId,
        /// How many the consumer holds.
        capacity: usize,
    },
    /// A timeout of 0 ms would never expire (0x1016 uses 0 for "off").
    #[error("heartbeat consumer time for node {0} must be above 0 ms")]
    ZeroTimeout(NodeId),
}

/// A heartbeat consumer for up to `N` nodes. Monitoring of a node starts
/// with its first heartbeat or boot-up message (CiA 301).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Consumer<const N: usize> {
    watches: [Option<Watch>; N],
}

impl<const N: usize> Default for Consumer<N> {
    fn default() -> Self {
        Consumer { watches: [None; N] }
    }
}

impl<const N: usize> Consumer<N> {
    /// A consumer that watches no node.
    pub fn new() -> Self {
        Self::default()
    }

    /// Watches `node` with `timeout_ms` (replacing its earlier timeout).
    pub fn watch(&mut self, node: NodeId, timeout_ms: u16) -> Result<(), ConsumerError> {
        if timeout_ms == 0 {
            return Err(ConsumerError::ZeroTimeout(node));
        }
        let timeout = Duration::from_millis(u64::from(timeout_ms));
        if let Some(w) = self.watches.iter_mut().flatten().find(|w| w.node == node) {
            w.timeout = timeout;
            return Ok(());
        }
        let slot = self
            .watches
            .iter_mut()
            .find(|w| w.is_none())
            .ok_or(ConsumerError::Full { node, capacity: N })?;
        *slot = Some(Watch {
            node,
            timeout,
            seen: Watched::Silent,
        });
        Ok(())
    }

    /// Stops watching `node`.
    pub fn unwatch(&mut self, node: NodeId) {
        for w in &mut self.watches {
            if w.is_some_and(|w| w.node == node) {
                *w = None;
            }
        }
    }

    /// The last state `node` reported, if it is watched and alive.
    pub fn state(&self, node: NodeId) -> Option<NmtState> {
        self.watches
            .iter()
            .flatten()
            .find(|w| w.node == node)
            .and_then(|w| match w.seen {
                Watched::Alive { state, .. } => Some(state),
                Watched::Silent => None,
            })
    }

    /// Takes a received frame. Boot-up messages and heartbeats of nodes
    /// that are not watched are still reported (a scan sees them); other
    /// frames give `None`.
    pub fn on_frame(&mut self, now: Duration, frame: &Frame) -> Option<HeartbeatEvent> {
        let node = node_of(frame.id(), function_code::HEARTBEAT)?;
        let data = frame.data();
        let state = match data {
            [b] => NmtState::from_raw(*b),
            _ => None,
        };
        let Some(state) = state else {
            return Some(HeartbeatEvent::Malformed {
                node,
                byte: data.first().copied(),
                len: frame.len(),
            });
        };
        let before = self
            .watches
            .iter_mut()
            .flatten()
            .find(|w| w.node == node)
            .map(|w| {
                let before = w.seen;
                w.seen = Watched::Alive { state, at: now };
                before
            });
        Some(match (state, before) {
            (NmtState::BootUp, _) => HeartbeatEvent::BootUp { node },
            (_, Some(Watched::Alive { state: from, .. })) if from != state => {
                HeartbeatEvent::Changed {
                    node,
                    from,
                    to: state,
                }
            }
            (_, Some(Watched::Alive { .. })) => return None,
            (_, Some(Watched::Silent) | None) => HeartbeatEvent::Seen { node, state },
        })
    }

    /// The next timeout at `now`, if any watched node is overdue (call
    /// again until `None`: each lost node is reported once, and watched
    /// again from its next heartbeat).
    pub fn poll(&mut self, now: Duration) -> Option<HeartbeatEvent> {
        for w in self.watches.iter_mut().flatten() {
            if let Watched::Alive { state, at } = w.seen {
                if now > at.saturating_add(w.timeout) {
                    w.seen = Watched::Silent;
                    return Some(HeartbeatEvent::Lost {
                        node: w.node,
                        last: state,
                        last_seen: at,
                    });
                }
            }
        }
        None
    }

    /// The earliest time at which [`Consumer::poll`] may report a loss.
    pub fn poll_timeout(&self) -> Option<Duration> {
        self.watches
            .iter()
            .flatten()
            .filter_map(|w| match w.seen {
                Watched::Alive { at, .. } => Some(at.saturating_add(w.timeout)),
                Watched::Silent => None,
            })
            .min()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    #[test]
    fn producer_period_and_change() {
        let n = NodeId::new(0x10).unwrap();
        let mut p = Producer::new(n, 100, ms(0));
        assert_eq!(p.poll(ms(99), NmtState::PreOperational), None);
        let f = p.poll(ms(100), NmtState::PreOperational).unwrap();
        assert_eq!((f.id(), f.data()), (0x710, &[0x7Fu8][..]));
        assert_eq!(p.poll_timeout(), Some(ms(200)));
        // Late by 3.5 periods: one frame, then back on a period from now.
        assert!(p.poll(ms(550), NmtState::Operational).is_some());
        assert_eq!(p.poll(ms(551), NmtState::Operational), None);
        assert_eq!(p.poll_timeout(), Some(ms(650)));
        p.set_period_ms(20, ms(560));
        assert_eq!(p.period_ms(), 20);
        assert_eq!(p.poll_timeout(), Some(ms(580)));
        p.set_period_ms(0, ms(600));
        assert_eq!(p.poll(ms(10_000), NmtState::Operational), None);
        assert_eq!(p.poll_timeout(), None);
        assert_eq!(consumer_entry(n, 250), 0x0010_00FA);
    }

    #[test]
    fn consumer_events() {
        let a = NodeId::new(0x10).unwrap();
        let b = NodeId::new(0x20).unwrap();
        let mut c = Consumer::<1>::new();
        c.watch(a, 150).unwrap();
        assert_eq!(
            c.watch(b, 150),
            Err(ConsumerError::Full {
                node: b,
                capacity: 1
            })
        );
        assert_eq!(c.watch(a, 0), Err(ConsumerError::ZeroTimeout(a)));
        assert_eq!(
            c.poll(ms(10_000)),
            None,
            "no monitoring before the first heartbeat"
        );
        let boot = emit(a, NmtState::BootUp);
        assert_eq!(
            c.on_frame(ms(0), &boot),
            Some(HeartbeatEvent::BootUp { node: a })
        );
        let pre = emit(a, NmtState::PreOperational);
        assert_eq!(
            c.on_frame(ms(100), &pre),
            Some(HeartbeatEvent::Changed {
                node: a,
                from: NmtState::BootUp,
                to: NmtState::PreOperational
            })
        );
        assert_eq!(c.on_frame(ms(200), &pre), None);
        assert_eq!(c.poll_timeout(), Some(ms(350)));
        assert_eq!(c.poll(ms(350)), None, "exactly at the timeout is not late");
        assert_eq!(
            c.poll(ms(351)),
            Some(HeartbeatEvent::Lost {
                node: a,
                last: NmtState::PreOperational,
                last_seen: ms(200)
            })
        );
        assert_eq!(c.poll(ms(10_000)), None, "reported once");
        assert_eq!(c.state(a), None);
        assert_eq!(
            c.on_frame(ms(400), &emit(a, NmtState::Operational)),
            Some(HeartbeatEvent::Seen {
                node: a,
                state: NmtState::Operational
            })
        );
        // An unwatched node is still reported, once per new state.
        assert_eq!(
            c.on_frame(ms(400), &emit(b, NmtState::Stopped)),
            Some(HeartbeatEvent::Seen {
                node: b,
                state: NmtState::Stopped
            })
        );
        assert_eq!(
            c.on_frame(ms(400), &Frame::new(0x720, &[0x05, 0]).unwrap()),
            Some(HeartbeatEvent::Malformed {
                node: b,
                byte: Some(5),
                len: 2
            })
        );
        assert_eq!(
            c.on_frame(ms(400), &Frame::new(0x720, &[0x03]).unwrap()),
            Some(HeartbeatEvent::Malformed {
                node: b,
                byte: Some(3),
                len: 1
            })
        );
        assert_eq!(
            c.on_frame(ms(400), &Frame::new(0x700, &[0x05]).unwrap()),
            None
        );
        assert_eq!(
            c.on_frame(ms(400), &Frame::new(0x610, &[0x05]).unwrap()),
            None
        );
        c.unwatch(a);
        assert_eq!(c.poll(ms(100_000)), None);
    }
}
