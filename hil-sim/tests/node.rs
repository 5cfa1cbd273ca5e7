//! The sans-IO nodes in process, deterministic: SYNC answers with the
//! counter, bad frames change nothing, the control word, the receive
//! timeout, heartbeats, node ids, the zero-order hold.

use std::time::Duration;

use firmware_model::plant::SensorConfig;
use firmware_model::protocol::{
    Codec, ControlWord, EmcyCode, Frame, Heartbeat, Message, NmtState, NodeIds, NodeRole,
    StatusWord, SyncCounter, SyncObject, ValveCommand,
};
use firmware_model::rig_file::RigFile;
use hil_sim::fault_config::FaultConfig;
use hil_sim::faults::WireFrame;
use hil_sim::node::{Clock, Counters, DeviceState, FaultReset, Node, NodeConfig};
use hil_sim::pair::{Pair, Sender};

const MS: Duration = Duration::from_millis(1);

fn ideal() -> RigFile {
    let mut f = RigFile::FIG11;
    f.sensors = SensorConfig::IDEAL;
    f
}

fn sync_config() -> NodeConfig {
    NodeConfig {
        clock: Clock::Sync { period_s: 1e-3 },
        ..NodeConfig::default()
    }
}

fn rated() -> f64 {
    RigFile::FIG11.pilot.rated_current_a
}

/// The frames sent since index `from`, as (id, data).
fn frames_since(h: &Pair, from: usize) -> Vec<Frame> {
    h.received()[from..]
        .iter()
        .filter_map(|r| match r.frame {
            WireFrame::Data(f) => Some(f),
            WireFrame::Error(_) => None,
        })
        .collect()
}

#[test]
fn boot_up_then_heartbeats_every_100_ms() {
    let mut h = Pair::open_loop_rig(NodeConfig::default(), &ideal(), FaultConfig::NONE).unwrap();
    let boot: Vec<_> = h.messages_from(Sender::Nodes);
    assert_eq!(
        boot,
        vec![
            (
                Duration::ZERO,
                Message::Heartbeat(Heartbeat {
                    node: NodeRole::Valve,
                    state: NmtState::BootUp
                })
            ),
            (
                Duration::ZERO,
                Message::Heartbeat(Heartbeat {
                    node: NodeRole::Sensor,
                    state: NmtState::BootUp
                })
            ),
        ]
    );
    assert_eq!(
        h.received()[0].frame,
        WireFrame::Data(Frame::new(0x710, &[0]).unwrap())
    );
    assert_eq!(
        h.received()[1].frame,
        WireFrame::Data(Frame::new(0x720, &[0]).unwrap())
    );
    // One second, with SYNCs and commands at 1 kHz meanwhile.
    for _ in 0..1000 {
        h.open_loop_cycle(Some((ControlWord::ACTIVE, 0.0)), MS);
    }
    let beats: Vec<(Duration, NodeRole)> = h
        .messages_from(Sender::Nodes)
        .into_iter()
        .filter_map(|(at, m)| match m {
            Message::Heartbeat(Heartbeat {
                node,
                state: NmtState::Operational,
            }) => Some((at, node)),
            _ => None,
        })
        .collect();
    assert_eq!(beats.len(), 20, "{beats:?}");
    for (k, pair) in beats.chunks(2).enumerate() {
        let due = Duration::from_millis(100 * (k as u64 + 1));
        assert_eq!(pair[0], (due, NodeRole::Valve));
        assert_eq!(pair[1], (due, NodeRole::Sensor));
    }
    let next = Some(Duration::from_millis(1100));
    assert_eq!(h.nodes.state().valve_slave.poll_timeout(), next);
    assert_eq!(h.nodes.state().sensor_slave.poll_timeout(), next);
}

