//! The policy table: one row per class of what the bus and its nodes
//! report, saying what the servo does about it. [`POLICY`] is data;
//! [`crate::bus_health::policy::BusHealth`] applies it, and a test prints
//! it into docs/reliability.md.

use crate::bus_health::error_frame::BusEvent;
use crate::protocol::EmcyCode;

/// CiA 301 emergency code "communication, generic" (0x8100): bus off.
pub const EMCY_BUS_OFF: EmcyCode = EmcyCode(0x8100);
/// CiA 301 "CAN overrun (objects lost)" (0x8110): transmit drops.
pub const EMCY_CAN_OVERRUN: EmcyCode = EmcyCode::CAN_OVERRUN;
/// CiA 301 "CAN in error passive mode" (0x8120).
pub const EMCY_ERROR_PASSIVE: EmcyCode = EmcyCode::CAN_ERROR_PASSIVE;
/// CiA 301 "life guard error or heartbeat error" (0x8130): a node's
/// heartbeat lost, or its unexpected boot-up (it reset).
pub const EMCY_HEARTBEAT: EmcyCode = EmcyCode::FEEDBACK_TIMEOUT;
/// CiA 301 "recovered from bus off" (0x8140).
pub const EMCY_BUS_OFF_RECOVERED: EmcyCode = EmcyCode::BUS_OFF_RECOVERED;

/// The classes counted (one counter each; labels of the metrics).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Class {
    /// [`BusEvent::Warning`].
    Warning,
    /// [`BusEvent::ErrorPassive`].
    ErrorPassive,
    /// [`BusEvent::ErrorActive`].
    ErrorActive,
    /// [`BusEvent::BusOff`].
    BusOff,
    /// [`BusEvent::Restarted`].
    Restarted,
    /// [`BusEvent::NoAck`].
    NoAck,
    /// [`BusEvent::Protocol`].
    Protocol,
    /// [`BusEvent::LostArbitration`].
    LostArbitration,
    /// [`BusEvent::TxTimeout`].
    TxTimeout,
    /// [`BusEvent::ControllerRxOverflow`] and [`BusEvent::ControllerTxOverflow`].
    ControllerOverflow,
    /// [`BusEvent::Transceiver`].
    Transceiver,
    /// [`BusEvent::BusError`].
    BusError,
    /// [`Input::TxDropped`].
    TxDropped,
    /// [`Input::RxOverflow`] (counts frames).
    RxOverflow,
    /// [`Input::NodeBootUp`].
    NodeBootUp,
    /// [`Input::HeartbeatLost`].
    HeartbeatLost,
}

/// How many [`Class`]es there are.
pub const CLASS_COUNT: usize = 16;

impl Class {
    /// Every class, in the order of [`POLICY`].
    pub const ALL: [Class; CLASS_COUNT] = [
        Class::Warning,
        Class::ErrorPassive,
        Class::ErrorActive,
        Class::BusOff,
        Class::Restarted,
        Class::NoAck,
        Class::Protocol,
        Class::LostArbitration,
        Class::TxTimeout,
        Class::ControllerOverflow,
        Class::Transceiver,
        Class::BusError,
        Class::TxDropped,
        Class::RxOverflow,
        Class::NodeBootUp,
        Class::HeartbeatLost,
    ];

    /// The snake-case name (summary, status, metric label).
    pub fn name(self) -> &'static str {
        POLICY[self as usize].name
    }

    pub(crate) fn of_event(event: BusEvent) -> Class {
        match event {
            BusEvent::Warning { .. } => Class::Warning,
            BusEvent::ErrorPassive { .. } => Class::ErrorPassive,
            BusEvent::ErrorActive => Class::ErrorActive,
            BusEvent::ControllerRxOverflow | BusEvent::ControllerTxOverflow => {
                Class::ControllerOverflow
            }
            BusEvent::BusOff => Class::BusOff,
            BusEvent::Restarted => Class::Restarted,
            BusEvent::NoAck => Class::NoAck,
            BusEvent::Protocol { .. } => Class::Protocol,
            BusEvent::LostArbitration { .. } => Class::LostArbitration,
            BusEvent::TxTimeout => Class::TxTimeout,
            BusEvent::Transceiver { .. } => Class::Transceiver,
            BusEvent::BusError => Class::BusError,
        }
    }
}

