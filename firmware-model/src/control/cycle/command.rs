//! The valve command of a cycle: `valve_command`, or `valve_command_fd` on
//! a bus in CAN FD mode, and what replaces one that cannot be encoded.

use super::Controller;
use crate::protocol::layout::valve_command_fd::DITHER_CURRENT;
use crate::protocol::message::saturate;
use crate::protocol::{ControlWord, Frame, ValveCommand, ValveCommandFd};

impl Controller {
    /// The valve command. One that cannot be encoded (a non-finite current:
    /// the law's clamps keep finite inputs in range) is counted in
    /// [`Counters::encode_errors`] and replaced by the disabled command with
    /// zero current, so the valve goes safe at once rather than at its
    /// receive timeout.
    pub(super) fn emit_command(
        &mut self,
        control_word: ControlWord,
        current_a: f64,
        dither_a: f64,
    ) -> Option<Frame> {
        let command = ValveCommand {
            control_word,
            current_setpoint_a: current_a,
            sync_counter: self.counter,
        };
        if self.fd {
            return self.emit_command_fd(command, dither_a);
        }
        match self.codec.emit_repr(&command) {
            Ok(frame) => Some(frame),
            Err(e) => {
                self.count_encode_error(e);
                self.emit_or_count(&ValveCommand {
                    control_word: ControlWord::DISABLED,
                    current_setpoint_a: 0.0,
                    ..command
                })
            }
        }
    }

    /// [`Controller::emit_command`] in FD mode: `valve_command_fd`, with the
    /// same replacement on an encode failure (the disabled command, zero
    /// current, no dither).
    fn emit_command_fd(&mut self, command: ValveCommand, dither_a: f64) -> Option<Frame> {
        let half_period = if self.config.dither.is_on() && dither_a != 0.0 {
            u16::try_from(self.config.dither_half_period_cycles()).unwrap_or(u16::MAX)
        } else {
            0
        };
        let fd = ValveCommandFd {
            command,
            dither_current_a: saturate(&DITHER_CURRENT, dither_a),
            dither_half_period_cycles: half_period,
        };
        match self.codec.emit_repr(&fd) {
            Ok(frame) => Some(frame),
            Err(e) => {
                self.count_encode_error(e);
                self.emit_or_count(&ValveCommandFd {
                    command: ValveCommand {
                        control_word: ControlWord::DISABLED,
                        current_setpoint_a: 0.0,
                        ..command
                    },
                    dither_current_a: 0.0,
                    dither_half_period_cycles: 0,
                })
            }
        }
    }
}
