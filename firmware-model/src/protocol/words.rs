//! The bit-field and enumerated values that messages carry: control and
//! status words, EMCY codes, the error register, NMT and controller states.

/// CiA 408-style device control word of the valve (`valve_command`).
///
/// Bits 0..=3 are D, H, M, R as in CiA 408; bits 4..=15 are reserved and a
/// frame that sets one is rejected. The usual words are the constants
/// [`ControlWord::DISABLED`], [`ControlWord::HOLD`] and
/// [`ControlWord::ACTIVE`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ControlWord(pub u16);

impl ControlWord {
    /// Bit 0, D: enable the valve electronics (leave DISABLED).
    pub const ENABLE: u16 = 1 << 0;
    /// Bit 1, H: hold (go to or stay in HOLD: the valve holds its
    /// hold setpoint).
    pub const HOLD_BIT: u16 = 1 << 1;
    /// Bit 2, M: device mode active (follow `current_setpoint`).
    pub const ACTIVE_BIT: u16 = 1 << 2;
    /// Bit 3, R: reset fault (acts on its rising edge).
    pub const RESET_FAULT: u16 = 1 << 3;
    /// Bits that must be zero.
    pub const RESERVED_MASK: u16 = !0x000F;

    /// All bits clear: DISABLED.
    pub const DISABLED: ControlWord = ControlWord(0);
    /// D|H: HOLD.
    pub const HOLD: ControlWord = ControlWord(Self::ENABLE | Self::HOLD_BIT);
    /// D|H|M: DEVICE MODE ACTIVE, the valve follows the current setpoint.
    pub const ACTIVE: ControlWord = ControlWord(Self::ENABLE | Self::HOLD_BIT | Self::ACTIVE_BIT);

    /// This word with the reset-fault bit set.
    pub const fn with_reset_fault(self) -> ControlWord {
        ControlWord(self.0 | Self::RESET_FAULT)
    }

    /// Whether every bit of `mask` is set.
    pub const fn contains(self, mask: u16) -> bool {
        self.0 & mask == mask
    }

    /// The reserved bits that are set (0 for a valid word).
    pub const fn reserved_bits(self) -> u16 {
        self.0 & Self::RESERVED_MASK
    }
}

/// CiA 408-style device status word of the valve (`valve_status`).
///
/// Bits 0..=3 are D, H, M, R as in CiA 408 (the state and "ready"); bit 4
/// (fault) and bit 5 (limit) are this product's manufacturer-specific bits;
/// bits 6..=15 are reserved and a frame that sets one is rejected.
///
/// Its constants are single-bit `u16` masks (`HOLD_BIT`, `ACTIVE_BIT`,
/// …), never whole words: the valve reports a state, the controller does
/// not send a status word, so unlike [`ControlWord::ACTIVE`] there is no
/// whole-word constant; [`StatusWord::state`] decodes one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct StatusWord(pub u16);

/// The valve's device state, from its [`StatusWord`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ValveState {
    /// D clear: not ready or DISABLED.
    Disabled,
    /// D|H: HOLD.
    Hold,
    /// D|H|M: DEVICE MODE ACTIVE.
    Active,
    /// Fault bit set (FAULT or FAULT REACTION, whatever D/H/M say).
    Fault,
}

impl StatusWord {
    /// Bit 0, D: electronics enabled.
    pub const ENABLED: u16 = 1 << 0;
    /// Bit 1, H: holding.
    pub const HOLD_BIT: u16 = 1 << 1;
    /// Bit 2, M: device mode active.
    pub const ACTIVE_BIT: u16 = 1 << 2;
    /// Bit 3, R: ready (no fault pending).
    pub const READY: u16 = 1 << 3;
    /// Bit 4: in FAULT or FAULT REACTION.
    pub const FAULT: u16 = 1 << 4;
    /// Bit 5: spool or current at its limit.
    pub const LIMIT: u16 = 1 << 5;
    /// Bits that must be zero.
    pub const RESERVED_MASK: u16 = !0x003F;

    /// Whether every bit of `mask` is set.
    pub const fn contains(self, mask: u16) -> bool {
        self.0 & mask == mask
    }

