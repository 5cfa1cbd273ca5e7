//! The bus's health in servod: `firmware_model::bus_health`'s policy table
//! applied twice to the same inputs in the same order.
//!
//! * [`BusReporter`], in the real-time thread: each error frame (parsed
//!   there, no allocation) and each transmit drop goes through its
//!   [`BusHealth`]; the reaction's fault reaches the controller in the same
//!   cycle (bus off: the command sent at the end of that cycle is already
//!   the disabled one) and its EMCY goes out with that cycle's frames. What
//!   it saw goes, raw, into a ring for the supervisor.
//! * [`BusWatch`], in the supervisor: the same inputs into its own
//!   [`BusHealth`] (so the same states and counts), plus the receive-queue
//!   drops (`SO_RXQ_OVFL`) as they grow; it logs on a change of state,
//!   counts per class for the summary and the status, refuses a start that
//!   no node acknowledges, asks the NMT master to re-boot the nodes after a
//!   restart, clears a bus-off fault by itself with `can.recover = "auto"`,
//!   and refuses an operator reset while the bus is off.
//!
//! ```text
//! rt thread:  error frame ─ ErrorFrame::parse ─► BusHealth ─► controller.node_fault / announce
//!             ENOBUFS, sent ─────────────────────┘    │
//!             BusReport ring ─────────────────────────┴──► BusWatch::drain ─► BusHealth (mirror)
//!             counters.rx_overflow ─(deltas)──────────────►                     └─► log, summary,
//!                                                                                  refuse, re-boot
//! ```

use std::collections::BTreeMap;
use std::sync::atomic::Ordering;

use firmware_model::bus_health::error_frame::protocol_location_name;
use firmware_model::bus_health::{
    BusEvent, BusHealth, BusState, Class, ErrorFrame, Fault, Input, Phase, PolicyConfig, Reaction,
    Recover,
};
use firmware_model::control::cycle::Controller;
use serde::Serialize;
use tracing::{error, info, warn};

use crate::run::bus::{RawErrorFrame, SendOutcome};
use crate::run::can_link::{self, LinkInfo};
use crate::run::rt::Shared;

/// How many reports the ring holds between two supervisor ticks (10 ms):
/// beyond it an error frame is counted as `error_frames_lost`.
pub const ERROR_RING_CAPACITY: usize = 4096;

/// What the real-time thread saw, in order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BusReport {
    /// An error frame, unparsed, and the phase the loop was in.
    Error {
        /// The frame.
        raw: RawErrorFrame,
        /// Starting (no consistent feedback yet) or running.
        phase: Phase,
    },
    /// A frame the interface did not take (`ENOBUFS`).
    TxDropped,
    /// The first frame queued after drops (ends a run of drops).
    TxSent,
}

/// The two ends for one run: the real-time thread's and the supervisor's.
pub fn channel(policy: PolicyConfig, nodes: &[u8]) -> (BusReporter, BusWatch) {
    let (tx, rx) = rtrb::RingBuffer::<BusReport>::new(ERROR_RING_CAPACITY);
    let reporter = BusReporter {
        ring: tx,
        health: BusHealth::new(policy, nodes),
        dropping: false,
        phase: Phase::Starting,
    };
    let watch = BusWatch {
        reports: rx,
        health: BusHealth::new(policy, nodes),
        policy,
        rx_overflow_seen: 0,
        malformed: 0,
        refused: None,
        managed_nodes: false,
        iface: String::from("the bus"),
        node_events: [0; 2],
    };
    (reporter, watch)
}

/// The real-time thread's end: no allocation, no lock, no log.
pub struct BusReporter {
    ring: rtrb::Producer<BusReport>,
    health: BusHealth,
    dropping: bool,
    phase: Phase,
}

impl BusReporter {
    /// The loop had consistent feedback: from now on it runs (a missing
    /// acknowledgement is no reason to refuse the start any more).
    pub fn running(&mut self) {
        self.phase = Phase::Running;
    }

