//! The corruption fault: a malformed stand-in for a feedback frame.

use firmware_model::protocol::layout::{self, MessageKind};
use firmware_model::protocol::{Frame, FD_LENGTHS, MAX_DATA_LEN};

use super::FaultLayer;

impl FaultLayer {
    /// A malformed stand-in for `frame`: one byte short or one too many,
    /// or (for the frames that have a value the codec rejects) a sync
    /// counter of 0, a reserved status bit or a position beyond ±10 m.
    pub(super) fn corrupt(&mut self, frame: Frame, kind: MessageKind) -> Frame {
        let pick = self.draws.next_u64();
        let mut data = [0u8; MAX_DATA_LEN];
        data[..frame.data().len()].copy_from_slice(frame.data());
        let len = frame.data().len();
        let wrong_length = |pick: u64| -> Frame {
            let new_len = if len > 8 {
                // An FD frame: the FD length below or above its own.
                let i = FD_LENGTHS.iter().position(|&l| usize::from(l) == len);
                match (i, pick & 2 == 0) {
                    (Some(0), _) => 8,
                    (Some(i), true) => usize::from(FD_LENGTHS[i - 1]),
                    (Some(i), false) if i + 1 < FD_LENGTHS.len() => usize::from(FD_LENGTHS[i + 1]),
                    _ => 8,
                }
            } else if pick & 2 == 0 || len >= 8 {
                len.saturating_sub(1)
            } else {
                len + 1
            };
            // id ≤ 0x7FF and new_len a frame length, so the frame exists.
            Frame::new(frame.id(), &data[..new_len]).unwrap_or(frame)
        };
        if pick & 1 == 0 || kind == MessageKind::ValvePressures {
            return wrong_length(pick);
        }
        match (kind, pick & 4 == 0) {
            (MessageKind::ValveStatus, true) => {
                layout::valve_status::SYNC_COUNTER.insert_raw(0, &mut data)
            }
            (MessageKind::ValveStatus, false) => {
                let word = layout::valve_status::STATUS_WORD.extract_raw(&data);
                layout::valve_status::STATUS_WORD.insert_raw(word | 0x8000, &mut data)
            }
            (MessageKind::ValveFeedbackFd, true) => {
                layout::valve_feedback_fd::SYNC_COUNTER.insert_raw(0, &mut data)
            }
            (MessageKind::ValveFeedbackFd, false) => {
                let word = layout::valve_feedback_fd::STATUS_WORD.extract_raw(&data);
                layout::valve_feedback_fd::STATUS_WORD.insert_raw(word | 0x8000, &mut data)
            }
            (MessageKind::ActuatorPosition, true) => {
                layout::actuator_position::SYNC_COUNTER.insert_raw(0, &mut data)
            }
            _ => layout::actuator_position::POSITION.insert_raw(i64::from(i32::MAX), &mut data),
        }
        Frame::new(frame.id(), &data[..len]).unwrap_or(frame)
    }
}
