//! The servo's reaction to each thing the bus and its nodes report: one
//! table, [`POLICY`](crate::bus_health::table::POLICY), that the code applies and the docs print
//! (a test renders it and compares it with docs/reliability.md).
//!
//! ```text
//!  error frame ─► BusEvent ─┐
//!  ENOBUFS / sent ──────────┼─► BusHealth::on_input(phase, input) ─► Reaction
//!  SO_RXQ_OVFL delta ───────┤     (bus state, latched fault,          (log, EMCY, fault,
//!  boot-up / heartbeat loss ┘      nodes to re-configure, counts)      re-boot, refuse start)
//! ```
//!
//! The policy is sans-IO like the rest of the crate: the shell (servod's
//! supervisor, never its real-time thread) feeds it what the socket and the
//! CANopen layer saw, and carries out the [`Reaction`]: it logs, sends the
//! EMCY, hands the fault to the control loop, re-boots nodes.

use crate::bus_health::error_frame::BusEvent;
use crate::bus_health::table::{
    Class, Trigger, CLASS_COUNT, EMCY_BUS_OFF, EMCY_CAN_OVERRUN, EMCY_HEARTBEAT, POLICY,
};
use crate::protocol::EmcyCode;

/// Whether the loop is still starting (nodes booting, no SYNC yet) or
/// running.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Before the first SYNC: the NMT boot sequence owns the nodes.
    Starting,
    /// The loop runs.
    Running,
}

/// What clears the fault of a bus-off once the bus is back (`can.recover`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Recover {
    /// An operator reset (the default): the nodes are re-booted, and the
    /// loop stays in fault until someone looks.
    #[default]
    Reset,
    /// Automatically, as soon as every node is re-configured.
    Auto,
}

/// The policy's settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PolicyConfig {
    /// What clears a bus-off fault.
    pub recover: Recover,
    /// Transmit drops in a row that make a fault (a single one is counted).
    pub tx_drop_fault_count: u32,
}

impl PolicyConfig {
    /// `recover = "reset"`, a fault at 3 transmit drops in a row.
    pub const DEFAULT: PolicyConfig = PolicyConfig {
        recover: Recover::Reset,
        tx_drop_fault_count: 3,
    };
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// One thing the shell saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    /// An event of an error frame.
    Bus(BusEvent),
    /// A frame could not be queued (`ENOBUFS`: the transmit queue is full).
    TxDropped,
    /// A frame was queued.
    TxSent,
    /// Our own socket's receive queue overflowed (`SO_RXQ_OVFL` delta).
    RxOverflow {
        /// Frames the kernel dropped since the last report.
        dropped: u32,
    },
    /// A node sent its boot-up message (NMT state 0): it has reset.
    NodeBootUp {
        /// Its node id.
        node: u8,
    },
    /// A node's heartbeat did not come within its consumer time.
    HeartbeatLost {
        /// Its node id.
        node: u8,
    },
    /// The NMT master finished configuring a node (read back and started).
    NodeConfigured {
        /// Its node id.
        node: u8,
    },
    /// An operator reset.
    OperatorReset,
}

/// The bus state as the controller's error counters put it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BusState {
    /// Error active: normal.
    #[default]
    ErrorActive,
    /// An error counter at the warning level.
    Warning,
    /// Error passive.
    ErrorPassive,
    /// Bus off.
    BusOff,
}

impl BusState {
    /// The snake-case name.
    pub fn name(self) -> &'static str {
        match self {
            BusState::ErrorActive => "error_active",
            BusState::Warning => "warning",
            BusState::ErrorPassive => "error_passive",
            BusState::BusOff => "bus_off",
        }
    }
}

/// A fault the policy latched.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// The controller went bus off.
    BusOff,
    /// Frames could not be queued, this many in a row.
    TxDrops {
        /// Drops in a row.
        in_a_row: u32,
    },
    /// A node sent a boot-up message while the loop ran.
    NodeReset {
        /// Its node id.
        node: u8,
    },
    /// A node's heartbeat was lost while the loop ran.
    HeartbeatLost {
        /// Its node id.
        node: u8,
    },
}

impl Fault {
    /// The EMCY error code of the fault (the controller's fault code).
    pub fn code(self) -> EmcyCode {
        match self {
            Fault::BusOff => EMCY_BUS_OFF,
            Fault::TxDrops { .. } => EMCY_CAN_OVERRUN,
            Fault::NodeReset { .. } | Fault::HeartbeatLost { .. } => EMCY_HEARTBEAT,
        }
    }
}

