//! A deterministic closed loop in one process: the controller of
//! `control::cycle` against the plant of `plant`, exchanging real encoded
//! frames each cycle as servod and hil-sim do on the bus. The valve applies
//! each command `apply_delay_fraction` of a period after the SYNC.

#![allow(dead_code)]

use firmware_model::control::config::ControlConfig;
use firmware_model::control::cycle::{Controller, CycleOutput, ReferenceSource};
use firmware_model::control::schedule::{self, Schedule};
use firmware_model::plant::{Inputs, Plant};
use firmware_model::protocol::{
    ActuatorPosition, Codec, ControlWord, Message, NodeIds, StatusWord, SyncCounter,
    ValvePressures, ValveStatus,
};
use firmware_model::rig_file::RigFile;

pub struct Loop {
    pub controller: Controller,
    pub plant: Plant,
    pub codec: Codec,
    pub period_s: f64,
    pub apply_delay_fraction: f64,
    inputs: Inputs,
    pub sensor_silent: bool,
    /// Extra frames (id, data) delivered after the feedback, once.
    pub inject_before_end: Vec<(u16, Vec<u8>)>,
}

pub fn schedule_for(
    rig: &RigFile,
    config: &ControlConfig,
    coefficients: &impl schedule::AlphaBeta,
) -> Schedule {
    schedule::compute(&rig.hydraulics, &rig.pilot, config, None, coefficients)
}

impl Loop {
    pub fn new(
        rig: RigFile,
        config: ControlConfig,
        schedule: Schedule,
        source: ReferenceSource,
    ) -> Loop {
        let nodes = NodeIds::DEFAULT;
        Loop {
            controller: Controller::new(nodes, config, schedule, source),
            plant: Plant::try_from(&rig).expect("valid rig"),
            codec: Codec::new(nodes),
            period_s: config.period_s(),
            apply_delay_fraction: 0.5,
            inputs: Inputs::DISABLED,
            sensor_silent: false,
            inject_before_end: Vec::new(),
        }
    }

    /// One cycle; returns the controller's output and the plant's true state
    /// at the SYNC.
    pub fn cycle(&mut self) -> (CycleOutput, firmware_model::plant::Outputs) {
        let sync = self
            .controller
            .begin_cycle(self.controller.counters().cycles);
        let counter = match self.codec.parse(sync.id(), sync.data()) {
            Ok(Message::Sync(s)) => s.counter,
            other => panic!("not a sync: {other:?}"),
        };
        let now = self.plant.step(1e-12, &self.inputs);
        self.answer(counter, &now);
        for (id, data) in self.inject_before_end.drain(..) {
            self.controller.on_frame(id, &data);
        }
        let out = self.controller.end_cycle(false, None);
        // The old command holds until the new one arrives.
        self.plant
            .step(self.apply_delay_fraction * self.period_s, &self.inputs);
        if let Some(cmd) = out.frames[0] {
            if let Ok(Message::ValveCommand(c)) = self.codec.parse(cmd.id(), cmd.data()) {
                self.inputs = Inputs {
                    current_a: c.current_setpoint_a,
                    enabled: c.control_word.contains(ControlWord::ENABLE),
                    spool_override_m: None,
                };
            }
        }
        self.plant.step(
            (1.0 - self.apply_delay_fraction) * self.period_s - 1e-12,
            &self.inputs,
        );
        (out, now)
    }

    fn answer(&mut self, counter: SyncCounter, now: &firmware_model::plant::Outputs) {
        let m = now.measured;
        let mut frames = vec![
            Message::ValveStatus(ValveStatus {
                status_word: StatusWord(StatusWord::ENABLED | StatusWord::READY),
                spool_position_m: m.spool_m,
                sync_counter: counter,
            }),
            Message::ValvePressures(ValvePressures {
                supply_pressure_pa: m.supply_pressure_pa.clamp(0.0, 65.0e6),
                pressure_a_pa: m.pressure_a_pa.clamp(0.0, 65.0e6),
                pressure_b_pa: m.pressure_b_pa.clamp(0.0, 65.0e6),
            }),
        ];
        if !self.sensor_silent {
            frames.push(Message::ActuatorPosition(ActuatorPosition {
                position_m: m.piston_position_m,
                sync_counter: counter,
            }));
        }
        for msg in frames {
            let f = self.codec.emit(&msg).expect("encodable feedback");
            self.controller.on_frame(f.id(), f.data());
        }
    }
}
