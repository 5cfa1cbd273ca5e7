//! The real-time cycle of `servod run`, driven over the in-process loopback
//! bus: no heap allocation after start, the shutdown ramp, and the records.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

use firmware_model::control::config::ControlConfig;
use firmware_model::control::cycle::{Controller, ReferenceSource};
use firmware_model::control::reference::{Basic, Reference};
use firmware_model::control::schedule::Schedule;
use firmware_model::control::supervisor::State;
use firmware_model::protocol::ControllerState;
use servod::run::rt::{self, Reconfigure, RtSettings, Shared, TimedRecord};
use servod::run::{loopback, prepare};

/// Counts allocations made by threads that opted in.
struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
thread_local! {
    static COUNT_HERE: Cell<bool> = const { Cell::new(false) };
}

// SAFETY: forwards to the system allocator; the counter has no effect on memory.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNT_HERE.with(|c| c.get()) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as ours.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as ours.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNT_HERE.with(|c| c.get()) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as ours.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// These tests are about the code path, not about timing: on a loaded
/// machine a debug build may miss feedback windows, which must not end the
/// run in a fault.
fn tolerant(mut c: servod::run::config::ServodConfig) -> servod::run::config::ServodConfig {
    c.control.feedback_timeout_cycles = 100_000;
    c.control.overrun_fault_count = 100_000;
    c
}

fn settings(cycles: u64) -> RtSettings {
    RtSettings {
        priority: None,
        cpu: None,
        lock_memory: false,
        receive_deadline_fraction: 0.6,
        max_cycles: Some(cycles),
    }
}

/// A controller on the loopback bus to the simulated rig, with the rings
/// the real-time loop talks through.
struct Fixture {
    controller: Controller,
    bus: loopback::LoopbackBus,
    _rig: loopback::SimulatedRig,
    shared: Shared,
    records: rtrb::Producer<TimedRecord>,
    records_out: rtrb::Consumer<TimedRecord>,
    bus_health: servod::run::bus_watch::BusReporter,
    _bus_watch: servod::run::bus_watch::BusWatch,
    _reconfigure_in: rtrb::Producer<Reconfigure>,
    reconfigure: rtrb::Consumer<Reconfigure>,
    control: ControlConfig,
    schedule: Schedule,
}

impl Fixture {
    fn new(reference: Reference) -> Fixture {
        let prepared = prepare(None, None, "hold").unwrap();
        let c = tolerant(prepared.loaded.config.clone());
        let controller = Controller::new(
            c.nodes,
            c.control,
            prepared.schedule,
            ReferenceSource::Program(reference),
        );
        let (bus, rig) =
            loopback::pair(prepared.loaded.rig.clone(), c.nodes, c.control.period_s()).unwrap();
        let (records, records_out) = rtrb::RingBuffer::<TimedRecord>::new(1 << 14);
        let (reconfigure_in, reconfigure) = rtrb::RingBuffer::<Reconfigure>::new(4);
        let (bus_health, bus_watch) = servod::run::bus_watch::channel(
            firmware_model::bus_health::PolicyConfig::DEFAULT,
            &[c.nodes.valve(), c.nodes.sensor()],
        );
        Fixture {
            controller,
            bus,
            _rig: rig,
            shared: Shared::default(),
            records,
            records_out,
            bus_health,
            _bus_watch: bus_watch,
            _reconfigure_in: reconfigure_in,
            reconfigure,
            control: c.control,
            schedule: prepared.schedule,
        }
    }

    fn run(&mut self, cycles: u64) {
        rt::run_loop(
            &mut self.bus,
            &mut self.controller,
            &settings(cycles),
            &self.shared,
            &mut self.records,
            &mut self.bus_health,
            &mut self.reconfigure,
            None,
        );
    }

    fn records(&mut self) -> Vec<TimedRecord> {
        std::iter::from_fn(|| self.records_out.pop().ok()).collect()
    }
}

#[test]
fn the_cycle_makes_no_heap_allocation_after_start() {
    let mut f = Fixture::new(Reference::single(Basic::Sine {
        amplitude_m: 0.002,
        frequency_hz: 5.0,
        at_s: 0.0,
    }));
    let handle = std::thread::spawn(move || {
        // Start-up (may allocate) until active, however long a loaded
        // machine takes; then count while the loop runs until it has been
        // active for 1000 cycles (the law's path, not only init's).
        for _ in 0..200 {
            if f.controller.state() == State::Active {
                break;
            }
            f.run(50);
        }
        let _ = f.records();
        let mut active = 0;
        for _ in 0..100 {
            if active >= 1000 {
                break;
            }
            COUNT_HERE.with(|c| c.set(true));
            f.run(250);
            COUNT_HERE.with(|c| c.set(false));
            active += f
                .records()
                .iter()
                .filter(|r| r.record.state == ControllerState::Active.raw())
                .count();
        }
        (f, active)
    });
    let (f, active) = handle.join().unwrap();
    assert!(
        active >= 1000,
        "the loop was active for {active} cycles only (state {:?})",
        f.controller.state()
    );
    assert_eq!(
        ALLOCATIONS.load(Ordering::Relaxed),
        0,
        "heap allocations in the real-time cycle"
    );
}

#[test]
fn sigterm_ramps_the_current_down_and_ends_disabled() {
    let mut f = Fixture::new(Reference::single(Basic::Step {
        amplitude_m: 0.002,
        at_s: 0.01,
    }));
    // Run until active (a loaded machine may take a few tries), then SIGTERM.
    for _ in 0..40 {
        f.run(50);
        if f.controller.state() == State::Active {
            break;
        }
    }
    assert_eq!(f.controller.state(), State::Active);
    let shutdown_cycle = f.controller.counters().cycles;
    f.shared.shutdown.store(true, Ordering::Relaxed);
    f.run(1000);
    assert!(f.shared.stopped.load(Ordering::Relaxed));
    let records = f.records();
    let last = records.last().unwrap();
    assert_eq!(last.record.state, ControllerState::Disabled.raw());
    assert_eq!(last.record.current_a, 0.0);
    // The ramp: in the k-th of N cycles after SIGTERM the law's current is
    // scaled by (1 − k/N), so |i_k| ≤ (1 − k/N) · (largest current the law
    // can command), and the ramp lasts N cycles before the disabled one.
    let law_max = f.schedule.spool_limit_m / f.schedule.gain_m_per_a + f.control.dither.amplitude_a;
    let expected = (f.control.ramp_down_s * f.control.loop_hz) as usize;
    let ramp: Vec<&TimedRecord> = records
        .iter()
        .filter(|r| {
            r.record.cycle >= shutdown_cycle && r.record.state == ControllerState::Hold.raw()
        })
        .collect();
    assert_eq!(
        ramp.len() + 1,
        expected,
        "ramp lasted {} cycles before the disabled one",
        ramp.len()
    );
    for (k, r) in ramp.iter().enumerate() {
        let bound = (1.0 - (k + 1) as f64 / expected as f64) * law_max;
        assert!(
            r.record.current_a.abs() <= bound + 1e-9,
            "cycle {k} of the ramp: |{}| A > {bound} A",
            r.record.current_a
        );
    }
}