#[test]
fn every_sync_is_answered_with_its_counter() {
    for config in [NodeConfig::default(), sync_config()] {
        let mut h = Pair::open_loop_rig(config, &ideal(), FaultConfig::NONE).unwrap();
        let codec = h.codec;
        // 300 cycles: across the counter's wrap from 240 to 1.
        for k in 0..300 {
            let before = h.received().len();
            let counter = h.inject_sync();
            let frames = frames_since(&h, before);
            let answers: Vec<_> = frames
                .iter()
                .map(|f| codec.parse(f.id(), f.data()).unwrap())
                .filter(|m| !matches!(m, Message::Heartbeat(_)))
                .collect();
            assert_eq!(answers.len(), 3, "cycle {k}: {answers:?}");
            match (&answers[0], &answers[1], &answers[2]) {
                (
                    Message::ValveStatus(s),
                    Message::ActuatorPosition(p),
                    Message::ValvePressures(_),
                ) => {
                    assert_eq!(s.sync_counter, counter);
                    assert_eq!(p.sync_counter, counter);
                }
                other => panic!("cycle {k}: {other:?}"),
            }
            h.inject_command(counter, ControlWord::ACTIVE, 0.5 * rated());
            h.drive_for(MS);
        }
        assert_eq!(h.nodes.counters().syncs, 300);
        assert_eq!(h.nodes.counters().commands, 300);
        assert_eq!(h.nodes.counters().command_counter_mismatches, 0);
        assert_eq!(h.samples.len(), 300);
        assert_eq!(h.samples[240].sync_counter, SyncCounter::FIRST);
    }
}

#[test]
fn sync_clock_advances_one_period_per_sync() {
    let mut h = Pair::open_loop_rig(sync_config(), &ideal(), FaultConfig::NONE).unwrap();
    for k in 1..=50u32 {
        // Wall time between SYNCs does not matter with the SYNC clock.
        h.open_loop_cycle(Some((ControlWord::ACTIVE, rated())), MS * (k % 7));
        assert!((h.nodes.sim_time_s() - f64::from(k) * 1e-3).abs() < 1e-12);
    }
    // Deterministic: the same inputs give the same frames, bit for bit.
    let run = || {
        let mut file = RigFile::FIG11; // with sensor noise
        file.sensors.seed = 42;
        let mut h = Pair::open_loop_rig(sync_config(), &file, FaultConfig::NONE).unwrap();
        for k in 0..200u32 {
            let i = if (k / 20).is_multiple_of(2) {
                2.0
            } else {
                -2.0
            } * rated();
            h.open_loop_cycle(Some((ControlWord::ACTIVE, i)), MS);
        }
        h.received()
    };
    assert_eq!(run(), run());
}

/// A warm node: ACTIVE, piston moving, heartbeats going.
fn warm(config: NodeConfig) -> Pair {
    let mut h = Pair::open_loop_rig(config, &RigFile::FIG11, FaultConfig::NONE).unwrap();
    for _ in 0..37 {
        h.open_loop_cycle(Some((ControlWord::ACTIVE, 0.7 * rated())), MS);
    }
    h
}