    /// The reserved bits that are set (0 for a valid word).
    pub const fn reserved_bits(self) -> u16 {
        self.0 & Self::RESERVED_MASK
    }

    /// The device state these bits encode.
    pub const fn state(self) -> ValveState {
        if self.0 & Self::FAULT != 0 {
            ValveState::Fault
        } else if self.contains(Self::ENABLED | Self::HOLD_BIT | Self::ACTIVE_BIT) {
            ValveState::Active
        } else if self.contains(Self::ENABLED | Self::HOLD_BIT) {
            ValveState::Hold
        } else {
            ValveState::Disabled
        }
    }
}

/// A CiA 301 emergency error code (EMCY bytes 0..=1, also
/// `controller_status.fault_code`).
///
/// Any 16-bit code is accepted from the bus (other vendors' devices send
/// their own); the constants are the codes this product sends, as listed in
/// the DBC's `VAL_` tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct EmcyCode(pub u16);

impl EmcyCode {
    /// 0x0000: error reset or no error.
    pub const NO_ERROR: EmcyCode = EmcyCode(0x0000);
    /// 0x1000: generic error.
    pub const GENERIC_ERROR: EmcyCode = EmcyCode(0x1000);
    /// 0x2310: current, device output side (torque-motor current limit).
    pub const CURRENT_LIMIT: EmcyCode = EmcyCode(0x2310);
    /// 0x8110: CAN overrun (objects lost).
    pub const CAN_OVERRUN: EmcyCode = EmcyCode(0x8110);
    /// 0x8120: CAN in error-passive mode (bus errors).
    pub const CAN_ERROR_PASSIVE: EmcyCode = EmcyCode(0x8120);
    /// 0x8130: life guard or heartbeat error: feedback timeout, sensor or
    /// valve lost.
    pub const FEEDBACK_TIMEOUT: EmcyCode = EmcyCode(0x8130);
    /// 0x8140: recovered from bus off.
    pub const BUS_OFF_RECOVERED: EmcyCode = EmcyCode(0x8140);
    /// 0xFF01 (device specific): feedback arrived but with an old
    /// `sync_counter`.
    pub const STALE_FEEDBACK: EmcyCode = EmcyCode(0xFF01);
    /// 0xFF02 (device specific): actuator position outside its limits.
    pub const POSITION_LIMIT: EmcyCode = EmcyCode(0xFF02);
    /// 0xFF03 (device specific): control-loop deadline overruns.
    pub const DEADLINE_OVERRUN: EmcyCode = EmcyCode(0xFF03);
    /// 0xFF04 (device specific): another node sent an EMCY.
    pub const NODE_EMCY_RECEIVED: EmcyCode = EmcyCode(0xFF04);

    /// Every code the product uses, with its DBC value-table name.
    pub const KNOWN: [(EmcyCode, &'static str); 11] = [
        (Self::NO_ERROR, "no_error"),
        (Self::GENERIC_ERROR, "generic_error"),
        (Self::CURRENT_LIMIT, "current_limit"),
        (Self::CAN_OVERRUN, "can_overrun"),
        (Self::CAN_ERROR_PASSIVE, "can_error_passive"),
        (Self::FEEDBACK_TIMEOUT, "feedback_timeout"),
        (Self::BUS_OFF_RECOVERED, "bus_off_recovered"),
        (Self::STALE_FEEDBACK, "stale_feedback"),
        (Self::POSITION_LIMIT, "position_limit"),
        (Self::DEADLINE_OVERRUN, "deadline_overrun"),
        (Self::NODE_EMCY_RECEIVED, "node_emcy_received"),
    ];

    /// The DBC value-table name of this code, if the product uses it.
    pub fn name(self) -> Option<&'static str> {
        Self::KNOWN
            .iter()
            .find(|(c, _)| *c == self)
            .map(|(_, n)| *n)
    }
}

/// CiA 301 error register (object 0x1001, EMCY byte 2). Bit 6 is reserved
/// and a frame that sets it is rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ErrorRegister(pub u8);

