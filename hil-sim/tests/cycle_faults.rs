//! Fault paths of the SYNC cycle, servod's controller against the real
//! nodes in a `Pair`: sensor loss, stale and foreign frames, a node's EMCY,
//! the reset, and the valve's own receive timeout when the controller
//! falls silent.

mod common_loop;

use common_loop::{closed_loop, schedule_for};
use firmware_model::control::config::ControlConfig;
use firmware_model::control::cycle::ReferenceSource;
use firmware_model::control::reference::Reference;
use firmware_model::control::supervisor::State;
use firmware_model::protocol::{
    ActuatorPosition, Codec, ControlWord, Emcy, EmcyCode, ErrorRegister, Frame, Message, NodeIds,
    NodeRole, SyncCounter,
};
use firmware_model::rig_file::RigFile;
use hil_sim::fault_config::{FaultConfig, SilentNodes};
use hil_sim::faults::FaultLayer;
use hil_sim::node::DeviceState;
use hil_sim::pair::{Event, Pair, Sender};

fn active_pair() -> Pair {
    let config = ControlConfig::DEFAULT;
    let schedule = schedule_for(&RigFile::FIG11, &config, &|_: f64, _: f64| (0.25, 0.24));
    let mut pair = closed_loop(
        &RigFile::FIG11,
        config,
        schedule,
        ReferenceSource::Program(Reference::HOLD),
    );
    for _ in 0..=config.ready_cycles + 1 {
        pair.run_cycle().unwrap();
    }
    assert_eq!(pair.controller().state(), State::Active);
    assert_eq!(pair.nodes.state().valve.state, DeviceState::Active);
    pair
}

fn decode(frame: Frame) -> Message {
    Codec::new(NodeIds::DEFAULT)
        .parse(frame.id(), frame.data())
        .unwrap()
}

/// The sensor node falls silent from now on (the fault layer's silence).
fn silence_sensor(pair: &mut Pair) {
    let faults = FaultConfig {
        silent_after_s: Some(pair.nodes.sim_time_s()),
        silent_nodes: SilentNodes::Sensor,
        ..FaultConfig::NONE
    };
    pair.faults = FaultLayer::new(faults, NodeIds::DEFAULT);
}

#[test]
fn sensor_loss_disables_the_valve_within_the_timeout_and_sends_emcy() {
    let mut pair = active_pair();
    silence_sensor(&mut pair);
    let timeout = ControlConfig::DEFAULT.feedback_timeout_cycles;
    let mut emcy = None;
    for cycle in 1..=timeout {
        let out = pair.run_cycle().unwrap().output;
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
    // The valve got the DISABLED command: the real node is disabled.
    pair.run_cycle().unwrap();
    assert_eq!(pair.nodes.state().valve.state, DeviceState::Disabled);
    // Stays in fault with feedback back, until the operator resets it.
    pair.faults = FaultLayer::new(FaultConfig::NONE, NodeIds::DEFAULT);
    for _ in 0..50 {
        assert_eq!(pair.run_cycle().unwrap().output.state, State::Fault);
    }
    pair.controller_mut().request_reset();
    assert_eq!(pair.run_cycle().unwrap().output.state, State::Init);
    assert_eq!(pair.run_cycle().unwrap().output.state, State::Ready);
}

#[test]
fn stale_repeated_and_foreign_frames_are_counted_and_change_nothing() {
    let mut pair = active_pair();
    let codec = Codec::new(NodeIds::DEFAULT);
    let stale = codec
        .emit(&Message::ActuatorPosition(ActuatorPosition {
            position_m: 0.5,
            sync_counter: SyncCounter::FIRST,
        }))
        .unwrap();
    let before = *pair.controller().counters();
    let nodes_before = *pair.nodes.counters();
    for _ in 0..20 {
        pair.inject(Frame::new(0x123, &[1, 2, 3]).unwrap()); // unknown id
        pair.inject(Frame::new(0x1A0, &[0; 3]).unwrap()); // actuator_position, wrong length
        pair.inject(stale); // old counter
        let out = pair.run_cycle().unwrap().output;
        assert_eq!(out.state, State::Active);
        assert!(
            out.record.position_m.abs() < 1e-3,
            "a stale 0.5 m position was used"
        );
    }
    let after = pair.controller().counters();
    assert!(after.unknown_id >= before.unknown_id + 20);
    assert!(after.wrong_length >= before.wrong_length + 20);
    assert!(
        after.stale + after.future + after.repeated
            >= before.stale + before.future + before.repeated + 20
    );
    // The nodes' receive filter kept them away from the nodes.
    assert_eq!(*pair.nodes.counters(), {
        let mut c = nodes_before;
        c.syncs += 20;
        c.commands += 20;
        c
    });
}

#[test]
fn a_node_emcy_is_a_fault() {
    let mut pair = active_pair();
    let codec = Codec::new(NodeIds::DEFAULT);
    let emcy = codec
        .emit(&Message::Emcy(Emcy {
            node: NodeRole::Valve,
            error_code: EmcyCode::GENERIC_ERROR,
            error_register: ErrorRegister(ErrorRegister::GENERIC),
            vendor_data: [0; 5],
        }))
        .unwrap();
    // Within the next cycle's receive window.
    while pair.step() != Event::CycleBegan {}
    pair.inject(emcy);
    let out = pair.run_cycle().unwrap().output;
    assert_eq!(out.state, State::Fault);
    assert_eq!(pair.controller().fault(), EmcyCode::NODE_EMCY_RECEIVED);
}

#[test]
fn a_silent_controller_trips_the_valve_to_its_safe_state() {
    // servod's process stops: the valve's own receive timeout (20 ms) takes
    // it to FAULT with the spool at centre, and it sends EMCY 0x8130.
    let mut pair = active_pair();
    let stopped_at = pair.now;
    pair.controller = None;
    let timeout = std::time::Duration::from_millis(20);
    pair.drive_for(timeout + std::time::Duration::from_millis(30));
    assert_eq!(pair.nodes.state().valve.state, DeviceState::Fault);
    let trips: Vec<_> = pair
        .messages_from(Sender::Nodes)
        .into_iter()
        .filter_map(|(at, m)| match m {
            Message::Emcy(e) if e.error_code == EmcyCode::FEEDBACK_TIMEOUT => Some(at),
            _ => None,
        })
        .collect();
    assert_eq!(trips.len(), 1, "{trips:?}");
    // 20 ms after the last command reached the valve, which was on the
    // wire when the controller stopped (a frame takes 0.14 ms at most).
    assert!(
        trips[0] >= stopped_at + timeout,
        "{:?}",
        trips[0] - stopped_at
    );
    assert!(
        trips[0] <= stopped_at + timeout + std::time::Duration::from_micros(300),
        "{:?}",
        trips[0] - stopped_at
    );
}