#[test]
fn bad_frames_change_nothing() {
    for config in [NodeConfig::default(), sync_config()] {
        let mut h = warm(config);
        let codec = h.codec;
        let sync = codec
            .emit(&Message::Sync(SyncObject {
                counter: SyncCounter::FIRST,
            }))
            .unwrap();
        let command = codec
            .emit(&Message::ValveCommand(ValveCommand {
                control_word: ControlWord::DISABLED,
                current_setpoint_a: 0.0,
                sync_counter: SyncCounter::FIRST,
            }))
            .unwrap();
        let bad: Vec<(Frame, &str)> = vec![
            (Frame::new(0x080, &[]).unwrap(), "wrong_length"),
            (Frame::new(0x080, &[1, 0]).unwrap(), "wrong_length"),
            (
                Frame::new(0x210, &command.data()[..6]).unwrap(),
                "wrong_length",
            ),
            (
                Frame::new(0x210, &[0, 0, 0, 0, 0, 0, 1, 0]).unwrap(),
                "wrong_length",
            ),
            (Frame::new(0x123, sync.data()).unwrap(), "unknown_id"),
            (Frame::new(0x211, command.data()).unwrap(), "unknown_id"),
            (Frame::new(0x7FF, &[0; 8]).unwrap(), "unknown_id"),
            // Counter 0, and a reserved control-word bit.
            (Frame::new(0x080, &[0]).unwrap(), "malformed"),
            (
                Frame::new(0x210, &[0x10, 0, 0, 0, 0, 0, 1]).unwrap(),
                "malformed",
            ),
        ];
        // Remote and extended frames (socketcan's frame types).
        use socketcan::{CanFrame, EmbeddedFrame, ExtendedId, StandardId};
        let remote = CanFrame::new_remote(StandardId::new(0x080).unwrap(), 1).unwrap();
        let extended = CanFrame::new(ExtendedId::new(0x080).unwrap(), &[1]).unwrap();
        // Valid frames of the protocol that the nodes do not consume.
        let heartbeat = codec
            .emit(&Message::Heartbeat(Heartbeat {
                node: NodeRole::Controller,
                state: NmtState::Operational,
            }))
            .unwrap();
        let state = h.nodes.state().clone();
        let sent = h.received().len();
        let mut now = h.now;
        let check = |h: &mut Pair, out: hil_sim::node::Output, before: Counters, label, what| {
            assert!(out.is_empty() && out.sample.is_none(), "{what}: answered");
            assert_eq!(
                *h.nodes.counters(),
                counted(before, label),
                "{what} must be counted as {label}, and nothing else"
            );
            assert_eq!(*h.nodes.state(), state, "{what} changed the state");
        };
        for (frame, label) in &bad {
            // Also later in wall time: nothing may advance on a bad frame.
            now += MS;
            let before = *h.nodes.counters();
            let out = h.nodes.on_frame(now, frame);
            check(&mut h, out, before, label, format!("{frame:?}"));
        }
        for (frame, label) in [(remote, "malformed"), (extended, "malformed")] {
            let before = *h.nodes.counters();
            let out = h.nodes.on_frame(now, &frame);
            check(&mut h, out, before, label, format!("{frame:?}"));
        }
        let before = *h.nodes.counters();
        let out = h.nodes.on_frame(now, &heartbeat);
        check(&mut h, out, before, "ignored", "a heartbeat".to_string());
        // On the bus (through the nodes' receive filter, as on SocketCAN)
        // the same frames change nothing either, and nothing is answered.
        for (frame, _) in &bad {
            h.inject(*frame);
        }
        h.inject(heartbeat);
        assert_eq!(*h.nodes.state(), state, "state changed by a bad frame");
        assert_eq!(h.received().len(), sent);
    }
}

/// `before` with the counter named `label` one higher.
fn counted(before: Counters, label: &str) -> Counters {
    let mut c = before;
    let field = match label {
        "wrong_length" => &mut c.wrong_length,
        "unknown_id" => &mut c.unknown_id,
        "malformed" => &mut c.malformed,
        "ignored" => &mut c.ignored,
        other => panic!("no counter {other}"),
    };
    *field += 1;
    c
}

