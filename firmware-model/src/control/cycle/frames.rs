//! What a cycle sends, in order: the valve command, then EMCY,
//! `controller_status` and the heartbeat as they fall due, and how a frame
//! that cannot be encoded is counted.

use super::Controller;
use crate::control::supervisor::{Decision, State};
use crate::protocol::{
    Emcy, EmcyCode, EmitError, ErrorRegister, Frame, Heartbeat, MessageRepr, NmtState, NodeRole,
};

impl Controller {
    /// valve_command, then EMCY, controller_status and heartbeat as due,
    /// packed from the front (a frame that failed to encode leaves no gap).
    pub(super) fn frames(
        &mut self,
        decision: &Decision,
        current_a: f64,
        dither_a: f64,
        frames: &mut [Option<Frame>; 4],
    ) {
        let mut next = 0;
        let mut push = |frame: Option<Frame>| {
            if let Some(f) = frame {
                frames[next] = Some(f);
                next += 1;
            }
        };
        push(self.emit_command(decision.control_word, current_a, dither_a));
        // The fault's own EMCY first; an announced one waits a cycle then.
        let emcy = decision.emcy.or_else(|| self.announced.take());
        if let Some(code) = emcy {
            let register = if code == EmcyCode::NO_ERROR {
                ErrorRegister(0)
            } else {
                ErrorRegister(ErrorRegister::GENERIC)
            };
            push(self.emit_or_count(&Emcy {
                node: NodeRole::Controller,
                error_code: code,
                error_register: register,
                vendor_data: [0; 5],
            }));
        }
        if due(
            self.tick,
            &mut self.next_status_tick,
            self.config.status_every_cycles,
        ) {
            push(self.emit_or_count(&self.status()));
        }
        if due(
            self.tick,
            &mut self.next_heartbeat_tick,
            self.config.heartbeat_every_cycles,
        ) {
            let state = match decision.state {
                State::Init => NmtState::PreOperational,
                State::Stopped => NmtState::Stopped,
                _ => NmtState::Operational,
            };
            // A heartbeat's fields hold only encodable values.
            let Ok(frame) = self.codec.emit_repr(&Heartbeat {
                node: NodeRole::Controller,
                state,
            });
            push(Some(frame));
        }
    }

    /// The frame of `message`, or `None` with the error counted in
    /// [`super::Counters::encode_errors`] and kept for [`Controller::last_encode_error`].
    pub(super) fn emit_or_count<M: MessageRepr<EmitError = EmitError>>(
        &mut self,
        message: &M,
    ) -> Option<Frame> {
        self.codec
            .emit_repr(message)
            .map_err(|e| self.count_encode_error(e))
            .ok()
    }

    pub(super) fn count_encode_error(&mut self, e: EmitError) {
        self.counters.encode_errors += 1;
        self.last_encode_error = Some(e);
    }
}

/// Whether a frame sent every `every` ticks is due at `tick`; moves `next`
/// to the next multiple of `every` after `tick`. With consecutive ticks
/// from 0 that is `tick % every == 0`; after skipped slots the frame goes
/// out at once rather than waiting for the next multiple.
pub(super) fn due(tick: u64, next: &mut u64, every: u32) -> bool {
    let every = u64::from(every.max(1));
    if tick < *next {
        return false;
    }
    *next = (tick / every + 1) * every;
    true
}
