//! The controller's own encode-error paths and the due-tick rule.

use super::frames::due;
use super::*;
use crate::control::reference::{Basic, Reference};
use crate::control::schedule;
use crate::protocol::MessageKind;
use crate::protocol::{ActuatorPosition, ControlWord, ValveCommand, ValveStatus};
use crate::RigFile;

fn controller(kp: f64, gain_a_per_m: f64) -> Controller {
    let rig = RigFile::FIG11;
    let config = ControlConfig::DEFAULT;
    let mut s = schedule::compute(&rig.hydraulics, &rig.pilot, &config, None, &|_, _| {
        (1.0, 1.0)
    });
    s.kp = kp;
    s.gain_a_per_m = gain_a_per_m;
    let hold = ReferenceSource::Program(Reference::HOLD);
    Controller::new(NodeIds::DEFAULT, config, s, hold)
}

/// One cycle with complete feedback (valve ready, actuator at 0).
fn cycle(c: &mut Controller, tick: u64) -> CycleOutput {
    cycle_at(c, tick, 0.0)
}

/// One cycle with complete feedback, the actuator at `position_m`.
fn cycle_at(c: &mut Controller, tick: u64, position_m: f64) -> CycleOutput {
    let codec = Codec::new(NodeIds::DEFAULT);
    let sync = c.begin_cycle(tick);
    let Ok(Message::Sync(sync)) = codec.parse(sync.id(), sync.data()) else {
        panic!("not a sync: {sync:?}")
    };
    let feedback: [Message; 2] = [
        ValveStatus {
            status_word: StatusWord(StatusWord::ENABLED | StatusWord::READY),
            spool_position_m: 0.0,
            sync_counter: sync.counter,
        }
        .into(),
        ActuatorPosition {
            position_m,
            sync_counter: sync.counter,
        }
        .into(),
    ];
    for m in feedback {
        let f = codec.emit(&m).expect("feedback encodes");
        c.on_frame(f.id(), f.data());
    }
    c.end_cycle(false, None)
}

fn command(frame: Option<Frame>) -> ValveCommand {
    let f = frame.expect("a valve_command");
    match Codec::new(NodeIds::DEFAULT).parse(f.id(), f.data()) {
        Ok(Message::ValveCommand(c)) => c,
        other => panic!("{other:?}"),
    }
}

#[test]
fn an_unencodable_command_is_counted_and_replaced_by_the_disabled_one() {
    let mut c = controller(f64::NAN, 100.0);
    let out = cycle(&mut c, 0);
    // Init → ready on complete feedback: the law runs and yields NaN.
    assert_eq!(out.state, State::Ready);
    assert!(out.record.current_a.is_nan());
    let sent = command(out.frames[0]);
    assert_eq!(sent.control_word, ControlWord::DISABLED);
    assert_eq!(sent.current_setpoint_a, 0.0);
    assert_eq!(c.counters().encode_errors, 1);
    assert_eq!(
        c.last_encode_error(),
        Some(EmitError::NotFinite {
            message: "valve_command",
            signal: "current_setpoint"
        })
    );
    // The next cycle again: every failure is counted.
    let _ = cycle(&mut c, 1);
    assert_eq!(c.counters().encode_errors, 2);
}

#[test]
fn in_fd_mode_the_command_is_valve_command_fd_and_its_failure_is_replaced_too() {
    let mut c = controller(f64::NAN, 100.0).with_fd(true);
    assert!(c.is_fd());
    let out = cycle(&mut c, 0);
    let f = out.frames[0].expect("a command");
    let sent = match Codec::new(NodeIds::DEFAULT).parse(f.id(), f.data()) {
        Ok(Message::ValveCommandFd(c)) => c,
        other => panic!("{other:?}"),
    };
    assert_eq!((f.id(), f.len()), (0x410, 12));
    assert_eq!(sent.command.control_word, ControlWord::DISABLED);
    assert_eq!(sent.command.current_setpoint_a, 0.0);
    assert_eq!(sent.dither_current_a, 0.0);
    assert_eq!(sent.dither_half_period_cycles, 0);
    assert_eq!(c.counters().encode_errors, 1);
    assert_eq!(
        c.last_encode_error(),
        Some(EmitError::NotFinite {
            message: "valve_command_fd",
            signal: "current_setpoint"
        })
    );
}

