//! The real-time thread: one fixed-rate cycle on absolute deadlines.
//!
//! It does no allocation, takes no lock, writes no log and makes no systemd
//! call. It talks to the rest of the daemon through atomics
//! ([`Shared`]) and three lock-free single-producer rings (records and
//! the bus's reports out, schedules in). Each cycle:
//!
//! 1. sleep until `start + k·T` (`clock_nanosleep`, `TIMER_ABSTIME`); take
//!    the reconfigure ring, the shutdown/reset flags and the NMT master's
//!    node fault and "nodes pending" ([`Shared::node_fault`],
//!    [`Shared::nodes_pending`]);
//! 2. send SYNC; receive until this cycle's position and valve status are
//!    in, or until the receive deadline `start + k·T + f·T`;
//! 3. run the controller, send `valve_command` (+ EMCY/status/heartbeat);
//! 4. publish the record and the counters.
//!
//! A cycle that ends after the next deadline is an overrun; the loop then
//! skips to the next future slot instead of bursting to catch up.

use std::sync::atomic::{AtomicBool, AtomicI32, AtomicU16, AtomicU64, AtomicU8, Ordering};

use firmware_model::control::config::ControlConfig;
use firmware_model::control::cycle::{Controller, CycleOutput, CycleRecord, ReferenceSource};
use firmware_model::control::schedule::Schedule;
use firmware_model::control::supervisor::State;
use firmware_model::protocol::EmcyCode;

use crate::run::bus::{Bus, RawErrorFrame, RxKind, SendOutcome};
use crate::run::bus_watch::BusReporter;
use crate::run::counters::{BusCounters, LoopCounters};
use crate::run::rt_sys::{self, Nanos};
use crate::run::trajectory::{Cursor, Trajectory};

/// Scheduling of the real-time thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RtSettings {
    /// SCHED_FIFO priority (1..=99), or `None` for the normal scheduler.
    pub priority: Option<i32>,
    /// CPU to pin the thread to.
    pub cpu: Option<usize>,
    /// Whether to `mlockall`.
    pub lock_memory: bool,
    /// Receive window as a fraction of the period (0 < f < 1).
    pub receive_deadline_fraction: f64,
    /// Stop after this many cycles (benchmarks); `None`: until stopped.
    pub max_cycles: Option<u64>,
}

/// One cycle as published to the rest of the daemon.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TimedRecord {
    /// The controller's record.
    pub record: CycleRecord,
    /// Scheduled wake time since the loop's start, s.
    pub time_s: f64,
    /// Actual minus scheduled wake time, ns.
    pub wakeup_latency_ns: i64,
    /// From sending SYNC to the last feedback frame of the cycle, ns
    /// (−1 when the feedback was incomplete).
    pub receive_latency_ns: i64,
    /// From the end of the receive window to the last frame sent, ns.
    pub compute_ns: u64,
    /// This cycle ended after the next deadline.
    pub overrun: bool,
}

/// What the supervisor hands the loop through the reconfigure ring,
/// computed and checked off the real-time path.
// The variants differ in size, and stay unboxed: the ring's slots are
// allocated once, and a box would be freed on the real-time thread.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reconfigure {
    /// A new configuration and its schedule (a reload, a supply drift).
    Control {
        /// The control configuration (same loop rate).
        config: ControlConfig,
        /// The schedule computed for it.
        schedule: Schedule,
    },
    /// A new reference from the control socket, started from the measured
    /// position ([`Controller::set_reference`]).
    Reference(ReferenceSource),
}

