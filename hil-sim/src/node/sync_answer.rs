//! The answer to a SYNC: the plant sampled at the SYNC's time, and the
//! valve's and the sensor's feedback frames with the SYNC's counter, each
//! value within its signal's DBC range; the LIMIT bit of the status word.
//! In FD mode the valve's two frames are one, `valve_feedback_fd`.

use std::time::Duration;

use firmware_model::plant::{Inputs, Outputs};
use firmware_model::protocol::layout;
use firmware_model::protocol::{
    ActuatorPosition, Message, StatusWord, SyncCounter, ValveFeedbackFd, ValvePressures,
    ValveStatus,
};

use super::{Clock, Node, Output, Pdo, SyncSample};

impl Node {
    pub(super) fn on_sync(&mut self, now: Duration, counter: SyncCounter, out: &mut Output) {
        self.state.sync_index += 1;
        match self.config.clock {
            Clock::Wall => self.advance_to(self.wall_time_s(now), out),
            Clock::Sync { period_s } => {
                self.advance_to(self.state.sync_index as f64 * period_s, out);
                let valve = &self.state.valve;
                if let (true, Some(last), Some(n)) = (
                    valve.enabled(),
                    valve.last_command_sync,
                    self.timeout_syncs(),
                ) {
                    if self.state.sync_index - last > n {
                        self.trip(out);
                    }
                }
            }
        }
        self.state.last_sync = Some(counter);
        let pdos = self.state.pdos;
        let valve_on = self.state.valve_slave.pdo_allowed();
        let sensor_on = self.state.sensor_slave.pdo_allowed();
        if !valve_on && !sensor_on {
            self.counters.pdo_ignored += 1;
            return;
        }
        self.counters.syncs += 1;
        let inputs = self.state.valve.inputs();
        // A zero step reads the sensors without advancing.
        let outputs = self.state.plant.step(0.0, &inputs);
        let m = outputs.measured;
        let status_word = self.status_word(&outputs, &inputs);
        use layout::{actuator_position as ap, valve_pressures as vp, valve_status as vs};
        let status = ValveStatus {
            status_word,
            spool_position_m: clamp(m.spool_m, &vs::SPOOL_POSITION),
            sync_counter: counter,
        };
        let pressures = ValvePressures {
            supply_pressure_pa: clamp(m.supply_pressure_pa, &vp::SUPPLY_PRESSURE),
            pressure_a_pa: clamp(m.pressure_a_pa, &vp::PRESSURE_A),
            pressure_b_pa: clamp(m.pressure_b_pa, &vp::PRESSURE_B),
        };
        let fd = self.config.fd;
        if valve_on && pdos[Pdo::ValveStatus as usize].enabled() {
            self.state.last_pdos.status = Some(status);
            if fd {
                // FD mode: the whole answer in one frame, as soon as the
                // status is due (the pressures' PDO state is not asked).
                self.state.last_pdos.pressures = Some(pressures);
                self.emit(
                    &Message::ValveFeedbackFd(ValveFeedbackFd { status, pressures }),
                    out,
                );
            } else {
                self.emit(&Message::ValveStatus(status), out);
            }
        }
        if sensor_on && pdos[Pdo::Position as usize].enabled() {
            let position = ActuatorPosition {
                position_m: clamp(m.piston_position_m, &ap::POSITION),
                sync_counter: counter,
            };
            self.state.last_pdos.position = Some(position);
            self.emit(&Message::ActuatorPosition(position), out);
        }
        if !fd && valve_on && pdos[Pdo::Pressures as usize].enabled() {
            self.state.last_pdos.pressures = Some(pressures);
            self.emit(&Message::ValvePressures(pressures), out);
        }
        out.sample = Some(SyncSample {
            time_s: outputs.time_s,
            sync_counter: counter,
            current_a: if inputs.enabled {
                inputs.current_a
            } else {
                0.0
            },
            enabled: inputs.enabled,
            state: self.state.valve.state,
            outputs,
        });
    }

    fn status_word(&self, outputs: &Outputs, inputs: &Inputs) -> StatusWord {
        let mut bits = self.state.valve.status_bits();
        let commanded_m = self
            .state
            .plant
            .pilot()
            .commanded_spool_m(inputs.current_a, inputs.enabled);
        let at_stopper = outputs.spool_m.abs() >= self.stroke_m * (1.0 - 1e-9);
        if at_stopper || commanded_m.abs() > self.stroke_m {
            bits |= StatusWord::LIMIT;
        }
        StatusWord(bits)
    }
}

/// `value` limited to the signal's DBC range (NaN stays NaN and is then
/// counted as an emit error).
fn clamp(value: f64, signal: &layout::SignalLayout) -> f64 {
    value.clamp(signal.min(), signal.max())
}