    /// An error frame: the policy's fault and EMCY to `controller` at once;
    /// `false` when the ring was full (the supervisor misses it).
    pub fn error_frame(&mut self, raw: RawErrorFrame, controller: &mut Controller) -> bool {
        if let Ok(frame) = ErrorFrame::parse(raw.id_word, &raw.data) {
            for event in frame.events().iter() {
                let r = self.health.on_input(self.phase, Input::Bus(event));
                act(&r, controller);
            }
        }
        self.ring
            .push(BusReport::Error {
                raw,
                phase: self.phase,
            })
            .is_ok()
    }

    /// The outcome of one send: drops in a row fault the loop.
    pub fn sent(&mut self, outcome: SendOutcome, controller: &mut Controller) {
        let dropped = outcome == SendOutcome::Dropped;
        if !dropped && !self.dropping {
            return;
        }
        self.dropping = dropped;
        let (input, report) = if dropped {
            (Input::TxDropped, BusReport::TxDropped)
        } else {
            (Input::TxSent, BusReport::TxSent)
        };
        let r = self.health.on_input(self.phase, input);
        act(&r, controller);
        // A full ring: the mirror's in-a-row count lags; the fault is here.
        let _ = self.ring.push(report);
    }
}

/// The part of a reaction the loop carries out.
fn act(r: &Reaction, controller: &mut Controller) {
    match (r.fault, r.emcy) {
        // The controller's fault EMCY is the fault's code.
        (Some(fault), _) => controller.node_fault(fault.code()),
        (None, Some(code)) => controller.announce(code),
        (None, None) => {}
    }
}

/// The supervisor's end.
pub struct BusWatch {
    reports: rtrb::Consumer<BusReport>,
    health: BusHealth,
    policy: PolicyConfig,
    rx_overflow_seen: u64,
    malformed: u64,
    refused: Option<String>,
    managed_nodes: bool,
    iface: String,
    /// The NMT master's boot-ups and heartbeat losses (its own policy
    /// instance reacts to them; counted here for the summary).
    node_events: [u64; 2],
}

/// The bus's health in the summary.
#[derive(Debug, Clone, Serialize, PartialEq, Eq)]
pub struct BusHealthSummary {
    /// The last bus state (error_active, warning, error_passive, bus_off).
    pub state: String,
    /// The policy's latched fault, if any.
    pub fault: Option<String>,
    /// Each class of the policy table with its count.
    pub counts: BTreeMap<&'static str, u64>,
    /// Error frames that were no error frames (wrong length).
    pub malformed_error_frames: u64,
    /// The interface as the kernel describes it at the end (rtnetlink;
    /// none for the loopback bus).
    pub interface: Option<LinkInfo>,
}

impl BusWatch {
    /// Names `iface` in messages; `managed_nodes`: an NMT master re-boots
    /// the nodes when asked ([`Shared::reboot_nodes`]).
    pub fn on(mut self, iface: &str, managed_nodes: bool) -> Self {
        iface.clone_into(&mut self.iface);
        self.managed_nodes = managed_nodes;
        self
    }

    /// Classifies what arrived since the last call and carries out the
    /// supervisor's part of the reactions.
    pub fn drain(&mut self, shared: &Shared) {
        while let Ok(report) = self.reports.pop() {
            match report {
                BusReport::Error { raw, phase } => {
                    match ErrorFrame::parse(raw.id_word, &raw.data) {
                        Ok(frame) => {
                            for event in frame.events().iter() {
                                self.apply(shared, phase, Input::Bus(event), Some(&frame));
                            }
                        }
                        Err(e) => {
                            self.malformed += 1;
                            warn!("CAN: {e}");
                        }
                    }
                }
                BusReport::TxDropped => self.apply(shared, Phase::Running, Input::TxDropped, None),
                BusReport::TxSent => self.apply(shared, Phase::Running, Input::TxSent, None),
            }
        }
        let total = shared.counters.rx_overflow.load(Ordering::Relaxed);
        if total > self.rx_overflow_seen {
            let dropped = u32::try_from(total - self.rx_overflow_seen).unwrap_or(u32::MAX);
            self.rx_overflow_seen = total;
            self.apply(shared, Phase::Running, Input::RxOverflow { dropped }, None);
        }
        self.recover_automatically(shared);
        for (seen, count) in self.node_events.iter_mut().zip(&shared.node_events) {
            *seen = count.load(Ordering::Relaxed);
        }
    }

