//! `--reference csv:FILE` on the real-time cycle, over the in-process
//! loopback bus: every active cycle's reference is the file's rows
//! interpolated at that cycle's SYNC slot since activation.

use firmware_model::control::cycle::{Controller, ReferenceSource};
use firmware_model::protocol::ControllerState;
use servod::run::reference_arg::ReferenceSpec;
use servod::run::rt::{self, Reconfigure, RtSettings, Shared, TimedRecord};
use servod::run::{loopback, prepare};

/// The rows of the file: up 2 mm in 0.2 s, hold, down to −1 mm by 0.5 s.
const ROWS: [(f64, f64); 4] = [(0.0, 0.0), (0.2, 0.002), (0.3, 0.002), (0.5, -0.001)];

/// The rows interpolated as the README says: linear between rows, the
/// last row's offset after it.
fn expected_offset_m(t_s: f64) -> f64 {
    for w in ROWS.windows(2) {
        let ((t0, x0), (t1, x1)) = (w[0], w[1]);
        if t_s <= t1 {
            return x0 + (x1 - x0) * (t_s - t0) / (t1 - t0);
        }
    }
    ROWS[ROWS.len() - 1].1
}

#[test]
fn every_active_cycle_follows_the_file_at_its_slot() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("trajectory.csv");
    let text: String = std::iter::once("time_s,position_m\n".to_string())
        .chain(ROWS.iter().map(|(t, x)| format!("{t},{x}\n")))
        .collect();
    std::fs::write(&path, text).unwrap();
    let prepared = prepare(None, None, &format!("csv:{}", path.display())).unwrap();
    let ReferenceSpec::Trajectory(trajectory) = prepared.reference else {
        panic!("not a trajectory: {:?}", prepared.reference)
    };
    let mut c = prepared.loaded.config.clone();
    // About the code path, not timing: a loaded machine must not fault it.
    c.control.feedback_timeout_cycles = 100_000;
    c.control.overrun_fault_count = 100_000;
    let mut controller = Controller::new(
        c.nodes,
        c.control,
        prepared.schedule,
        ReferenceSource::External,
    );
    let (mut bus, _rig) =
        loopback::pair(prepared.loaded.rig.clone(), c.nodes, c.control.period_s()).unwrap();
    let (mut records, mut records_out) = rtrb::RingBuffer::<TimedRecord>::new(1 << 12);
    let (_reconfigure_in, mut reconfigure) = rtrb::RingBuffer::<Reconfigure>::new(4);
    let (mut bus_health, _bus_watch) = servod::run::bus_watch::channel(
        firmware_model::bus_health::PolicyConfig::DEFAULT,
        &[c.nodes.valve(), c.nodes.sensor()],
    );
    let settings = RtSettings {
        priority: None,
        cpu: None,
        lock_memory: false,
        receive_deadline_fraction: 0.6,
        max_cycles: Some(900),
    };
    rt::run_loop(
        &mut bus,
        &mut controller,
        &settings,
        &Shared::default(),
        &mut records,
        &mut bus_health,
        &mut reconfigure,
        Some(&trajectory),
    );
    let records: Vec<TimedRecord> = std::iter::from_fn(|| records_out.pop().ok()).collect();
    let active = ControllerState::Active.raw();
    let first = records
        .iter()
        .position(|r| r.record.state == active)
        .expect("the loop became active");
    let (t_a, origin_m) = (records[first].time_s, records[first].record.reference_m);
    let followed: Vec<&TimedRecord> = records[first..]
        .iter()
        .take_while(|r| r.record.state == active)
        .collect();
    assert!(
        followed.last().unwrap().time_s - t_a > 0.6,
        "active for {} cycles only: the file's end was not reached",
        followed.len()
    );
    for r in followed {
        let t = r.time_s - t_a;
        let want = origin_m + expected_offset_m(t);
        assert!(
            (r.record.reference_m - want).abs() < 1e-12,
            "at {t} s after activation: reference {} m, the file says {want} m",
            r.record.reference_m
        );
    }
}
