//! The valve's device (CiA 408-style): the control word, the receive
//! timeout that trips it into FAULT, and the latched fault's reset.

use std::time::Duration;

use firmware_model::plant::Inputs;
use firmware_model::protocol::{ControlWord, EmcyCode, ErrorRegister, StatusWord, ValveCommand};

use super::{Clock, FaultReset, Node, Output, Pdo};

/// The valve's device state (CiA 408-style).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviceState {
    /// Electronics off: no torque-motor current, spool at its fail-safe
    /// centre. The state after start-up.
    Disabled,
    /// Enabled, zero current: the pilot holds the spool at centre.
    Hold,
    /// Following the current setpoint.
    Active,
    /// Receive timeout: like DISABLED until reset.
    Fault,
}

/// The valve's command-side state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Valve {
    /// Device state.
    pub state: DeviceState,
    /// The last commanded current setpoint, A (used in ACTIVE only).
    pub current_setpoint_a: f64,
    /// The reset bit of the last command (for edge detection).
    pub reset_bit: bool,
    /// Plant time of the last applied command, s (wall clock).
    pub last_command_s: Option<f64>,
    /// SYNC index at the last applied command (SYNC clock).
    pub last_command_sync: Option<u64>,
}

impl Valve {
    pub(super) fn new() -> Self {
        Valve {
            state: DeviceState::Disabled,
            current_setpoint_a: 0.0,
            reset_bit: false,
            last_command_s: None,
            last_command_sync: None,
        }
    }

    /// What drives the plant in this state.
    pub fn inputs(&self) -> Inputs {
        match self.state {
            DeviceState::Active => Inputs::current(self.current_setpoint_a),
            DeviceState::Hold => Inputs::current(0.0),
            DeviceState::Disabled | DeviceState::Fault => Inputs::DISABLED,
        }
    }

    pub(super) fn enabled(&self) -> bool {
        matches!(self.state, DeviceState::Hold | DeviceState::Active)
    }

    /// The status word's device-state bits (0x6041 without the limit bit).
    pub fn status_bits(&self) -> u16 {
        match self.state {
            DeviceState::Disabled => StatusWord::READY,
            DeviceState::Hold => StatusWord::ENABLED | StatusWord::HOLD_BIT | StatusWord::READY,
            DeviceState::Active => {
                StatusWord::ENABLED
                    | StatusWord::HOLD_BIT
                    | StatusWord::ACTIVE_BIT
                    | StatusWord::READY
            }
            DeviceState::Fault => StatusWord::FAULT,
        }
    }
}

impl Node {
    /// Wall clock: the plant time at which the enabled valve trips.
    pub(super) fn wall_deadline_s(&self) -> Option<f64> {
        let valve = &self.state.valve;
        if !valve.enabled() {
            return None;
        }
        let timeout_s = self.state.command_timeout_s?;
        valve.last_command_s.map(|t| t + timeout_s)
    }

    pub(super) fn trip(&mut self, out: &mut Output) {
        let valve = &mut self.state.valve;
        let from = valve.state;
        valve.state = DeviceState::Fault;
        self.counters.timeouts += 1;
        tracing::warn!(
            time_s = self.state.plant.time_s(),
            timeout_s = self.state.command_timeout_s,
            from = ?from,
            "valve: no valve_command within the receive timeout: FAULT, spool to centre"
        );
        // Through the stack: error register 0x1001 (generic +
        // communication), history 0x1003; not sent while stopped.
        let emcy = self.state.valve_slave.raise(
            EmcyCode::FEEDBACK_TIMEOUT.0,
            ErrorRegister::COMMUNICATION,
            [0; 5],
        );
        out.push_some(emcy);
    }

    pub(super) fn on_command(&mut self, now: Duration, command: ValveCommand, out: &mut Output) {
        if !self.state.valve_slave.pdo_allowed()
            || !self.state.pdos[Pdo::Command as usize].enabled()
        {
            self.counters.pdo_ignored += 1;
            return;
        }
        if self.config.clock == Clock::Wall {
            // Zero-order hold: the old command up to the arrival.
            self.advance_to(self.wall_time_s(now), out);
        }
        self.counters.commands += 1;
        self.state.last_pdos.command = Some(command);
        if self.state.last_sync != Some(command.sync_counter) {
            self.counters.command_counter_mismatches += 1;
        }
        let word = command.control_word;
        let reset = word.contains(ControlWord::RESET_FAULT);
        let valve = &mut self.state.valve;
        let rising = reset && !valve.reset_bit;
        valve.reset_bit = reset;
        if valve.state == DeviceState::Fault {
            let cleared = rising || self.config.fault_reset == FaultReset::Auto;
            if !cleared {
                return;
            }
            tracing::info!("valve: fault reset");
            let emcy = self.state.valve_slave.reset_errors();
            out.push_some(emcy);
        }
        let valve = &mut self.state.valve;
        let previous = valve.state;
        valve.state = if !word.contains(ControlWord::ENABLE) {
            DeviceState::Disabled
        } else if word.contains(ControlWord::ACTIVE.0) {
            DeviceState::Active
        } else {
            DeviceState::Hold
        };
        valve.current_setpoint_a = command.current_setpoint_a;
        valve.last_command_s = Some(self.state.plant.time_s());
        valve.last_command_sync = Some(self.state.sync_index);
        if valve.state != previous {
            tracing::info!(from = ?previous, to = ?valve.state, "valve: device state");
        }
    }
}
