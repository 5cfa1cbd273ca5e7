//! The fault layer between the nodes and the bus, in process with the
//! SYNC clock: drop, delay, stuck sensor, noise, silence, corruption, the
//! error frames of every class, one node's heartbeat silence and a babbling
//! node.

use std::time::Duration;

use firmware_model::bus_health::{BusEvent, ErrorFrame};
use firmware_model::plant::SensorConfig;
use firmware_model::protocol::{ControlWord, Message, NodeRole, ParseError};
use firmware_model::rig_file::RigFile;
use hil_sim::fault_config::{
    Babble, ErrorFrameKind, ErrorInjection, FaultConfig, FaultsSection, HeartbeatSilence,
    SilentNodes,
};
use hil_sim::faults::{fallback_emcy, WireFrame};
use hil_sim::node::{Clock, NodeConfig};
use hil_sim::pair::Pair;

const MS: Duration = Duration::from_millis(1);

fn run(faults: FaultConfig, cycles: usize) -> Pair {
    run_in_mode(faults, cycles, false)
}

/// [`run`] with the nodes in CAN FD mode when `fd`.
fn run_in_mode(faults: FaultConfig, cycles: usize, fd: bool) -> Pair {
    let mut file = RigFile::FIG11;
    file.sensors = SensorConfig::IDEAL;
    faults.validate().unwrap();
    let config = NodeConfig {
        clock: Clock::Sync { period_s: 1e-3 },
        fd,
        ..NodeConfig::default()
    };
    let mut h = Pair::open_loop_rig(config, &file, faults).unwrap();
    let rated = file.pilot.rated_current_a;
    for k in 0..cycles {
        let i = if (k / 50).is_multiple_of(2) {
            0.8
        } else {
            -0.8
        } * rated;
        h.open_loop_cycle(Some((ControlWord::ACTIVE, i)), MS);
    }
    h
}

/// Counts of each frame id received.
fn count(h: &Pair, id: u16) -> usize {
    h.received()
        .iter()
        .filter(|r| matches!(r.frame, WireFrame::Data(f) if f.id() == id))
        .count()
}

#[test]
fn no_faults_pass_everything() {
    let h = run(FaultConfig::NONE, 300);
    for id in [0x190, 0x1A0, 0x290] {
        assert_eq!(count(&h, id), 300);
    }
    assert_eq!(*h.faults.counters(), Default::default());
}

#[test]
fn drop_fraction_is_seeded_and_about_right() {
    let faults = FaultConfig {
        drop_fraction: 0.2,
        // Between SYNC 100 (0.1 s) and 101, away from rounding.
        after_s: 0.1005,
        ..FaultConfig::NONE
    };
    let h = run(faults.clone(), 2000);
    // Nothing dropped during the first 100 SYNCs.
    let first: Vec<_> = h.received().into_iter().take(2 + 300).collect();
    assert_eq!(
        first
            .iter()
            .filter(|r| matches!(r.frame, WireFrame::Data(f) if f.id() == 0x190))
            .count(),
        100
    );
    let dropped = h.faults.counters().dropped as f64;
    let eligible = 3.0 * 1900.0;
    let fraction = dropped / eligible;
    assert!((fraction - 0.2).abs() < 0.02, "{fraction}");
    // Heartbeats are never dropped.
    assert_eq!(count(&h, 0x710), 1 + 20);
    // The same seed, the same drops; another seed, others.
    let again = run(faults.clone(), 2000);
    assert_eq!(again.received(), h.received());
    let other = run(FaultConfig { seed: 7, ..faults }, 2000);
    assert_ne!(other.received(), h.received());
}

#[test]
fn delay_holds_feedback_back_by_wall_time() {
    let faults = FaultConfig {
        delay_s: 2.5e-3,
        ..FaultConfig::NONE
    };
    let h = run(faults, 100);
    let codec = h.codec;
    // Every valve_status arrives 2.5 ms after the SYNC it answers (SYNC k
    // was sent at (k-1) ms), in order.
    let mut seen = 0;
    for r in &h.received() {
        if let Some(Ok(Message::ValveStatus(s))) = r.decode(&codec) {
            let sent = Duration::from_millis(u64::from(s.sync_counter.get()) - 1);
            assert_eq!(r.at, sent + Duration::from_micros(2500), "{s:?}");
            seen += 1;
        }
    }
    // SYNC 99 and 100's frames are still held back at 100 ms.
    assert_eq!(seen, 98);
    assert_eq!(
        h.faults.poll_timeout(),
        Some(Duration::from_micros(100_500))
    );
}