/// What a class does while running, as data: the row of the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Row {
    /// The class, as [`Class::name`] gives it.
    pub name: &'static str,
    /// Logged (on a change of state, never per frame).
    pub log: bool,
    /// The EMCY the controller sends (once per episode).
    pub emcy: Option<EmcyCode>,
    /// Makes a latched fault while running.
    pub fault: Trigger,
    /// Re-boots the nodes through the CANopen boot sequence.
    pub reboot_nodes: bool,
    /// Needs the node re-configured before the loop may go active.
    pub reconfigure_node: bool,
    /// The reaction in words, as docs/reliability.md prints it.
    pub text: &'static str,
}

/// When a class makes a fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trigger {
    /// Never: counted (and logged where the row says).
    Never,
    /// At once.
    Always,
    /// After [`PolicyConfig::tx_drop_fault_count`] in a row.
    InARow,
}

const fn row(name: &'static str, text: &'static str) -> Row {
    Row {
        name,
        log: false,
        emcy: None,
        fault: Trigger::Never,
        reboot_nodes: false,
        reconfigure_node: false,
        text,
    }
}

/// The policy table, one row per [`Class`] in the order of [`Class::ALL`].
pub const POLICY: [Row; CLASS_COUNT] = [
    Row { log: true, ..row("warning", "count, log; keep running") },
    Row {
        log: true,
        emcy: Some(EMCY_ERROR_PASSIVE),
        ..row("error_passive", "keep running; EMCY 0x8120 once per episode, log")
    },
    Row { log: true, ..row("error_active", "log (back to error active)") },
    Row {
        log: true,
        fault: Trigger::Always,
        ..row(
            "bus_off",
            "fault at once, latched: the valve's command timeout takes it to its safe state while nothing can be sent; the safe command is queued for when the bus is back",
        )
    },
    Row {
        log: true,
        emcy: Some(EMCY_BUS_OFF_RECOVERED),
        reboot_nodes: true,
        ..row(
            "restarted",
            "EMCY 0x8140, re-boot the nodes through the CANopen boot sequence; stay in fault until a reset (`can.recover = \"reset\"`) or until every node is configured again (`\"auto\"`)",
        )
    },
    Row {
        log: true,
        ..row("no_ack", "while starting: refuse to start, \"no other node acknowledges\"; while running: count, log")
    },
    row("protocol", "count (with its location)"),
    row("lost_arbitration", "count"),
    Row { log: true, ..row("tx_timeout", "count, log") },
    Row { log: true, ..row("controller_overflow", "count, log (frames lost in the controller)") },
    Row { log: true, ..row("transceiver", "count, log") },
    row("bus_error", "count"),
    Row {
        log: true,
        emcy: Some(EMCY_CAN_OVERRUN),
        fault: Trigger::InARow,
        ..row("tx_dropped", "a single one counted; `can.tx_drop_fault_count` in a row: fault")
    },
    Row {
        log: true,
        ..row(
            "rx_overflow",
            "counted, logged the first time; a fault only when feedback is lost as a result (the feedback timeout)",
        )
    },
    Row {
        log: true,
        emcy: Some(EMCY_HEARTBEAT),
        fault: Trigger::Always,
        reconfigure_node: true,
        ..row("node_boot_up", "while running: fault naming the node; re-configure it before the loop may go active again")
    },
    Row {
        log: true,
        emcy: Some(EMCY_HEARTBEAT),
        fault: Trigger::Always,
        reconfigure_node: true,
        ..row("heartbeat_lost", "while running: fault naming the node; re-configure it before the loop may go active again")
    },
];