impl core::fmt::Display for Fault {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Fault::BusOff => write!(f, "bus off"),
            Fault::TxDrops { in_a_row } => {
                write!(
                    f,
                    "{in_a_row} frames in a row could not be sent (transmit queue full)"
                )
            }
            Fault::NodeReset { node } => {
                write!(
                    f,
                    "node {node} sent a boot-up message while running: it has reset"
                )
            }
            Fault::HeartbeatLost { node } => write!(f, "node {node}'s heartbeat was lost"),
        }
    }
}

/// What the shell is to do about one input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[must_use = "a reaction carries a fault and frames the shell must act on"]
pub struct Reaction {
    /// Log this (the state changed, or a fault).
    pub log: bool,
    /// Send this EMCY.
    pub emcy: Option<EmcyCode>,
    /// Hand this fault to the loop (latched).
    pub fault: Option<Fault>,
    /// Send the safe (disabled, zero-current) command as soon as the bus
    /// takes frames again.
    pub queue_safe_command: bool,
    /// Re-boot every node through the CANopen boot sequence.
    pub reboot_nodes: bool,
    /// Re-configure this node before the loop may go active.
    pub reconfigure_node: Option<u8>,
    /// Do not start: no other node acknowledges.
    pub refuse_start: bool,
    /// The latched fault was cleared.
    pub cleared: bool,
}

/// Counters, one per [`Class`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ClassCounts([u64; CLASS_COUNT]);

impl ClassCounts {
    /// The count of `class`.
    pub fn get(&self, class: Class) -> u64 {
        self.0[class as usize]
    }

    /// Every class with its count, in the order of [`Class::ALL`].
    pub fn iter(&self) -> impl Iterator<Item = (Class, u64)> + '_ {
        Class::ALL.iter().map(move |c| (*c, self.get(*c)))
    }

    fn add(&mut self, class: Class, n: u64) {
        let slot = &mut self.0[class as usize];
        *slot = slot.saturating_add(n);
    }
}

/// The bus's health and the policy's memory: bus state, the latched fault,
/// nodes that must be configured again, counters.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BusHealth {
    config: PolicyConfig,
    state: BusState,
    tx_drops_in_a_row: u32,
    latched: Option<Fault>,
    /// The node ids of the bus (1..=127), one bit each.
    nodes: u128,
    /// Those waiting for re-configuration.
    to_configure: u128,
    counts: ClassCounts,
}

impl BusHealth {
    /// A healthy bus with the CANopen nodes `nodes` (ids outside 1..=127
    /// are ignored: they cannot be on the bus).
    pub fn new(config: PolicyConfig, nodes: &[u8]) -> Self {
        BusHealth {
            config,
            state: BusState::ErrorActive,
            tx_drops_in_a_row: 0,
            latched: None,
            nodes: nodes.iter().fold(0, |m, &n| m | node_bit(n)),
            to_configure: 0,
            counts: ClassCounts::default(),
        }
    }