    fn apply(&mut self, shared: &Shared, phase: Phase, input: Input, frame: Option<&ErrorFrame>) {
        let reaction = self.health.on_input(phase, input);
        if reaction.log {
            log(self.health.state(), input, frame);
        }
        if let Some(fault) = reaction.fault {
            // The real-time thread faulted the loop already.
            error!("CAN: {fault}; the loop faults");
        }
        if reaction.refuse_start && self.refused.is_none() {
            self.refused = Some(format!(
                "no other node acknowledges on {}: nothing else is powered or connected \
                 (check the wiring, the termination and the nodes' supply)",
                self.iface
            ));
        }
        if reaction.reboot_nodes {
            info!(
                "CAN: the controller is bus-on again; {}",
                if self.managed_nodes {
                    "the NMT master re-boots the nodes"
                } else {
                    "no NMT master: the nodes are not re-booted"
                }
            );
            if self.managed_nodes {
                shared.reboot_nodes.store(true, Ordering::Release);
            }
            if self.policy.recover == Recover::Reset && self.health.fault().is_some() {
                warn!("CAN: the loop stays in fault until an operator reset (can.recover = \"reset\")");
            }
        }
    }

    /// `can.recover = "auto"`: once the bus is on again and every node is
    /// configured, the bus-off fault clears itself (an operator reset).
    fn recover_automatically(&mut self, shared: &Shared) {
        let nodes_ready = !shared.reboot_nodes.load(Ordering::Acquire)
            && !shared.nodes_pending.load(Ordering::Acquire);
        if self.policy.recover == Recover::Auto
            && self.health.fault() == Some(Fault::BusOff)
            && self.health.state() != BusState::BusOff
            && nodes_ready
        {
            let r = self.health.on_input(Phase::Running, Input::OperatorReset);
            if r.cleared {
                info!("CAN: bus on and every node configured: the bus-off fault clears (can.recover = \"auto\")");
                shared.reset.store(true, Ordering::Relaxed);
            }
        }
    }

    /// An operator reset: `false` (logged) while the bus is off, when it
    /// must not be passed to the loop.
    pub fn operator_reset(&mut self) -> bool {
        if self.health.state() == BusState::BusOff {
            warn!("reset refused: the CAN controller is bus off (it must be bus-on again first)");
            return false;
        }
        let _ = self.health.on_input(Phase::Running, Input::OperatorReset);
        true
    }

    /// Why the loop must not run: nobody acknowledges while starting.
    pub fn refusal(&self) -> Option<&str> {
        self.refused.as_deref()
    }

    /// The figures for the summary.
    pub fn summary(&self) -> BusHealthSummary {
        let mut counts: BTreeMap<&'static str, u64> = self
            .health
            .counts()
            .iter()
            .map(|(class, n)| (class.name(), n))
            .collect();
        for (class, n) in [Class::NodeBootUp, Class::HeartbeatLost]
            .iter()
            .zip(self.node_events)
        {
            *counts.entry(class.name()).or_insert(0) += n;
        }
        BusHealthSummary {
            state: self.health.state().name().to_string(),
            fault: self.health.fault().map(|f| f.to_string()),
            counts,
            malformed_error_frames: self.malformed,
            interface: can_link::query(&self.iface).ok(),
        }
    }
}

/// The log line of one reaction that asks for one.
fn log(state: BusState, input: Input, frame: Option<&ErrorFrame>) {
    let state = state.name();
    let counters = frame.and_then(ErrorFrame::error_counters);
    match input {
        Input::Bus(BusEvent::Protocol { kind, location }) => warn!(
            state,
            ?counters,
            "CAN: protocol error type {kind:#04x} at {}",
            protocol_location_name(location)
        ),
        Input::Bus(event) => warn!(state, ?counters, "CAN: {event:?}; bus {state}"),
        Input::RxOverflow { dropped } => warn!(
            dropped,
            "CAN: the kernel dropped frames from servod's full receive queue"
        ),
        Input::TxDropped => warn!("CAN: the interface's transmit queue is full (ENOBUFS)"),
        _ => info!(state, "CAN: {input:?}"),
    }
}