/// What the real-time thread and the rest share: atomics only.
#[derive(Debug, Default)]
pub struct Shared {
    /// Cycles completed: the loop's heartbeat, for the watchdog.
    pub heartbeat: AtomicU64,
    /// `controller_status.state` of the last cycle.
    pub state: AtomicU8,
    /// Fault code of the last cycle.
    pub fault: AtomicU64,
    /// Set by the signal handler: ramp down and stop.
    pub shutdown: AtomicBool,
    /// Set by an operator: reset a fault.
    pub reset: AtomicBool,
    /// Set by the thread when it has sent its last command.
    pub stopped: AtomicBool,
    /// Set by the NMT master: a node failed while running; the EMCY code
    /// of the fault (0: none). The loop takes it and faults.
    pub node_fault: AtomicU16,
    /// Set by the NMT master while a node waits for (re-)configuration:
    /// the loop stays in init.
    pub nodes_pending: AtomicBool,
    /// Set by the supervisor when the CAN controller is bus-on again after
    /// a bus off: the NMT master re-boots every node (it clears the flag
    /// after setting `nodes_pending`).
    pub reboot_nodes: AtomicBool,
    /// Counted by the NMT master: boot-up messages and heartbeat losses of
    /// its nodes while running (the policy's `node_boot_up` and
    /// `heartbeat_lost`, for the supervisor's counts).
    pub node_events: [AtomicU64; 2],
    /// The controller's and the bus's counters.
    pub counters: LoopCounters,
    /// Latest measured supply pressure (f64 bits; NaN when none).
    pub supply_pressure_bits: AtomicU64,
    /// Records that did not fit the ring (the consumer fell behind).
    pub records_lost: AtomicU64,
    /// The nodes' last heartbeats (the NMT master's watcher; not this thread).
    pub node_heartbeats: crate::run::heartbeats::NodeHeartbeats,
    /// 1 if SCHED_FIFO is in effect, 0 if not, −errno if it failed.
    pub fifo: AtomicI32,
    /// 1 if mlockall is in effect, 0 if not requested, −errno if it failed.
    pub mlock: AtomicI32,
    /// 1 if pinned, 0 if not requested, −errno if it failed.
    pub pinned: AtomicI32,
    /// With a pinned loop: 1 if every other thread was kept off its CPU
    /// ([`rt_sys::keep_threads_off_cpu`], by the supervisor before the
    /// loop starts), 0 if not requested, −errno if it failed.
    pub others_off_cpu: AtomicI32,
}

impl Shared {
    /// The latest measured supply pressure, Pa.
    pub fn supply_pressure_pa(&self) -> Option<f64> {
        let v = f64::from_bits(self.supply_pressure_bits.load(Ordering::Relaxed));
        v.is_finite().then_some(v)
    }
}

fn errno_code(e: &std::io::Error) -> i32 {
    -e.raw_os_error().unwrap_or(1)
}

/// Applies the thread settings; results land in `shared` for the
/// supervisor to report (this thread does not log).
pub fn setup_thread(settings: &RtSettings, shared: &Shared) {
    if settings.lock_memory {
        let r = rt_sys::lock_memory();
        shared
            .mlock
            .store(r.as_ref().map_or_else(errno_code, |_| 1), Ordering::Relaxed);
    }
    if let Some(cpu) = settings.cpu {
        let r = rt_sys::pin_to_cpu(cpu);
        shared
            .pinned
            .store(r.as_ref().map_or_else(errno_code, |_| 1), Ordering::Relaxed);
    }
    if let Some(p) = settings.priority {
        let r = rt_sys::set_fifo_priority(p);
        shared
            .fifo
            .store(r.as_ref().map_or_else(errno_code, |_| 1), Ordering::Relaxed);
    }
    rt_sys::prefault_stack(256 * 1024);
}

