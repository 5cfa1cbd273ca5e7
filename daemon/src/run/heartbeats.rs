//! When each CANopen node's last heartbeat arrived, for the metrics'
//! `servod_node_heartbeat_age_seconds`: written by the NMT master's watcher
//! thread (it receives the heartbeats), read by the supervisor. Atomics
//! only; two slots, one per node, taken by the first heartbeat of a node.

use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};

use firmware_model::canopen::function_code;

use crate::run::rt_sys::{self, Nanos};

/// One node's slot.
#[derive(Debug, Default)]
struct Slot {
    /// The node id (0: free).
    node: AtomicU8,
    /// CLOCK_MONOTONIC of its last heartbeat, ns.
    at_ns: AtomicU64,
}

/// The last heartbeat of each node heard.
#[derive(Debug, Default)]
pub struct NodeHeartbeats {
    slots: [Slot; 2],
}

impl NodeHeartbeats {
    /// Notes the frame `id` if it is a heartbeat (0x701..=0x77F), now.
    pub fn heard(&self, id: u16) {
        let Some(node) = id
            .checked_sub(function_code::HEARTBEAT)
            .and_then(|n| u8::try_from(n).ok())
            .filter(|n| (1..=127).contains(n))
        else {
            return;
        };
        let now = rt_sys::now_ns();
        for slot in &self.slots {
            // A free slot is taken; a slot of this node is ours.
            let ours =
                match slot
                    .node
                    .compare_exchange(0, node, Ordering::AcqRel, Ordering::Acquire)
                {
                    Ok(_) => true,
                    Err(held) => held == node,
                };
            if ours {
                slot.at_ns.store(now, Ordering::Release);
                return;
            }
        }
    }

    /// (node, seconds since its last heartbeat) of each node heard, at
    /// `now_ns`.
    pub fn ages_s(&self, now_ns: Nanos) -> Vec<(u8, f64)> {
        self.slots
            .iter()
            .filter_map(|s| {
                let node = s.node.load(Ordering::Acquire);
                let at = s.at_ns.load(Ordering::Acquire);
                (node != 0 && at != 0).then(|| (node, now_ns.saturating_sub(at) as f64 * 1e-9))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heartbeats_of_two_nodes_are_kept_and_others_ignored() {
        let h = NodeHeartbeats::default();
        assert!(h.ages_s(rt_sys::now_ns()).is_empty());
        h.heard(0x710);
        h.heard(0x181); // not a heartbeat
        h.heard(0x700); // node 0: none
        h.heard(0x720);
        h.heard(0x730); // a third node: no slot left
        h.heard(0x710);
        let later = rt_sys::now_ns() + 2_000_000_000;
        let ages = h.ages_s(later);
        let nodes: Vec<u8> = ages.iter().map(|(n, _)| *n).collect();
        assert_eq!(nodes, [0x10, 0x20]);
        for (_, age) in ages {
            assert!((2.0..3.0).contains(&age), "{age}");
        }
    }
}