#[test]
fn frozen_position_sensor_repeats_the_last_reading() {
    let faults = FaultConfig {
        // Between SYNC 50 and 51.
        freeze_position_after_s: Some(0.0505),
        ..FaultConfig::NONE
    };
    let h = run(faults, 200);
    let codec = h.codec;
    let positions: Vec<(u8, f64)> = h
        .received()
        .iter()
        .filter_map(|r| match r.decode(&codec) {
            Some(Ok(Message::ActuatorPosition(p))) => Some((p.sync_counter.get(), p.position_m)),
            _ => None,
        })
        .collect();
    assert_eq!(positions.len(), 200);
    // positions[k] answers SYNC k + 1; the last reading before the freeze
    // is SYNC 50's.
    let frozen = positions[49].1;
    assert!(frozen.abs() > 1e-4, "the piston moved before the freeze");
    assert_ne!(positions[48].1, frozen);
    for (k, &(counter, x)) in positions.iter().enumerate() {
        assert_eq!(usize::from(counter), k + 1, "counters stay fresh");
        if k >= 50 {
            assert_eq!(x, frozen, "SYNC {counter}");
        }
    }
    // The plant itself keeps moving.
    let truth = h.samples.last().unwrap().outputs.piston_position_m;
    assert!((truth - frozen).abs() > 1e-4);
}