/// Runs the cycle until the controller reaches `stopped` (or
/// `max_cycles`). Error frames and transmit drops go through `bus_health`
/// (the policy's fault and EMCY at once; the supervisor logs and counts
/// them). Call [`setup_thread`] first on the same thread.
/// `trajectory` (for [`ReferenceSource::External`]) is sampled at the time
/// since the loop became active, counted in SYNC slots as the controller
/// counts it for its own references (a slot skipped after an overrun
/// still advances it); a new activation starts it again at 0.
///
/// [`ReferenceSource::External`]: firmware_model::control::cycle::ReferenceSource::External
#[allow(clippy::too_many_arguments)]
pub fn run_loop(
    bus: &mut impl Bus,
    controller: &mut Controller,
    settings: &RtSettings,
    shared: &Shared,
    records: &mut rtrb::Producer<TimedRecord>,
    bus_health: &mut BusReporter,
    reconfigure: &mut rtrb::Consumer<Reconfigure>,
    trajectory: Option<&Trajectory>,
) {
    let period_ns = (1e9 / controller.config().loop_hz).round() as Nanos;
    let window_ns = (settings.receive_deadline_fraction * period_ns as f64) as Nanos;
    let start = rt_sys::now_ns() + period_ns;
    let mut k: u64 = 0;
    let mut overrun = false;
    let mut shutdown_sent = false;
    let mut bus_counters = BusCounters::default();
    // The trajectory's clock, as the controller's for its own references:
    // SYNC slots since the loop became active (skipped slots count).
    let mut active_since: Option<u64> = None;
    let mut cursor = Cursor::default();
    // The controller's output, written in place each cycle.
    let mut out = CycleOutput::NONE;
    let period_s = controller.config().period_s();
    loop {
        let deadline = start + k * period_ns;
        rt_sys::sleep_until(deadline);
        let wake = rt_sys::now_ns();
        while let Ok(r) = reconfigure.pop() {
            match r {
                Reconfigure::Control { config, schedule } => {
                    controller.reconfigure(config, schedule);
                }
                Reconfigure::Reference(source) => controller.set_reference(source),
            }
        }
        if !shutdown_sent && shared.shutdown.load(Ordering::Relaxed) {
            controller.request_shutdown();
            shutdown_sent = true;
        }
        if shared.reset.swap(false, Ordering::Relaxed) {
            controller.request_reset();
        }
        match shared.node_fault.swap(0, Ordering::Acquire) {
            0 => {}
            code => controller.node_fault(EmcyCode(code)),
        }
        controller.set_nodes_pending(shared.nodes_pending.load(Ordering::Acquire));
        let sync = controller.begin_cycle(k);
        let sent = bus.send(&sync);
        if sent == SendOutcome::Dropped {
            bus_counters.tx_dropped += 1;
        }
        bus_health.sent(sent, controller);
        let sync_sent = rt_sys::now_ns();
        let mut receive_latency_ns = -1i64;
        let rx_deadline = deadline + window_ns;
        while let Some(frame) = bus.recv_until(rx_deadline) {
            match frame.kind {
                RxKind::Data => controller.on_frame(frame.id, frame.data()),
                RxKind::Error => {
                    bus_counters.bus_errors += 1;
                    let mut data = [0u8; 8];
                    data.copy_from_slice(&frame.data[..8]);
                    let raw = RawErrorFrame {
                        id_word: frame.id_word,
                        data,
                    };
                    // A full ring: the supervisor misses it; counted.
                    if !bus_health.error_frame(raw, controller) {
                        bus_counters.error_frames_lost += 1;
                    }
                }
                RxKind::Foreign => controller.on_foreign_frame(),
            }
            if controller.feedback_complete() {
                receive_latency_ns = (rt_sys::now_ns() - sync_sent) as i64;
                break;
            }
        }
        bus_counters.rx_overflow = u64::from(bus.rx_dropped());
        let compute_start = rt_sys::now_ns();
        let since_s = active_since.map_or(0.0, |a| (k - a) as f64 * period_s);
        let sample = trajectory.map(|t| t.sample(&mut cursor, since_s));
        controller.end_cycle_into(overrun, sample, &mut out);
        if matches!(out.state, State::Ready | State::Active) {
            bus_health.running();
        }
        match (out.state == State::Active, active_since) {
            (true, None) => active_since = Some(k),
            (false, Some(_)) => {
                active_since = None;
                cursor = Cursor::default();
            }
            _ => {}
        }
        for frame in out.frames.iter().flatten() {
            let sent = bus.send(frame);
            if sent == SendOutcome::Dropped {
                bus_counters.tx_dropped += 1;
            }
            bus_health.sent(sent, controller);
        }
        let end = rt_sys::now_ns();
        let next_deadline = deadline + period_ns;
        overrun = end > next_deadline;
        let timed = TimedRecord {
            record: out.record,
            time_s: (deadline - start) as f64 * 1e-9,
            wakeup_latency_ns: wake as i64 - deadline as i64,
            receive_latency_ns,
            compute_ns: end - compute_start,
            overrun,
        };
        if records.push(timed).is_err() {
            shared.records_lost.fetch_add(1, Ordering::Relaxed);
        }
        publish(shared, controller, &bus_counters);
        shared.state.store(out.record.state, Ordering::Relaxed);
        shared
            .fault
            .store(u64::from(controller.fault().0), Ordering::Relaxed);
        shared.heartbeat.fetch_add(1, Ordering::Release);
        if out.state == State::Stopped {
            break;
        }
        k += 1;
        if settings.max_cycles.is_some_and(|m| k >= m) {
            break;
        }
        if overrun {
            // Skip to the next slot in the future: no burst catch-up.
            k = (end - start) / period_ns + 1;
        }
    }
    shared.stopped.store(true, Ordering::Release);
}

fn publish(shared: &Shared, controller: &Controller, bus: &BusCounters) {
    shared.counters.publish(controller.counters(), bus);
    let supply = controller.measured_supply_pressure_pa().unwrap_or(f64::NAN);
    shared
        .supply_pressure_bits
        .store(supply.to_bits(), Ordering::Relaxed);
}
