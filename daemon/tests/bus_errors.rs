//! Error frames through the loopback bus (hil-sim's real node behind its
//! real fault layer, `run::loopback::pair_with_faults`) reach the
//! supervisor raw and are classified and counted per class of the policy
//! table; the real-time thread's own reactions (bus off: the disabled
//! command in the same cycle; EMCY 0x8120 / 0x8140; transmit drops in a
//! row), the supervisor's (reset refused while bus off, `can.recover =
//! "auto"`, no acknowledgement at start).

use std::sync::atomic::Ordering;

use firmware_model::bus_health::error_frame::{
    CAN_ERR_BUSOFF, CAN_ERR_FLAG, CAN_ERR_PROT_LOC_ACK, CAN_ERR_RESTARTED,
};
use firmware_model::bus_health::{BusEvent, PolicyConfig, Recover};
use firmware_model::control::cycle::{Controller, ReferenceSource};
use firmware_model::control::reference::Reference;
use firmware_model::control::supervisor::State;
use firmware_model::protocol::{Codec, ControlWord, ControllerState, Frame, Message};
use hil_sim::fault_config::{ErrorFrameKind, ErrorInjection, FaultConfig};
use servod::run::bus::{Bus, RawErrorFrame, RxFrame, RxKind, SendOutcome};
use servod::run::bus_watch::{self, BusReporter, BusWatch};
use servod::run::rt::{self, Reconfigure, RtSettings, Shared, TimedRecord};
use servod::run::rt_sys::Nanos;
use servod::run::{loopback, prepare, supervise};

/// About the code path, not timing: a loaded machine's missed windows and
/// overruns must not fault the loop.
fn tolerant(c: &mut firmware_model::control::config::ControlConfig) {
    c.feedback_timeout_cycles = 100_000;
    c.overrun_fault_count = 100_000;
}