#[test]
fn noise_is_added_with_the_configured_spread() {
    let faults = FaultConfig {
        position_noise_std_m: 1e-4,
        ..FaultConfig::NONE
    };
    let h = run(faults, 2000);
    let codec = h.codec;
    let mut residuals = Vec::new();
    let truth: Vec<f64> = h
        .samples
        .iter()
        .map(|s| s.outputs.piston_position_m)
        .collect();
    // In stream order (no drops), one per SYNC like the samples.
    for r in &h.received() {
        if let Some(Ok(Message::ActuatorPosition(p))) = r.decode(&codec) {
            residuals.push(p.position_m);
        }
    }
    let residuals: Vec<f64> = residuals
        .iter()
        .zip(&truth)
        .map(|(measured, t)| measured - t)
        .collect();
    let n = residuals.len() as f64;
    let mean = residuals.iter().sum::<f64>() / n;
    let sd = (residuals.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    assert!(mean.abs() < 1e-5, "{mean}");
    assert!((sd / 1e-4 - 1.0).abs() < 0.06, "{sd}");
    assert_eq!(h.faults.counters().noised, 2000);
}

#[test]
fn silent_sensor_stops_everything_it_sends() {
    let faults = FaultConfig {
        // Between SYNC 249 and 250.
        silent_after_s: Some(0.2495),
        silent_nodes: SilentNodes::Sensor,
        ..FaultConfig::NONE
    };
    let h = run(faults.clone(), 500);
    let last_at = |id: u16| {
        h.received()
            .iter()
            .filter(|r| matches!(r.frame, WireFrame::Data(f) if f.id() == id))
            .map(|r| r.at)
            .max()
            .unwrap()
    };
    // actuator_position answers SYNCs 1..=249 (plant time < 0.25 s), and the
    // sensor's heartbeat stops too; the valve goes on.
    assert_eq!(count(&h, 0x1A0), 249);
    assert_eq!(count(&h, 0x720), 1 + 2);
    assert!(last_at(0x720) < Duration::from_millis(250));
    assert_eq!(count(&h, 0x190), 500);
    assert_eq!(count(&h, 0x710), 1 + 5);

    let all = run(
        FaultConfig {
            silent_nodes: SilentNodes::All,
            ..faults
        },
        500,
    );
    assert!(all
        .received()
        .iter()
        .all(|r| r.at < Duration::from_millis(250)));
}

#[test]
fn corrupted_frames_are_rejected_by_the_codec() {
    let faults = FaultConfig {
        corrupt_fraction: 0.3,
        ..FaultConfig::NONE
    };
    let h = run(faults, 1000);
    let codec = h.codec;
    let (mut wrong_length, mut out_of_range, mut reserved, mut good) = (0, 0, 0, 0);
    for r in &h.received() {
        match r.decode(&codec) {
            Some(Ok(_)) => good += 1,
            Some(Err(ParseError::WrongLength { .. })) => wrong_length += 1,
            Some(Err(ParseError::OutOfRange { .. })) => out_of_range += 1,
            Some(Err(ParseError::ReservedBits { .. })) => reserved += 1,
            other => panic!("{other:?}"),
        }
    }
    let corrupted = h.faults.counters().corrupted as usize;
    assert_eq!(wrong_length + out_of_range + reserved, corrupted);
    assert!(wrong_length > 0 && out_of_range > 0 && reserved > 0);
    let fraction = corrupted as f64 / 3000.0;
    assert!((fraction - 0.3).abs() < 0.03, "{fraction}");
    assert_eq!(good + corrupted, 3000 + 2 + 2 * 10);
}

/// In FD mode the valve's one answer, `valve_feedback_fd`, is dropped,
/// corrupted (an FD length below or above 16, a sync counter of 0, a
/// reserved status bit) and noised like the classic answers.
#[test]
fn fd_feedback_takes_the_same_faults() {
    let faults = FaultConfig {
        corrupt_fraction: 0.3,
        drop_fraction: 0.1,
        spool_noise_std_m: 1e-6,
        pressure_noise_std_pa: 1e4,
        ..FaultConfig::NONE
    };
    let h = run_in_mode(faults, 1000, true);
    let codec = h.codec;
    let (mut wrong_length, mut bad_value, mut good) = (0, 0, 0);
    for r in &h.received() {
        let WireFrame::Data(f) = r.frame else {
            continue;
        };
        if f.id() != 0x390 {
            continue;
        }
        match codec.parse(f.id(), f.data()) {
            Ok(Message::ValveFeedbackFd(_)) => good += 1,
            Err(ParseError::WrongLength { actual, .. }) => {
                assert!(actual == 12 || actual == 20, "{actual}");
                wrong_length += 1
            }
            Err(ParseError::OutOfRange { .. } | ParseError::ReservedBits { .. }) => bad_value += 1,
            other => panic!("{other:?}"),
        }
    }
    // No classic answer of the valve in FD mode.
    assert_eq!(count(&h, 0x190) + count(&h, 0x290), 0);
    let sent = good + wrong_length + bad_value;
    let dropped = 1000 - sent;
    assert!(
        wrong_length > 0 && bad_value > 0,
        "{wrong_length} {bad_value}"
    );
    let corrupted = (wrong_length + bad_value) as f64 / sent as f64;
    assert!((corrupted - 0.3).abs() < 0.05, "{corrupted}");
    assert!((dropped as f64 / 1000.0 - 0.1).abs() < 0.04, "{dropped}");
    assert!(h.faults.counters().noised > 0);
}

/// The error frames received, with their times.
fn error_frames(h: &Pair) -> Vec<(Duration, ErrorFrame)> {
    h.received()
        .iter()
        .filter_map(|r| match r.frame {
            WireFrame::Error(e) => Some((r.at, e)),
            WireFrame::Data(_) => None,
        })
        .collect()
}

/// The wall time of the first SYNC at or after plant time `at_s`: SYNC k
/// (plant time k ms) is sent at (k − 1) ms.
fn sync_at_or_after(at_s: f64) -> Duration {
    let k = (at_s * 1e3).ceil() as u64;
    Duration::from_millis(k - 1)
}

#[test]
fn every_error_class_is_injected_as_the_kernel_reports_it_at_its_time() {
    // Each class with what the kernel reports for it: the event and the
    // error counters (transmit, receive) of its frame. Given out of order,
    // several at one time, the shorthand key among them.
    let cases: [(f64, ErrorInjection, BusEvent, (u8, u8)); 12] = [
        (
            0.0605,
            ErrorInjection::new(0.0605, ErrorFrameKind::Warning),
            BusEvent::Warning {
                rx: false,
                tx: true,
            },
            (96, 0),
        ),
        (
            0.0105,
            ErrorInjection {
                rx_errors: Some(130),
                tx_errors: Some(5),
                ..ErrorInjection::new(0.0105, ErrorFrameKind::ErrorPassive)
            },
            BusEvent::ErrorPassive {
                rx: true,
                tx: false,
            },
            (5, 130),
        ),
        (
            0.0205,
            ErrorInjection::new(0.0205, ErrorFrameKind::ErrorActive),
            BusEvent::ErrorActive,
            (0, 0),
        ),
        (
            0.0205,
            ErrorInjection::new(0.0205, ErrorFrameKind::BusOff),
            BusEvent::BusOff,
            (255, 0),
        ),
        (
            0.025,
            ErrorInjection::new(0.025, ErrorFrameKind::Restarted),
            BusEvent::Restarted,
            (0, 0),
        ),
        (
            0.031,
            ErrorInjection::new(0.031, ErrorFrameKind::NoAck),
            BusEvent::NoAck,
            (0, 0),
        ),
        (
            0.0400,
            ErrorInjection {
                location: 0x0A,
                protocol_type: 0x04,
                ..ErrorInjection::new(0.04, ErrorFrameKind::Protocol)
            },
            BusEvent::Protocol {
                kind: 0x04,
                location: 0x0A,
            },
            (0, 0),
        ),
        (
            0.0455,
            ErrorInjection {
                bit: 12,
                ..ErrorInjection::new(0.0455, ErrorFrameKind::LostArbitration)
            },
            BusEvent::LostArbitration { bit: 12 },
            (0, 0),
        ),
        (
            0.050,
            ErrorInjection::new(0.05, ErrorFrameKind::TxTimeout),
            BusEvent::TxTimeout,
            (0, 0),
        ),
        (
            0.0701,
            ErrorInjection::new(0.0701, ErrorFrameKind::RxOverflow),
            BusEvent::ControllerRxOverflow,
            (0, 0),
        ),
        (
            0.0802,
            ErrorInjection::new(0.0802, ErrorFrameKind::TxOverflow),
            BusEvent::ControllerTxOverflow,
            (0, 0),
        ),
        (
            0.0905,
            // The shorthand error_frame_at_s / error_frame_kind.
            ErrorInjection::new(0.0905, ErrorFrameKind::ErrorPassive),
            BusEvent::ErrorPassive {
                rx: false,
                tx: true,
            },
            (128, 0),
        ),
    ];
    let faults = FaultConfig {
        error_frames: cases[..11].iter().map(|c| c.1).collect(),
        error_frame_at_s: Some(0.0905),
        ..FaultConfig::NONE
    };
    let h = run(faults, 100);
    let mut expected: Vec<(Duration, ErrorFrame)> = cases
        .iter()
        .map(|(at, _, event, (tx, rx))| {
            (
                sync_at_or_after(*at),
                ErrorFrame::reporting(*event, *tx, *rx),
            )
        })
        .collect();
    // In order of time; two at the same time in the order given.
    expected.sort_by_key(|(at, _)| *at);
    let got = error_frames(&h);
    assert_eq!(got, expected);
    assert_eq!(h.faults.counters().error_frames, 12);
    // What each frame says, read back as servod reads it.
    for (_, _, event, (tx, rx)) in &cases {
        let frame = ErrorFrame::reporting(*event, *tx, *rx);
        let read = ErrorFrame::parse(frame.id_word(), &frame.data).unwrap();
        assert!(read.events().iter().any(|e| e == *event), "{event:?}");
    }
}

#[test]
fn error_frames_from_the_rig_file_and_the_command_line_spelling() {
    let text = r#"
        [faults]
        error_frame_at_s = 0.5
        error_frame_kind = "bus-off"
        [[faults.error_frames]]
        at_s = 0.2
        kind = "protocol"
        location = 0x19
        [[faults.error_frames]]
        at_s = 0.1
        kind = "lost_arbitration"
        bit = 3
        [faults.heartbeat_silence]
        at_s = 2.0
        node = "sensor"
        [faults.babble]
        at_s = 1.0
        bus_load = 0.25
    "#;
    let faults = toml::from_str::<FaultsSection>(text).unwrap().faults;
    faults.validate().unwrap();
    let from_flags: Vec<ErrorInjection> = ["protocol:0x19@0.2", "lost-arbitration:3@0.1"]
        .iter()
        .map(|t| t.parse().unwrap())
        .collect();
    assert_eq!(faults.error_frames, from_flags);
    let all = faults.injections();
    assert_eq!(
        all.iter().map(|i| (i.at_s, i.kind)).collect::<Vec<_>>(),
        vec![
            (0.1, ErrorFrameKind::LostArbitration),
            (0.2, ErrorFrameKind::Protocol),
            (0.5, ErrorFrameKind::BusOff),
        ]
    );
    assert_eq!(
        faults.heartbeat_silence,
        Some(HeartbeatSilence {
            at_s: 2.0,
            node: SilentNodes::Sensor
        })
    );
    let babble = faults.babble.unwrap();
    assert_eq!(
        (babble.at_s, babble.bus_load, babble.id),
        (1.0, 0.25, 0x001)
    );
    // A warning without a counter at the warning level is no kernel frame.
    let e = "warning:40@1".parse::<ErrorInjection>().unwrap_err();
    assert!(e.contains("96") && e.contains("warning:40@1"), "{e}");
    let e = "bus-of@1".parse::<ErrorInjection>().unwrap_err();
    assert!(e.contains("bus-of") && e.contains("restarted"), "{e}");
    assert!("restarted:3@1".parse::<ErrorInjection>().is_err());
}

#[test]
fn the_stand_in_emcy_says_what_the_error_frame_said() {
    let code = |event| match fallback_emcy(&ErrorFrame::reporting(event, 0, 0)) {
        Message::Emcy(emcy) => {
            assert_eq!(emcy.node, NodeRole::Valve);
            emcy.error_code.0
        }
        other => panic!("{other:?}"),
    };
    assert_eq!(code(BusEvent::BusOff), 0x8140);
    assert_eq!(code(BusEvent::Restarted), 0x8140);
    assert_eq!(code(BusEvent::ErrorPassive { rx: true, tx: true }), 0x8120);
    assert_eq!(code(BusEvent::TxTimeout), 0x8100);
}

#[test]
fn one_nodes_heartbeat_falls_silent_and_nothing_else() {
    let faults = FaultConfig {
        // Between SYNC 249 and 250.
        heartbeat_silence: Some(HeartbeatSilence {
            at_s: 0.2495,
            node: SilentNodes::Sensor,
        }),
        ..FaultConfig::NONE
    };
    let h = run(faults, 500);
    // The boot-up and the heartbeats at 100 and 200 ms, then none; its
    // position keeps coming, the valve's heartbeat too.
    assert_eq!(count(&h, 0x720), 1 + 2);
    assert_eq!(count(&h, 0x1A0), 500);
    assert_eq!(count(&h, 0x710), 1 + 5);
    // Those of 300, 400 and 500 ms.
    assert_eq!(h.faults.counters().heartbeats_silenced, 3);
}

/// The wire time of a classic 11-bit frame with 8 data bytes, worst-case
/// stuffed, interframe space included, bits (docs: 47 + 8n + ⌊(34 + 8n − 1)/4⌋).
const BITS_8_BYTES: f64 = (47 + 64 + (34 + 64 - 1) / 4) as f64;

#[test]
fn the_babbler_makes_its_bus_load_within_its_window_and_bounds() {
    let babble = Babble {
        at_s: 0.0205,
        duration_s: 0.05,
        bus_load: 0.5,
        bitrate_bps: 1_000_000,
        id: 0x001,
        max_frames: 100_000,
    };
    let faults = FaultConfig {
        babble: Some(babble),
        ..FaultConfig::NONE
    };
    let h = run(faults, 100);
    let times: Vec<Duration> = h
        .received()
        .iter()
        .filter(|r| matches!(r.frame, WireFrame::Data(f) if f.id() == 0x001))
        .map(|r| r.at)
        .collect();
    // It starts at the first SYNC at or after its plant time (21 ms of
    // plant time, sent at 20 ms wall) and lasts its wall-time window.
    let start = sync_at_or_after(babble.at_s);
    assert_eq!(times[0], start);
    let window = Duration::from_secs_f64(babble.duration_s);
    assert!(times.iter().all(|t| *t >= start && *t < start + window));
    let load = times.len() as f64 * BITS_8_BYTES / (1e6 * babble.duration_s);
    assert!((load / 0.5 - 1.0).abs() < 0.05, "load {load}");
    assert_eq!(h.faults.counters().babbled, times.len() as u64);
    // The node's own frames still go out, one per SYNC.
    assert_eq!(count(&h, 0x190), 100);

    // Bounded in count.
    let few = run(
        FaultConfig {
            babble: Some(Babble {
                max_frames: 7,
                ..babble
            }),
            ..FaultConfig::NONE
        },
        100,
    );
    assert_eq!(count(&few, 0x001), 7);
}