    /// The bus state.
    pub fn state(&self) -> BusState {
        self.state
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<Fault> {
        self.latched
    }

    /// The counters.
    pub fn counts(&self) -> &ClassCounts {
        &self.counts
    }

    /// Whether `node` must be configured again before the loop may go
    /// active.
    pub fn needs_configuration(&self, node: u8) -> bool {
        self.to_configure & node_bit(node) != 0
    }

    /// True when nothing holds the loop back: no latched fault, the bus on,
    /// every node configured.
    pub fn may_go_active(&self) -> bool {
        self.latched.is_none() && self.state != BusState::BusOff && self.to_configure == 0
    }

    /// Applies [`POLICY`] to one input.
    pub fn on_input(&mut self, phase: Phase, input: Input) -> Reaction {
        let mut r = Reaction::default();
        let class = match input {
            Input::Bus(event) => Class::of_event(event),
            Input::TxDropped => Class::TxDropped,
            Input::RxOverflow { .. } => Class::RxOverflow,
            Input::NodeBootUp { .. } => Class::NodeBootUp,
            Input::HeartbeatLost { .. } => Class::HeartbeatLost,
            Input::TxSent => {
                self.tx_drops_in_a_row = 0;
                return r;
            }
            Input::NodeConfigured { node } => {
                self.to_configure &= !node_bit(node);
                if self.config.recover == Recover::Auto
                    && self.latched == Some(Fault::BusOff)
                    && self.state != BusState::BusOff
                    && self.to_configure == 0
                {
                    self.latched = None;
                    r.cleared = true;
                    r.log = true;
                }
                return r;
            }
            Input::OperatorReset => {
                if self.latched.is_some() && self.state != BusState::BusOff {
                    self.latched = None;
                    r.cleared = true;
                    r.log = true;
                }
                return r;
            }
        };
        let row = POLICY[class as usize];
        let first_of_class = self.counts.get(class) == 0;
        self.counts.add(
            class,
            match input {
                Input::RxOverflow { dropped } => dropped.into(),
                _ => 1,
            },
        );
        let before = self.state;
        self.state = match input {
            Input::Bus(BusEvent::Warning { .. }) => BusState::Warning,
            Input::Bus(BusEvent::ErrorPassive { .. }) => BusState::ErrorPassive,
            Input::Bus(BusEvent::ErrorActive) | Input::Bus(BusEvent::Restarted) => {
                BusState::ErrorActive
            }
            Input::Bus(BusEvent::BusOff) => BusState::BusOff,
            _ => self.state,
        };
        let changed = before != self.state;
        let node = match input {
            Input::NodeBootUp { node } | Input::HeartbeatLost { node } => Some(node),
            _ => None,
        };
        // Node events while starting belong to the boot sequence.
        let running_node_event = node.is_some() && phase == Phase::Running;
        // Logged on a change of state, never per frame: a bus-state class
        // when the state changes, any other logged class the first time it
        // is seen and whenever it makes a fault.
        let state_class = matches!(
            class,
            Class::Warning | Class::ErrorPassive | Class::ErrorActive | Class::BusOff
        );
        r.log = row.log
            && if state_class {
                changed
            } else {
                first_of_class || running_node_event
            };
        if class == Class::TxDropped {
            self.tx_drops_in_a_row = self.tx_drops_in_a_row.saturating_add(1);
        }
        // An EMCY once per episode: on entering error passive, on the
        // restart, on the fault of a node.
        r.emcy = match class {
            Class::ErrorPassive if changed => row.emcy,
            Class::ErrorPassive => None,
            Class::NodeBootUp | Class::HeartbeatLost if !running_node_event => None,
            Class::TxDropped => None,
            _ => row.emcy,
        };
        let fault = match (row.fault, input) {
            (Trigger::Never, _) => None,
            (Trigger::Always, Input::Bus(BusEvent::BusOff)) => Some(Fault::BusOff),
            (Trigger::Always, Input::NodeBootUp { node }) if running_node_event => {
                Some(Fault::NodeReset { node })
            }
            (Trigger::Always, Input::HeartbeatLost { node }) if running_node_event => {
                Some(Fault::HeartbeatLost { node })
            }
            (Trigger::InARow, _) if self.tx_drops_in_a_row == self.config.tx_drop_fault_count => {
                Some(Fault::TxDrops {
                    in_a_row: self.tx_drops_in_a_row,
                })
            }
            _ => None,
        };
        if let Some(fault) = fault {
            if class == Class::TxDropped {
                r.emcy = row.emcy;
                r.log = true;
            }
            // The first fault is the one an operator must see; a later one
            // is logged but does not overwrite it.
            if self.latched.is_none() {
                self.latched = Some(fault);
            }
            r.fault = Some(fault);
        }
        if class == Class::BusOff {
            r.queue_safe_command = true;
        }
        if row.reboot_nodes {
            // Every node must be configured again; the shell reports each
            // one with `NodeConfigured`.
            r.reboot_nodes = true;
            self.to_configure = self.nodes;
        }
        if let (true, Some(node)) = (row.reconfigure_node && running_node_event, node) {
            self.to_configure |= node_bit(node);
            r.reconfigure_node = Some(node);
        }
        if class == Class::NoAck && phase == Phase::Starting {
            r.refuse_start = true;
        }
        r
    }
}

/// The bit of a node id in a mask, 0 outside 1..=127.
fn node_bit(node: u8) -> u128 {
    if (1..128).contains(&node) {
        1u128 << node
    } else {
        0
    }
}