#[test]
fn disabled_control_word_returns_the_spool_to_centre() {
    let mut h = Pair::open_loop_rig(sync_config(), &ideal(), FaultConfig::NONE).unwrap();
    let stroke = RigFile::FIG11.hydraulics.spool_stroke_m;
    for _ in 0..5 {
        h.open_loop_cycle(Some((ControlWord::ACTIVE, 2.0 * rated())), MS);
    }
    let s = h.samples.last().unwrap();
    assert_eq!(s.outputs.spool_m, stroke, "at the stopper");
    assert_eq!(s.state, DeviceState::Active);
    let status = |h: &Pair| -> StatusWord {
        h.messages_from(Sender::Nodes)
            .iter()
            .rev()
            .find_map(|(_, m)| match m {
                Message::ValveStatus(s) => Some(s.status_word),
                _ => None,
            })
            .unwrap()
    };
    assert_eq!(
        status(&h).0,
        StatusWord::ENABLED
            | StatusWord::HOLD_BIT
            | StatusWord::ACTIVE_BIT
            | StatusWord::READY
            | StatusWord::LIMIT
    );
    // DISABLED, with a current setpoint that must be ignored (it acts from
    // the SYNC before the first sample below).
    for _ in 0..4 {
        h.open_loop_cycle(Some((ControlWord::DISABLED, 2.0 * rated())), MS);
    }
    // First-order return after the slew: 0.3 mm e^(-2.75 ms / 0.25 ms).
    assert!(h.samples.len() == 9);
    let s = h.samples.last().unwrap();
    assert!(s.outputs.spool_m.abs() < 1e-8, "back at centre: {s:?}");
    assert!(!s.enabled);
    assert_eq!(s.current_a, 0.0);
    assert_eq!(status(&h).0, StatusWord::READY);
    // HOLD: enabled, zero current, the spool stays centred.
    for _ in 0..3 {
        h.open_loop_cycle(Some((ControlWord::HOLD, 2.0 * rated())), MS);
    }
    let s = h.samples.last().unwrap();
    assert!(s.outputs.spool_m.abs() < 1e-12 && s.enabled, "{s:?}");
    assert_eq!(s.state, DeviceState::Hold);
    assert_eq!(
        status(&h).0,
        StatusWord::ENABLED | StatusWord::HOLD_BIT | StatusWord::READY
    );
}

fn emcys(h: &Pair) -> Vec<(Duration, EmcyCode)> {
    h.messages_from(Sender::Nodes)
        .into_iter()
        .filter_map(|(at, m)| match m {
            Message::Emcy(e) => {
                assert_eq!(e.node, NodeRole::Valve);
                Some((at, e.error_code))
            }
            _ => None,
        })
        .collect()
}

#[test]
fn receive_timeout_trips_to_fail_safe_with_the_sync_clock() {
    let mut h = Pair::open_loop_rig(sync_config(), &ideal(), FaultConfig::NONE).unwrap();
    assert_eq!(h.nodes.timeout_syncs(), Some(20));
    for _ in 0..10 {
        h.open_loop_cycle(Some((ControlWord::ACTIVE, 2.0 * rated())), MS);
    }
    // The commands stop; the SYNCs go on.
    for k in 1..=20 {
        h.open_loop_cycle(None, MS);
        assert_eq!(
            h.samples.last().unwrap().state,
            DeviceState::Active,
            "after {k} missed"
        );
    }
    assert!(emcys(&h).is_empty());
    h.open_loop_cycle(None, MS);
    let s = *h.samples.last().unwrap();
    assert_eq!(
        s.state,
        DeviceState::Fault,
        "the 21st SYNC without a command"
    );
    assert_eq!(emcys(&h), vec![(h.now - MS, EmcyCode::FEEDBACK_TIMEOUT)]);
    assert_eq!(h.nodes.counters().timeouts, 1);
    // Fail-safe: spool back to centre (slew, then the pilot's lag) and the
    // piston stops.
    for _ in 0..5 {
        h.open_loop_cycle(None, MS);
    }
    let s = *h.samples.last().unwrap();
    assert!(s.outputs.spool_m.abs() < 1e-9, "{s:?}");
    assert!(s.outputs.piston_velocity_m_s.abs() < 1e-6, "{s:?}");
    let faulted = |h: &Pair| {
        h.messages_from(Sender::Nodes)
            .iter()
            .rev()
            .find_map(|(_, m)| match m {
                Message::ValveStatus(s) => Some(s.status_word.0 == StatusWord::FAULT),
                _ => None,
            })
    };
    assert_eq!(faulted(&h), Some(true));
    // Latched: commands without a rising edge of R change nothing.
    for _ in 0..5 {
        h.open_loop_cycle(Some((ControlWord::ACTIVE, 2.0 * rated())), MS);
    }
    assert_eq!(h.samples.last().unwrap().state, DeviceState::Fault);
    assert!(h.samples.last().unwrap().outputs.spool_m.abs() < 1e-9);
    // Reset: EMCY 0, and the word's state is taken.
    h.open_loop_cycle(
        Some((ControlWord::ACTIVE.with_reset_fault(), 2.0 * rated())),
        MS,
    );
    assert_eq!(emcys(&h).last().map(|e| e.1), Some(EmcyCode::NO_ERROR));
    h.open_loop_cycle(Some((ControlWord::ACTIVE, 2.0 * rated())), MS);
    assert_eq!(h.samples.last().unwrap().state, DeviceState::Active);
    assert_eq!(faulted(&h), Some(false));
}

