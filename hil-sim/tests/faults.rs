//! The fault layer between the nodes and the bus, in process with the
//! SYNC clock: drop, delay, stuck sensor, noise, silence, corruption and
//! the error frame.

use std::time::Duration;

use firmware_model::plant::SensorConfig;
use firmware_model::protocol::{ControlWord, Message, NodeRole, ParseError};
use firmware_model::rig_file::RigFile;
use hil_sim::fault_config::{ErrorFrameKind, FaultConfig, SilentNodes};
use hil_sim::faults::{ErrorFrame, WireFrame, CAN_ERR_BUSOFF, CAN_ERR_CNT, CAN_ERR_CRTL};
use hil_sim::node::{Clock, NodeConfig};
use hil_sim::pair::Pair;

const MS: Duration = Duration::from_millis(1);

fn run(faults: FaultConfig, cycles: usize) -> Pair {
    let mut file = RigFile::FIG11;
    file.sensors = SensorConfig::IDEAL;
    faults.validate().unwrap();
    let config = NodeConfig {
        clock: Clock::Sync { period_s: 1e-3 },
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
    let h = run(faults, 2000);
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
    let again = run(faults, 2000);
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
    let h = run(faults, 500);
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

#[test]
fn one_error_frame_at_the_given_time() {
    for kind in [ErrorFrameKind::ErrorPassive, ErrorFrameKind::BusOff] {
        let faults = FaultConfig {
            error_frame_at_s: Some(0.0305),
            error_frame_kind: kind,
            ..FaultConfig::NONE
        };
        let h = run(faults, 100);
        let errors: Vec<_> = h
            .received()
            .iter()
            .filter_map(|r| match r.frame {
                WireFrame::Error(e) => Some((r.at, e)),
                WireFrame::Data(_) => None,
            })
            .collect();
        assert_eq!(errors.len(), 1);
        // The first SYNC at or after 30.5 ms of plant time: SYNC 31, sent at
        // 30 ms wall.
        assert_eq!(errors[0].0, Duration::from_millis(30));
        let e = errors[0].1;
        assert_eq!(e, ErrorFrame::of_kind(kind));
        match kind {
            ErrorFrameKind::ErrorPassive => {
                assert_eq!(e.class_bits, CAN_ERR_CRTL | CAN_ERR_CNT);
                assert_eq!((e.data[6], e.data[7]), (128, 128));
            }
            ErrorFrameKind::BusOff => assert_eq!(e.class_bits, CAN_ERR_BUSOFF),
        }
        match e.fallback_emcy() {
            Message::Emcy(emcy) => assert_eq!(emcy.node, NodeRole::Valve),
            other => panic!("{other:?}"),
        }
    }
}