#[test]
fn every_error_class_is_classified_and_counted() {
    let mut prepared = prepare(None, None, "hold").unwrap();
    tolerant(&mut prepared.loaded.config.control);
    let c = prepared.loaded.config.clone();
    let period_s = c.control.period_s();
    // One frame of each class, at plant times well inside the run.
    // Every class, bus off and its restart last.
    let kinds: Vec<ErrorFrameKind> = ErrorFrameKind::ALL
        .into_iter()
        .filter(|k| !matches!(k, ErrorFrameKind::BusOff | ErrorFrameKind::Restarted))
        .chain([ErrorFrameKind::BusOff, ErrorFrameKind::Restarted])
        .collect();
    let faults = FaultConfig {
        error_frames: kinds
            .iter()
            .enumerate()
            .map(|(i, k)| ErrorInjection {
                location: CAN_ERR_PROT_LOC_ACK,
                ..ErrorInjection::new(0.05 + 0.01 * i as f64, *k)
            })
            .collect(),
        ..FaultConfig::NONE
    };
    faults.validate().unwrap();
    let (bus, rig) =
        loopback::pair_with_faults(prepared.loaded.rig.clone(), c.nodes, period_s, faults).unwrap();
    let settings = RtSettings {
        priority: None,
        cpu: None,
        lock_memory: false,
        receive_deadline_fraction: c.realtime.receive_deadline_fraction,
        max_cycles: None,
    };
    // Stopped (as by SIGTERM) once every frame came in, however long a
    // loaded machine takes.
    let shared = std::sync::Arc::new(Shared::default());
    let watcher = {
        let shared = shared.clone();
        let n = kinds.len() as u64;
        std::thread::spawn(move || {
            for _ in 0..6000 {
                if shared.counters.bus_errors.load(Ordering::Relaxed) >= n {
                    break;
                }
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
            shared.shutdown.store(true, Ordering::Relaxed);
        })
    };
    let summary = supervise(shared, prepared, bus, settings, None, None).unwrap();
    watcher.join().unwrap();
    drop(rig);
    let counts = &summary.bus_health.counts;
    // What the kernel's frames report: a no-ack frame is also a protocol
    // error in the ACK slot and a bus error; a protocol frame a bus error;
    // the two controller overflows one class.
    let expected = [
        ("warning", 1),
        ("error_passive", 1),
        ("error_active", 1),
        ("bus_off", 1),
        ("restarted", 1),
        ("no_ack", 1),
        ("protocol", 2),
        ("lost_arbitration", 1),
        ("tx_timeout", 1),
        ("controller_overflow", 2),
        ("transceiver", 0),
        ("bus_error", 2),
        ("tx_dropped", 0),
        ("rx_overflow", 0),
        ("node_boot_up", 0),
        ("heartbeat_lost", 0),
    ];
    for (class, n) in expected {
        assert_eq!(counts.get(class), Some(&n), "{class}: {counts:?}");
    }
    assert_eq!(counts.len(), expected.len());
    assert_eq!(summary.counters.bus_errors, kinds.len() as u64);
    assert_eq!(summary.counters.error_frames_lost, 0);
    // Restarted: error active again, the bus-off fault still latched.
    assert_eq!(summary.bus_health.state, "error_active");
    assert_eq!(summary.bus_health.fault.as_deref(), Some("bus off"));
    assert_eq!(summary.fault_code, 0x8100, "{summary:?}");
    // In --summary-json.
    let json = serde_json::to_value(&summary).unwrap();
    assert_eq!(json["bus_health"]["counts"]["bus_off"], 1);
    assert_eq!(json["bus_health"]["counts"]["protocol"], 2);
}

/// A bus that passes everything through and keeps what was sent, cycle by
/// cycle (a SYNC starts a cycle), where error frames came in, and drops
/// the sends of the cycles `drop_cycles` (as ENOBUFS).
struct Tap<B> {
    inner: B,
    cycle: usize,
    sent: Vec<(usize, Frame)>,
    error_cycles: Vec<(usize, u32)>,
    drop_cycles: std::ops::Range<usize>,
    drop_one: Option<usize>,
}

impl<B: Bus> Tap<B> {
    fn new(inner: B) -> Self {
        Tap {
            inner,
            cycle: 0,
            sent: Vec::with_capacity(1 << 16),
            error_cycles: Vec::with_capacity(64),
            drop_cycles: 0..0,
            drop_one: None,
        }
    }
}

impl<B: Bus> Bus for Tap<B> {
    fn send(&mut self, frame: &Frame) -> SendOutcome {
        if frame.id() == 0x080 {
            self.cycle += 1;
        }
        if self.drop_cycles.contains(&self.cycle) {
            return SendOutcome::Dropped;
        }
        if self.drop_one == Some(self.cycle) {
            self.drop_one = None;
            return SendOutcome::Dropped;
        }
        self.sent.push((self.cycle, *frame));
        self.inner.send(frame)
    }

    fn recv_until(&mut self, deadline_ns: Nanos) -> Option<RxFrame> {
        let f = self.inner.recv_until(deadline_ns)?;
        if f.kind == RxKind::Error {
            self.error_cycles.push((self.cycle, f.id_word));
        }
        Some(f)
    }
}

/// The real-time loop on a tapped loopback bus with `faults`, for
/// `cycles`, then (after `between`) as many again.
struct Rig {
    tap: Tap<loopback::LoopbackBus>,
    _rig: loopback::SimulatedRig,
    controller: Controller,
    shared: Shared,
    records: rtrb::Producer<TimedRecord>,
    records_out: rtrb::Consumer<TimedRecord>,
    reporter: BusReporter,
    watch: BusWatch,
    _reconfigure_in: rtrb::Producer<Reconfigure>,
    reconfigure: rtrb::Consumer<Reconfigure>,
    codec: Codec,
}

impl Rig {
    fn new(faults: FaultConfig) -> Rig {
        let prepared = prepare(None, None, "hold").unwrap();
        let mut c = prepared.loaded.config.clone();
        tolerant(&mut c.control);
        faults.validate().unwrap();
        let (bus, rig) = loopback::pair_with_faults(
            prepared.loaded.rig.clone(),
            c.nodes,
            c.control.period_s(),
            faults,
        )
        .unwrap();
        let (records, records_out) = rtrb::RingBuffer::new(1 << 14);
        let (reconfigure_in, reconfigure) = rtrb::RingBuffer::new(4);
        let (reporter, watch) = bus_watch::channel(PolicyConfig::DEFAULT, &[16, 32]);
        Rig {
            tap: Tap::new(bus),
            _rig: rig,
            controller: Controller::new(
                c.nodes,
                c.control,
                prepared.schedule,
                ReferenceSource::Program(Reference::HOLD),
            ),
            shared: Shared::default(),
            records,
            records_out,
            reporter,
            watch,
            _reconfigure_in: reconfigure_in,
            reconfigure,
            codec: Codec::new(c.nodes),
        }
    }

    /// Runs until `done` holds (a loaded machine takes longer: slots
    /// skipped after overruns send no SYNC and move no plant time).
    fn run_until(&mut self, done: impl Fn(&Rig) -> bool) {
        for _ in 0..200 {
            if done(self) {
                return;
            }
            self.run(50);
        }
        panic!("the condition did not come true in 200 runs of 50 cycles");
    }

    fn run(&mut self, cycles: u64) {
        let settings = RtSettings {
            priority: None,
            cpu: None,
            lock_memory: false,
            receive_deadline_fraction: 0.6,
            max_cycles: Some(cycles),
        };
        rt::run_loop(
            &mut self.tap,
            &mut self.controller,
            &settings,
            &self.shared,
            &mut self.records,
            &mut self.reporter,
            &mut self.reconfigure,
            None,
        );
        self.watch.drain(&self.shared);
    }

    /// The parsed frames sent in `cycle`.
    fn sent_in(&self, cycle: usize) -> Vec<Message> {
        self.tap
            .sent
            .iter()
            .filter(|(c, _)| *c == cycle)
            .filter_map(|(_, f)| self.codec.parse(f.id(), f.data()).ok())
            .collect()
    }

    /// Each of the controller's EMCY codes with the cycle it went out in.
    fn emcys(&self) -> Vec<(usize, u16)> {
        self.tap
            .sent
            .iter()
            .filter_map(|(c, f)| match self.codec.parse(f.id(), f.data()) {
                Ok(Message::Emcy(e)) => Some((*c, e.error_code.0)),
                _ => None,
            })
            .collect()
    }

    fn states(&mut self) -> Vec<u8> {
        std::iter::from_fn(|| self.records_out.pop().ok())
            .map(|r| r.record.state)
            .collect()
    }
}

fn injections(list: &[(f64, ErrorFrameKind)]) -> FaultConfig {
    FaultConfig {
        error_frames: list
            .iter()
            .map(|(at, k)| ErrorInjection::new(*at, *k))
            .collect(),
        ..FaultConfig::NONE
    }
}

#[test]
fn bus_off_disables_the_valve_in_its_own_cycle_and_the_restart_announces_0x8140() {
    // 1 kHz, plant time 1 ms per SYNC: active after ~21 cycles.
    let mut r = Rig::new(injections(&[
        (0.10, ErrorFrameKind::ErrorPassive),
        (0.15, ErrorFrameKind::ErrorPassive),
        (0.20, ErrorFrameKind::BusOff),
        (0.30, ErrorFrameKind::Restarted),
    ]));
    let restarted = CAN_ERR_FLAG | CAN_ERR_RESTARTED;
    r.run_until(|r| r.tap.error_cycles.iter().any(|(_, id)| *id == restarted));
    // The cycle after it carries the announced EMCY.
    r.run(5);
    let bus_off = CAN_ERR_FLAG | CAN_ERR_BUSOFF;
    let &(off_cycle, _) = r
        .tap
        .error_cycles
        .iter()
        .find(|(_, id)| id & bus_off == bus_off)
        .expect("the bus-off frame arrived");
    let before = r.sent_in(off_cycle - 1);
    let command = |msgs: &[Message]| {
        msgs.iter()
            .find_map(|m| match m {
                Message::ValveCommand(c) => Some(*c),
                _ => None,
            })
            .expect("a valve command")
    };
    assert_eq!(command(&before).control_word, ControlWord::ACTIVE);
    // The command of the very cycle the bus-off frame came in: disabled, no current.
    let at = command(&r.sent_in(off_cycle));
    assert_eq!(at.control_word, ControlWord::DISABLED);
    assert_eq!(at.current_setpoint_a, 0.0);
    // EMCYs: error passive once (the second frame is no new episode), the
    // fault's 0x8100 in the bus-off cycle, 0x8140 once after the restart.
    let emcys = r.emcys();
    let codes: Vec<u16> = emcys.iter().map(|(_, c)| *c).collect();
    assert_eq!(codes, [0x8120, 0x8100, 0x8140], "{emcys:?}");
    assert_eq!(emcys[1].0, off_cycle);
    let states = r.states();
    // Fault from the bus off to the end, through the restart.
    assert!(states[off_cycle - 1..]
        .iter()
        .all(|s| *s == ControllerState::Fault.raw()));
    assert_eq!(r.controller.fault().0, 0x8100);
    // The supervisor's mirror: back to error active, the fault latched;
    // an operator reset is taken, and the loop is active again.
    let summary = r.watch.summary();
    assert_eq!(summary.state, "error_active");
    assert_eq!(summary.fault.as_deref(), Some("bus off"));
    assert!(r.watch.operator_reset());
    r.shared.reset.store(true, Ordering::Relaxed);
    r.run_until(|r| r.controller.state() == State::Active);
    assert_eq!(r.watch.summary().fault, None);
}

#[test]
fn a_reset_is_refused_while_the_bus_is_off() {
    let mut r = Rig::new(injections(&[(0.10, ErrorFrameKind::BusOff)]));
    r.run_until(|r| r.controller.state() == State::Fault);
    assert_eq!(r.watch.summary().state, "bus_off");
    assert!(!r.watch.operator_reset());
}

#[test]
fn transmit_drops_in_a_row_fault_the_loop_and_a_single_one_is_counted() {
    let mut r = Rig::new(FaultConfig::NONE);
    r.run_until(|r| r.controller.state() == State::Active);
    r.tap.drop_one = Some(r.tap.cycle + 5);
    r.run_until(|r| r.tap.drop_one.is_none() && r.tap.cycle > 50);
    assert_eq!(r.controller.state(), State::Active);
    assert_eq!(r.watch.summary().counts["tx_dropped"], 1);
    // Every send of two cycles dropped: three in a row within the first.
    let at = r.tap.cycle + 5;
    r.tap.drop_cycles = at..at + 2;
    r.run_until(|r| r.tap.cycle > at + 5);
    assert_eq!(r.controller.state(), State::Fault);
    assert_eq!(r.controller.fault().0, 0x8110);
    assert_eq!(
        r.watch.summary().fault.as_deref(),
        Some("3 frames in a row could not be sent (transmit queue full)")
    );
}

#[test]
fn recover_auto_clears_the_bus_off_fault_once_bus_on_and_the_nodes_configured() {
    let prepared = prepare(None, None, "hold").unwrap();
    let c = prepared.loaded.config.clone();
    let policy = PolicyConfig {
        recover: Recover::Auto,
        ..PolicyConfig::DEFAULT
    };
    let mut controller = Controller::new(
        c.nodes,
        c.control,
        prepared.schedule,
        ReferenceSource::Program(Reference::HOLD),
    );
    let (mut reporter, watch) = bus_watch::channel(policy, &[16, 32]);
    let mut watch = watch.on("vcan0", true);
    let shared = Shared::default();
    let frame = |e| {
        let f = firmware_model::bus_health::ErrorFrame::reporting(e, 0, 0);
        RawErrorFrame {
            id_word: f.id_word(),
            data: f.data,
        }
    };
    reporter.running();
    assert!(reporter.error_frame(frame(BusEvent::BusOff), &mut controller));
    watch.drain(&shared);
    assert!(!shared.reset.load(Ordering::Relaxed));
    assert!(reporter.error_frame(frame(BusEvent::Restarted), &mut controller));
    watch.drain(&shared);
    // The NMT master is asked to re-boot the nodes; no reset before it did.
    assert!(shared.reboot_nodes.load(Ordering::Relaxed));
    assert!(!shared.reset.load(Ordering::Relaxed));
    shared.nodes_pending.store(true, Ordering::Relaxed);
    shared.reboot_nodes.store(false, Ordering::Relaxed);
    watch.drain(&shared);
    assert!(!shared.reset.load(Ordering::Relaxed));
    shared.nodes_pending.store(false, Ordering::Relaxed);
    watch.drain(&shared);
    assert!(shared.reset.load(Ordering::Relaxed));
    assert_eq!(watch.summary().fault, None);
}

#[test]
fn no_acknowledgement_at_start_refuses_to_run_naming_the_interface() {
    let prepared = prepare(None, None, "hold").unwrap();
    let c = prepared.loaded.config.clone();
    let period_s = c.control.period_s();
    let faults = injections(&[(0.0, ErrorFrameKind::NoAck)]);
    let (bus, _rig) =
        loopback::pair_with_faults(prepared.loaded.rig.clone(), c.nodes, period_s, faults).unwrap();
    let settings = RtSettings {
        priority: None,
        cpu: None,
        lock_memory: false,
        receive_deadline_fraction: 0.6,
        max_cycles: Some(5000),
    };
    let e = supervise(Default::default(), prepared, bus, settings, None, None).unwrap_err();
    let e = format!("{e:#}");
    assert!(
        e.contains("no other node acknowledges on the loopback bus"),
        "{e}"
    );
}

#[test]
fn the_nmt_masters_node_events_are_counted_in_the_summary() {
    let (_reporter, mut watch) = bus_watch::channel(PolicyConfig::DEFAULT, &[16, 32]);
    let shared = Shared::default();
    shared.node_events[0].store(1, Ordering::Relaxed);
    shared.node_events[1].store(2, Ordering::Relaxed);
    watch.drain(&shared);
    let counts = watch.summary().counts;
    assert_eq!((counts["node_boot_up"], counts["heartbeat_lost"]), (1, 2));
    // Only counted: the master's own policy instance reacted to them.
    assert_eq!(watch.summary().fault, None);
}
