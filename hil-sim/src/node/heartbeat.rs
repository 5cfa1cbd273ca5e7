//! The CiA 301 heartbeats of both nodes: a boot-up message (NMT state 0)
//! on the first call, then `heartbeat_valve` and `heartbeat_sensor`
//! (operational, 5) every [`NodeConfig::heartbeat_period`] of wall time.
//!
//! [`NodeConfig::heartbeat_period`]: super::NodeConfig::heartbeat_period

use std::time::Duration;

use firmware_model::protocol::{Heartbeat, Message, NmtState, NodeRole};

use super::{Node, Output};

impl Node {
    pub(super) fn boot(&mut self, now: Duration, out: &mut Output) {
        if self.state.booted {
            return;
        }
        self.state.booted = true;
        self.state.next_heartbeat = now + self.config.heartbeat_period;
        for role in [NodeRole::Valve, NodeRole::Sensor] {
            self.emit(
                &Message::Heartbeat(Heartbeat {
                    node: role,
                    state: NmtState::BootUp,
                }),
                out,
            );
        }
    }

    /// The operational heartbeats, when due at `now`.
    pub(super) fn heartbeats(&mut self, now: Duration, out: &mut Output) {
        let period = self.config.heartbeat_period;
        if now >= self.state.next_heartbeat {
            for role in [NodeRole::Valve, NodeRole::Sensor] {
                self.emit(
                    &Message::Heartbeat(Heartbeat {
                        node: role,
                        state: NmtState::Operational,
                    }),
                    out,
                );
            }
            self.state.next_heartbeat += period;
            if self.state.next_heartbeat <= now {
                // Late by more than a period (a stalled process): skip the
                // missed beats rather than send a burst.
                self.state.next_heartbeat = now + period;
            }
        }
    }
}