#[test]
fn receive_timeout_trips_on_wall_time_without_any_sync() {
    let config = NodeConfig {
        fault_reset: FaultReset::Auto,
        ..NodeConfig::default()
    };
    let mut h = Pair::open_loop_rig(config, &ideal(), FaultConfig::NONE).unwrap();
    for _ in 0..10 {
        h.open_loop_cycle(Some((ControlWord::ACTIVE, 2.0 * rated())), MS);
    }
    let last_command = h.now - MS;
    // Everything stops: only the timer can trip it.
    h.drive_for(Duration::from_millis(50));
    let trips = emcys(&h);
    assert_eq!(trips.len(), 1, "{trips:?}");
    assert_eq!(trips[0].1, EmcyCode::FEEDBACK_TIMEOUT);
    let expected = last_command + Duration::from_millis(20);
    let lag = trips[0].0.abs_diff(expected);
    assert!(
        lag < Duration::from_micros(2),
        "tripped at {:?}",
        trips[0].0
    );
    assert_eq!(h.nodes.state().valve.state, DeviceState::Fault);
    // The plant was stepped to the deadline and then with the valve off.
    assert!((h.nodes.sim_time_s() - trips[0].0.as_secs_f64()).abs() < 1e-9);
    // Auto reset: the next command clears it.
    h.open_loop_cycle(Some((ControlWord::ACTIVE, 2.0 * rated())), MS);
    assert_eq!(h.nodes.state().valve.state, DeviceState::Active);
    assert_eq!(emcys(&h).last().map(|e| e.1), Some(EmcyCode::NO_ERROR));
}

#[test]
fn a_disabled_valve_does_not_time_out() {
    let mut h = Pair::open_loop_rig(sync_config(), &ideal(), FaultConfig::NONE).unwrap();
    for _ in 0..5 {
        h.open_loop_cycle(Some((ControlWord::DISABLED, 0.0)), MS);
    }
    for _ in 0..100 {
        h.open_loop_cycle(None, MS);
    }
    assert!(emcys(&h).is_empty());
    assert_eq!(h.nodes.state().valve.state, DeviceState::Disabled);
}

#[test]
fn wall_clock_applies_each_command_when_it_arrives() {
    // Zero-order hold: a command 0.3 ms after the SYNC acts from then on.
    let mut a = Pair::open_loop_rig(NodeConfig::default(), &ideal(), FaultConfig::NONE).unwrap();
    let c = a.inject_sync();
    a.drive_for(Duration::from_micros(300));
    a.inject_command(c, ControlWord::ACTIVE, 2.0 * rated());
    a.drive_for(Duration::from_micros(700));
    a.inject_sync();
    let s = *a.samples.last().unwrap();
    assert!((s.time_s - 1e-3).abs() < 1e-12);
    // Slewing at 1.2 m/s from 0.3 ms: 0.6 mm at 0.8 ms, i.e. at the stop by
    // 1 ms; at 0.5 ms it would be 0.24 mm if applied at the SYNC.
    let stroke = RigFile::FIG11.hydraulics.spool_stroke_m;
    assert_eq!(s.outputs.spool_m, stroke);
    let mut b = Pair::open_loop_rig(NodeConfig::default(), &ideal(), FaultConfig::NONE).unwrap();
    let c = b.inject_sync();
    b.drive_for(Duration::from_micros(300));
    b.inject_command(c, ControlWord::ACTIVE, 2.0 * rated());
    b.drive_for(Duration::from_micros(200));
    b.inject_sync();
    let s = *b.samples.last().unwrap();
    assert!((s.outputs.spool_m - 1.2 * 0.2e-3).abs() < 1e-12, "{s:?}");
}

