//! The Pair itself: the simulated bus's timing and arbitration, and
//! determinism, with servod's controller against the real nodes.

mod common_loop;

use std::time::Duration;

use common_loop::{closed_loop, schedule_for};
use firmware_model::control::config::ControlConfig;
use firmware_model::control::cycle::ReferenceSource;
use firmware_model::control::reference::{Basic, Reference};
use firmware_model::rig_file::RigFile;
use hil_sim::faults::WireFrame;
use hil_sim::pair::{Event, Pair, Sender};

fn pair() -> Pair {
    let config = ControlConfig::DEFAULT;
    let schedule = schedule_for(&RigFile::FIG11, &config, &|_: f64, _: f64| (0.25, 0.24));
    let reference = Reference::single(Basic::Step {
        amplitude_m: 0.002,
        at_s: 0.01,
    });
    closed_loop(
        &RigFile::FIG11,
        config,
        schedule,
        ReferenceSource::Program(reference),
    )
}

fn id(frame: &WireFrame) -> u16 {
    match frame {
        WireFrame::Data(f) => f.id(),
        WireFrame::Error(_) => 0,
    }
}

/// Classic CAN, 11-bit id, worst-case stuffing and the interframe space, at
/// 1 Mbit/s: 1 µs a bit (ISO 11898-1: 34 stuffable header/data/CRC bits
/// + 8 per data byte, one stuff bit per 4, 13 fixed bits, 3 of IFS).
fn wire_time(data_len: usize) -> Duration {
    let stuffable = 34 + 8 * data_len as u64;
    Duration::from_micros(stuffable + (stuffable - 1) / 4 + 13)
}

#[test]
fn one_frame_at_a_time_and_the_lowest_id_wins() {
    let mut p = pair();
    // Past start-up, into a cycle without controller_status (every 10th).
    for _ in 0..31 {
        p.run_cycle().unwrap();
    }
    while p.step() != Event::CycleBegan {}
    let sync_at = p.now;
    let mut delivered = Vec::new();
    while delivered.len() < 5 {
        if let Event::Delivered(t) = p.step() {
            delivered.push((p.now, t));
        }
    }
    let ids: Vec<u16> = delivered.iter().map(|(_, t)| id(&t.frame)).collect();
    // SYNC, valve_status, actuator_position; then the command the
    // controller sent on the position's arrival beats valve_pressures,
    // which was waiting since the SYNC.
    assert_eq!(
        ids,
        vec![0x080, 0x190, 0x1A0, 0x210, 0x290],
        "{delivered:?}"
    );
    let (pressures_sent, command_sent) = (delivered[4].1.at, delivered[3].1.at);
    assert!(pressures_sent < command_sent);
    assert_eq!(delivered[3].1.from, Sender::Controller);
    // Back to back on the bus, each for its own length.
    let mut t = sync_at;
    for (done, sent) in &delivered {
        let WireFrame::Data(f) = sent.frame else {
            panic!("an error frame")
        };
        t += wire_time(f.data().len());
        assert_eq!(*done, t, "{sent:?}");
    }
    // The command reached the valve about 0.4 ms after the SYNC.
    let command_done = delivered[3].0 - sync_at;
    assert!(
        command_done > Duration::from_micros(300) && command_done < Duration::from_micros(500),
        "{command_done:?}"
    );
}

#[test]
fn the_same_inputs_give_the_same_bus_bit_for_bit() {
    let run = || {
        let mut p = pair();
        p.drive_until(Duration::from_millis(300));
        (p.log, p.samples, p.cycles)
    };
    let a = run();
    assert!(a.2.len() >= 299, "{} cycles", a.2.len());
    assert_eq!(a, run());
}

#[test]
fn drive_until_stops_at_the_predicate_or_the_time() {
    let mut p = pair();
    let reached = p.drive_until((|p: &Pair| p.counters.cycles >= 5, Duration::from_secs(1)));
    assert!(reached);
    assert_eq!(p.counters.cycles, 5);
    // The 5th cycle began at 5 ms (the first at 1 ms) and ended on its
    // feedback, before the next SYNC.
    assert!(p.now > Duration::from_millis(5) && p.now < Duration::from_millis(6));
    let reached = p.drive_until((|_: &Pair| false, Duration::from_millis(20)));
    assert!(!reached);
    assert_eq!(p.now, Duration::from_millis(20));
}