#[test]
fn an_unencodable_status_is_counted_and_not_sent() {
    let mut c = controller(1.0, f64::NAN);
    let out = cycle(&mut c, 0);
    let codec = Codec::new(NodeIds::DEFAULT);
    let kinds: [Option<MessageKind>; 4] = out
        .frames
        .map(|f| f.and_then(|f| codec.lookup(f.id())).map(|(m, _)| m.kind));
    // Cycle 0 is due a status and a heartbeat; the status is missing.
    assert_eq!(
        kinds,
        [
            Some(MessageKind::ValveCommand),
            Some(MessageKind::Heartbeat),
            None,
            None
        ]
    );
    assert_eq!(c.counters().encode_errors, 1);
    assert!(matches!(
        c.last_encode_error(),
        Some(EmitError::NotFinite {
            signal: "scheduled_gain",
            ..
        })
    ));
    // A finite gain beyond the field saturates rather than fails.
    let mut c = controller(1.0, 1e9);
    let _ = cycle(&mut c, 0);
    assert_eq!(c.counters().encode_errors, 0);
    assert_eq!(c.status().scheduled_gain_a_per_m, SCHEDULED_GAIN.max());
}

#[test]
fn due_at_each_multiple_and_once_after_a_gap() {
    // Every 4 ticks: 0, 4, 8, 12 …; slots 6..=8 skipped, so the frame of
    // 8 goes out at 9, and 12 is due again on time.
    let ticks = [0, 1, 2, 3, 4, 5, 9, 10, 11, 12, 13];
    let expected = [
        true, false, false, false, true, false, true, false, false, true, false,
    ];
    let mut next = 0;
    for (tick, want) in ticks.into_iter().zip(expected) {
        assert_eq!(due(tick, &mut next, 4), want, "tick {tick}");
    }
}

/// The EMCY frames of a cycle's output, by code.
fn emcy_codes(out: &CycleOutput) -> [Option<u16>; 4] {
    let codec = Codec::new(NodeIds::DEFAULT);
    out.frames
        .map(|f| match f.map(|f| codec.parse(f.id(), f.data())) {
            Some(Ok(Message::Emcy(e))) => Some(e.error_code.0),
            _ => None,
        })
}

#[test]
fn an_announced_emcy_goes_out_once_without_a_fault_and_after_a_faults_own() {
    let mut c = controller(100.0, 100.0);
    let _ = cycle(&mut c, 0);
    c.announce(EmcyCode(0x8120));
    let out = cycle(&mut c, 1);
    assert_eq!(out.state, State::Ready);
    assert_eq!(emcy_codes(&out).iter().flatten().count(), 1);
    assert!(emcy_codes(&out).contains(&Some(0x8120)));
    assert_eq!(emcy_codes(&cycle(&mut c, 2)), [None; 4]);
    // A fault in the same cycle: its EMCY first, the announced one next.
    c.node_fault(EmcyCode(0x8100));
    c.announce(EmcyCode(0x8140));
    let out = cycle(&mut c, 3);
    assert_eq!(out.state, State::Fault);
    assert!(emcy_codes(&out).contains(&Some(0x8100)));
    assert!(!emcy_codes(&out).contains(&Some(0x8140)));
    let out = cycle(&mut c, 4);
    assert_eq!(out.state, State::Fault);
    assert!(emcy_codes(&out).contains(&Some(0x8140)));
}

#[test]
fn a_new_reference_starts_at_once_from_the_measured_position() {
    let mut c = controller(1.0, 10.0);
    let config = ControlConfig::DEFAULT;
    let mut tick = 0;
    while c.state() != State::Active {
        let _ = cycle(&mut c, tick);
        tick += 1;
        assert!(tick < 10 * u64::from(config.ready_cycles), "never active");
    }
    // The actuator has drifted to 3 mm; the held reference stays at 0.
    let out = cycle_at(&mut c, tick, 0.003);
    assert_eq!(out.record.reference_m, 0.0);
    tick += 1;
    c.set_reference(ReferenceSource::Program(Reference::single(Basic::Step {
        amplitude_m: 0.002,
        at_s: 0.0,
    })));
    let out = cycle_at(&mut c, tick, 0.003);
    assert_eq!(out.record.reference_m, 0.003 + 0.002);
    tick += 1;
    // A ramp's time restarts at 0 when it is set, from where the actuator is.
    let out = cycle_at(&mut c, tick, 0.004);
    assert_eq!(out.record.reference_m, 0.003 + 0.002);
    tick += 1;
    c.set_reference(ReferenceSource::Program(Reference::single(Basic::Ramp {
        speed_m_s: 0.01,
        at_s: 0.0,
    })));
    let at_set = cycle_at(&mut c, tick, 0.004).record.reference_m;
    let one_later = cycle_at(&mut c, tick + 1, 0.004).record.reference_m;
    assert_eq!(at_set, 0.004);
    assert!((one_later - (0.004 + 0.01 * config.period_s())).abs() < 1e-15);
}
