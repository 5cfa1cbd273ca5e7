//! Fault paths of the SYNC cycle, in-process with real encoded frames:
//! sensor loss, stale and foreign frames, a node's EMCY, the reset.

mod common_loop;

use common_loop::{schedule_for, Loop};
use firmware_model::control::config::ControlConfig;
use firmware_model::control::cycle::ReferenceSource;
use firmware_model::control::reference::Reference;
use firmware_model::control::supervisor::State;
use firmware_model::protocol::{
    ActuatorPosition, Codec, ControlWord, Emcy, EmcyCode, ErrorRegister, Message, NodeIds,
    NodeRole, SyncCounter,
};
use firmware_model::rig_file::RigFile;

fn active_loop() -> Loop {
    let config = ControlConfig::DEFAULT;
    let schedule = schedule_for(&RigFile::FIG11, &config, &|_: f64, _: f64| (0.25, 0.24));
    let mut lp = Loop::new(
        RigFile::FIG11,
        config,
        schedule,
        ReferenceSource::Program(Reference::HOLD),
    );
    for _ in 0..=config.ready_cycles + 1 {
        lp.cycle();
    }
    assert_eq!(lp.controller.state(), State::Active);
    lp
}

fn decode(frame: firmware_model::protocol::Frame) -> Message {
    Codec::new(NodeIds::DEFAULT)
        .parse(frame.id(), frame.data())
        .unwrap()
}

#[test]
fn sensor_loss_disables_the_valve_within_the_timeout_and_sends_emcy() {
    let mut lp = active_loop();
    lp.sensor_silent = true;
    let timeout = ControlConfig::DEFAULT.feedback_timeout_cycles;
    let mut emcy = None;
    for cycle in 1..=timeout {
        let (out, _) = lp.cycle();
        let Message::ValveCommand(cmd) = decode(out.frames[0].unwrap()) else {
            panic!()
        };
        if cycle < timeout {
            assert_eq!(out.state, State::Active);
        } else {
            assert_eq!(out.state, State::Fault);
            assert_eq!(cmd.control_word, ControlWord::DISABLED);
            assert_eq!(cmd.current_setpoint_a, 0.0);
            emcy = out.frames[1..]
                .iter()
                .flatten()
                .map(|f| decode(*f))
                .find_map(|m| match m {
                    Message::Emcy(e) => Some(e),
                    _ => None,
                });
        }
    }
    let e = emcy.expect("an EMCY in the faulting cycle");
    assert_eq!(
        (e.node, e.error_code),
        (NodeRole::Controller, EmcyCode::FEEDBACK_TIMEOUT)
    );
    // Stays in fault with feedback back, until the operator resets it.
    lp.sensor_silent = false;
    for _ in 0..50 {
        assert_eq!(lp.cycle().0.state, State::Fault);
    }
    lp.controller.request_reset();
    let (out, _) = lp.cycle();
    assert_eq!(out.state, State::Init);
    assert_eq!(lp.cycle().0.state, State::Ready);
}

#[test]
fn stale_repeated_and_foreign_frames_are_counted_and_change_nothing() {
    let mut lp = active_loop();
    let codec = Codec::new(NodeIds::DEFAULT);
    let stale = codec
        .emit(&Message::ActuatorPosition(ActuatorPosition {
            position_m: 0.5,
            sync_counter: SyncCounter::FIRST,
        }))
        .unwrap();
    let before = *lp.controller.counters();
    for _ in 0..20 {
        lp.controller.on_frame(0x123, &[1, 2, 3]); // unknown id
        lp.controller.on_frame(0x1A0, &[0; 3]); // actuator_position, wrong length
        lp.controller.on_frame(stale.id(), stale.data()); // old counter
        let (out, _) = lp.cycle();
        assert_eq!(out.state, State::Active);
        assert!(
            out.record.position_m.abs() < 1e-3,
            "a stale 0.5 m position was used"
        );
    }
    let after = lp.controller.counters();
    assert!(after.unknown_id >= before.unknown_id + 20);
    assert!(after.wrong_length >= before.wrong_length + 20);
    assert!(
        after.stale + after.future + after.repeated
            >= before.stale + before.future + before.repeated + 20
    );
}

#[test]
fn a_node_emcy_is_a_fault() {
    let mut lp = active_loop();
    let codec = Codec::new(NodeIds::DEFAULT);
    let emcy = codec
        .emit(&Message::Emcy(Emcy {
            node: NodeRole::Valve,
            error_code: EmcyCode::GENERIC_ERROR,
            error_register: ErrorRegister(ErrorRegister::GENERIC),
            vendor_data: [0; 5],
        }))
        .unwrap();
    lp.inject_before_end.push((emcy.id(), emcy.data().to_vec()));
    let (out, _) = lp.cycle();
    assert_eq!(out.state, State::Fault);
    assert_eq!(lp.controller.fault(), EmcyCode::NODE_EMCY_RECEIVED);
}