impl ErrorRegister {
    /// Bit 0: generic error (set whenever any other bit is).
    pub const GENERIC: u8 = 1 << 0;
    /// Bit 1: current.
    pub const CURRENT: u8 = 1 << 1;
    /// Bit 2: voltage.
    pub const VOLTAGE: u8 = 1 << 2;
    /// Bit 3: temperature.
    pub const TEMPERATURE: u8 = 1 << 3;
    /// Bit 4: communication error (overrun, error state).
    pub const COMMUNICATION: u8 = 1 << 4;
    /// Bit 5: device-profile specific.
    pub const DEVICE_PROFILE: u8 = 1 << 5;
    /// Bit 7: manufacturer specific.
    pub const MANUFACTURER: u8 = 1 << 7;
    /// Bit 6: reserved, must be zero.
    pub const RESERVED_MASK: u8 = 1 << 6;
}

/// CiA 301 NMT state, the heartbeat's only byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NmtState {
    /// 0x00: boot-up message.
    BootUp,
    /// 0x04: stopped.
    Stopped,
    /// 0x05: operational.
    Operational,
    /// 0x7F: pre-operational.
    PreOperational,
}

impl NmtState {
    /// Every state with its DBC value-table name.
    pub const ALL: [(NmtState, &'static str); 4] = [
        (NmtState::BootUp, "boot_up"),
        (NmtState::Stopped, "stopped"),
        (NmtState::Operational, "operational"),
        (NmtState::PreOperational, "pre_operational"),
    ];

    /// The state as CiA 301 writes it (`boot-up`, `pre-operational` …),
    /// for people: `servod canopen` prints it.
    pub const fn name(self) -> &'static str {
        match self {
            NmtState::BootUp => "boot-up",
            NmtState::Stopped => "stopped",
            NmtState::Operational => "operational",
            NmtState::PreOperational => "pre-operational",
        }
    }

    /// The byte on the wire.
    pub const fn raw(self) -> u8 {
        match self {
            NmtState::BootUp => 0x00,
            NmtState::Stopped => 0x04,
            NmtState::Operational => 0x05,
            NmtState::PreOperational => 0x7F,
        }
    }

    /// The state for a wire byte, if it is one.
    pub const fn from_raw(raw: u8) -> Option<NmtState> {
        match raw {
            0x00 => Some(NmtState::BootUp),
            0x04 => Some(NmtState::Stopped),
            0x05 => Some(NmtState::Operational),
            0x7F => Some(NmtState::PreOperational),
            _ => None,
        }
    }
}

/// State of the controller (servod), `controller_status.state`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ControllerState {
    /// 0: starting, waiting for the nodes.
    Init,
    /// 1: valve disabled.
    Disabled,
    /// 2: valve holding.
    Hold,
    /// 3: closed loop active.
    Active,
    /// 4: fault; `fault_code` says which.
    Fault,
}

impl ControllerState {
    /// Every state with its DBC value-table name ([`ControllerState::name`]).
    pub const ALL: [(ControllerState, &'static str); 5] = [
        (ControllerState::Init, ControllerState::Init.name()),
        (ControllerState::Disabled, ControllerState::Disabled.name()),
        (ControllerState::Hold, ControllerState::Hold.name()),
        (ControllerState::Active, ControllerState::Active.name()),
        (ControllerState::Fault, ControllerState::Fault.name()),
    ];

    /// The DBC value-table name (`init`, `active`, …), as logs and the
    /// summary print it.
    pub const fn name(self) -> &'static str {
        match self {
            ControllerState::Init => "init",
            ControllerState::Disabled => "disabled",
            ControllerState::Hold => "hold",
            ControllerState::Active => "active",
            ControllerState::Fault => "fault",
        }
    }

    /// The byte on the wire.
    pub const fn raw(self) -> u8 {
        match self {
            ControllerState::Init => 0,
            ControllerState::Disabled => 1,
            ControllerState::Hold => 2,
            ControllerState::Active => 3,
            ControllerState::Fault => 4,
        }
    }

    /// The state for a wire byte, if it is one.
    pub const fn from_raw(raw: u8) -> Option<ControllerState> {
        match raw {
            0 => Some(ControllerState::Init),
            1 => Some(ControllerState::Disabled),
            2 => Some(ControllerState::Hold),
            3 => Some(ControllerState::Active),
            4 => Some(ControllerState::Fault),
            _ => None,
        }
    }
}