#[test]
fn configured_node_ids_move_the_frames() {
    let nodes = NodeIds::new(0x05, 0x11, 0x22).unwrap();
    let config = NodeConfig {
        nodes,
        ..sync_config()
    };
    let mut h = Pair::open_loop_rig(config, &ideal(), FaultConfig::NONE).unwrap();
    let ids: Vec<u16> = frames_since(&h, 0).iter().map(Frame::id).collect();
    assert_eq!(ids, vec![0x711, 0x722]);
    let before = h.received().len();
    let counter = h.inject_sync();
    let ids: Vec<u16> = frames_since(&h, before).iter().map(Frame::id).collect();
    assert_eq!(ids, vec![0x191, 0x1A2, 0x291]);
    // A command to the default valve id is not for this valve.
    let default_codec = Codec::new(NodeIds::DEFAULT);
    let foreign = default_codec
        .emit(&Message::ValveCommand(ValveCommand {
            control_word: ControlWord::ACTIVE,
            current_setpoint_a: rated(),
            sync_counter: counter,
        }))
        .unwrap();
    let state = h.nodes.state().clone();
    // Past the receive filter (the node itself must not take it either).
    let out = h.nodes.on_frame(h.now, &foreign);
    assert!(out.is_empty());
    assert_eq!(*h.nodes.state(), state);
    assert_eq!(h.nodes.counters().unknown_id, 1);
    h.inject_command(counter, ControlWord::ACTIVE, rated());
    assert_eq!(h.nodes.state().valve.state, DeviceState::Active);
}

#[test]
fn invalid_configuration_is_rejected() {
    let bad = NodeConfig {
        command_timeout_s: 0.0,
        ..NodeConfig::default()
    };
    assert!(Node::new(bad, &RigFile::FIG11, Duration::ZERO).is_err());
    let bad = NodeConfig {
        clock: Clock::Sync { period_s: f64::NAN },
        ..NodeConfig::default()
    };
    assert!(Node::new(bad, &RigFile::FIG11, Duration::ZERO).is_err());
    let mut file = RigFile::FIG11;
    file.hydraulics.load_mass_kg = -1.0;
    assert!(Node::new(NodeConfig::default(), &file, Duration::ZERO).is_err());
}

#[test]
fn the_wall_deadline_is_never_reported_early() {
    // Whatever the epoch and the command times, on_tick at poll_timeout
    // finds the receive timeout passed (no busy loop on a rounding).
    let codec = Codec::new(NodeIds::DEFAULT);
    for (k, epoch_s) in [0.0, 0.1, 1.0 / 3.0, 12_345.678_901, 1.0e6 + 0.3]
        .iter()
        .enumerate()
    {
        let epoch = Duration::from_secs_f64(*epoch_s);
        let mut node = Node::new(NodeConfig::default(), &ideal(), epoch).unwrap();
        let _boot = node.on_tick(epoch);
        let at = epoch + Duration::from_nanos(1_234_567 * (k as u64 + 1) + 7);
        let command = codec
            .emit(&Message::ValveCommand(ValveCommand {
                control_word: ControlWord::ACTIVE,
                current_setpoint_a: 0.0,
                sync_counter: SyncCounter::FIRST,
            }))
            .unwrap();
        let _answer = node.on_frame(at, &command);
        let due = node.poll_timeout();
        assert!(due > at + Duration::from_millis(19), "{due:?}");
        let _fault = node.on_tick(due);
        assert_eq!(
            node.state().valve.state,
            DeviceState::Fault,
            "epoch {epoch_s}"
        );
        assert!(due <= at + Duration::from_micros(20_002), "{:?}", due - at);
    }
}
