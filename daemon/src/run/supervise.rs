//! The supervisor: starts the real-time thread, then, on a current-thread
//! tokio runtime, turns signals and a 10 ms tick into work off the
//! real-time path: reloads, fault resets, state-change logs, the systemd
//! watchdog and status, re-scheduling on supply drift and on the model
//! estimate's drift ([`reschedule`]), and the stop after
//! `--duration-s`, and the control socket's requests ([`answer`]). It
//! talks to the loop through [`Shared`]'s atomics and the reconfigure ring
//! only.

mod answer;
mod describe;
mod reload;
mod reschedule;

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use firmware_model::control::config::ControlConfig;
use firmware_model::control::cycle::{Controller, ReferenceSource};
use firmware_model::control::schedule::Schedule;
use firmware_model::protocol::{ControllerState, EmcyCode};
use firmware_model::rig_file::RigFile;
use tokio::signal::unix::{signal, Signal, SignalKind};
use tracing::{error, info, warn};

use crate::control::server::{Call, ControlSocket};
use crate::control::subscriptions::Subscriptions;
use crate::metrics::http::MetricsEndpoint;
use crate::metrics::Metrics;
use crate::run::bus::Bus;
use crate::run::bus_watch::{self, BusReporter, BusWatch};
use crate::run::config::Loaded;
use crate::run::reference_arg::{Reach, ReferenceSpec};
use crate::run::rt::{self, Reconfigure, RtSettings, Shared, TimedRecord};
use crate::run::summary::Summary;
use crate::run::telemetry::Telemetry;
use crate::run::{log_schedule, Prepared};

/// How often the supervisor looks at the loop between signals.
const TICK: Duration = Duration::from_millis(10);
/// How often systemd's STATUS= line is refreshed.
const STATUS_EVERY: Duration = Duration::from_secs(1);

/// The name of a `controller_status.state` byte, for logs.
pub fn state_name(raw: u8) -> &'static str {
    ControllerState::from_raw(raw).map_or("?", ControllerState::name)
}

/// How an operator reaches the running loop besides signals.
#[derive(Debug, Clone, Default)]
pub struct Operator {
    /// The control socket to serve (none: no socket).
    pub control_socket: Option<PathBuf>,
    /// Where the socket's `record start` writes (none: it is refused).
    pub state_dir: Option<PathBuf>,
    /// The bus's name in the status and the metrics' `iface` label (the
    /// CAN interface, or `loopback`).
    pub bus_name: String,
    /// Serve Prometheus metrics at this address (none: no endpoint).
    pub metrics_listen: Option<std::net::SocketAddr>,
}

/// Starts the real-time thread on `bus`, supervises it until it stops, and
/// returns the summary. Shared by `servod run` and `servod bench loop`.
/// The caller makes the loop's `shared` atomics (servod run's NMT master
/// writes its node faults there); `prepared.operator`'s control socket is
/// served while it runs.
pub fn supervise<B: Bus + Send + 'static>(
    shared: Arc<Shared>,
    prepared: Prepared,
    bus: B,
    settings: RtSettings,
    record: Option<&std::path::Path>,
    duration_s: Option<f64>,
) -> Result<Summary> {
    let (records_tx, records_rx) = rtrb::RingBuffer::<TimedRecord>::new(1 << 16);
    let (reconfigure_tx, reconfigure_rx) = rtrb::RingBuffer::<Reconfigure>::new(8);
    let model = reschedule::tracker(
        &prepared.loaded.config.model_tracking,
        &prepared.loaded.config.control,
        &prepared.schedule,
    );
    let mut telemetry = Telemetry::new(records_rx, record, model)?;
    describe::describe_run(
        &mut telemetry,
        &prepared.loaded,
        &prepared.schedule,
        &prepared.reference_text,
    )?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the supervisor runtime")?;
    // Bound before the loop starts, so that a socket that cannot be served
    // stops servod before any current flows.
    let nodes = [
        prepared.loaded.config.nodes.valve(),
        prepared.loaded.config.nodes.sensor(),
    ];
    let (control, metrics) = {
        let _runtime = runtime.enter();
        let control = prepared
            .operator
            .control_socket
            .as_deref()
            .map(ControlSocket::bind)
            .transpose()?;
        let metrics = prepared
            .operator
            .metrics_listen
            .map(|addr| {
                let metrics = Metrics::new(&prepared.operator.bus_name, nodes);
                MetricsEndpoint::bind(addr, metrics.handle()).map(|e| (metrics, e))
            })
            .transpose()?;
        (control, metrics)
    };
    let Prepared {
        loaded,
        schedule,
        reference,
        reference_text,
        operator,
    } = prepared;
    let reach = reference.reach();
    // The frame channel's socket opens before the loop sends its first
    // frame.
    let frames_iface = bus.can_interface().map(str::to_string);
    if let Some(iface) = &frames_iface {
        telemetry.record_frames(iface)?;
    }
    let (reporter, watch) = bus_watch::channel(loaded.config.can.policy(), &nodes);
    let watch = watch.on(bus.iface(), loaded.config.canopen.manage);
    if let Some(cpu) = settings.cpu {
        keep_others_off(cpu, &shared);
    }
    let rt = spawn_loop(
        bus,
        controller_for(&loaded, schedule, &reference),
        reference,
        settings,
        shared.clone(),
        records_tx,
        reporter,
        reconfigure_rx,
    )?;
    let mut supervisor = Supervisor {
        bus: watch,
        running: Running {
            control: loaded.config.control,
            schedule,
            rig: loaded.rig.clone(),
        },
        loaded,
        reach,
        reference_text,
        operator,
        subscriptions: Subscriptions::default(),
        metrics,
        last_metrics: Instant::now(),
        shared,
        settings,
        telemetry,
        reconfigure: reconfigure_tx,
        systemd: crate::run::systemd::Systemd::new(),
        reported_realtime: false,
        last_status: Instant::now(),
        started: Instant::now(),
        duration_s,
        model_drifted: false,
        frames_iface,
    };
    let supervised = runtime.block_on(supervisor.run(control));
    if supervised.is_err() {
        // The supervisor cannot go on (e.g. the record file's disk is
        // full): the loop still ramps the current down before servod ends.
        supervisor.stop();
    }
    rt.join()
        .map_err(|_| anyhow::anyhow!("the real-time thread panicked"))?;
    supervised?;
    supervisor.finish()
}

fn controller_for(loaded: &Loaded, schedule: Schedule, reference: &ReferenceSpec) -> Controller {
    let source = match reference {
        ReferenceSpec::Program(r) => ReferenceSource::Program(*r),
        ReferenceSpec::Bus => ReferenceSource::Bus,
        ReferenceSpec::Trajectory(_) => ReferenceSource::External,
    };
    Controller::new(loaded.config.nodes, loaded.config.control, schedule, source)
        .with_fd(loaded.config.can.fd)
}

#[allow(clippy::too_many_arguments)]
fn spawn_loop<B: Bus + Send + 'static>(
    mut bus: B,
    mut controller: Controller,
    reference: ReferenceSpec,
    settings: RtSettings,
    shared: Arc<Shared>,
    mut records: rtrb::Producer<TimedRecord>,
    mut reporter: BusReporter,
    mut reconfigure: rtrb::Consumer<Reconfigure>,
) -> Result<JoinHandle<()>> {
    let trajectory = match reference {
        ReferenceSpec::Trajectory(t) => Some(t),
        ReferenceSpec::Program(_) | ReferenceSpec::Bus => None,
    };
    std::thread::Builder::new()
        .name("servod-rt".into())
        .spawn(move || {
            rt::setup_thread(&settings, &shared);
            rt::run_loop(
                &mut bus,
                &mut controller,
                &settings,
                &shared,
                &mut records,
                &mut reporter,
                &mut reconfigure,
                trajectory.as_ref(),
            );
        })
        .context("starting the real-time thread")
}

/// What wakes the supervisor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Event {
    /// SIGTERM or SIGINT: ramp down and stop.
    Stop(&'static str),
    /// SIGHUP: reload the config.
    Reload,
    /// SIGUSR1: log the counters.
    LogCounters,
    /// SIGUSR2: operator reset of a fault.
    Reset,
    /// Nothing but time passing.
    Tick,
}

struct Signals {
    terminate: Signal,
    interrupt: Signal,
    hangup: Signal,
    user1: Signal,
    user2: Signal,
    tick: tokio::time::Interval,
}

impl Signals {
    fn install() -> Result<Signals> {
        let on = |kind: SignalKind| signal(kind).context("installing a signal handler");
        let mut tick = tokio::time::interval(TICK);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        Ok(Signals {
            terminate: on(SignalKind::terminate())?,
            interrupt: on(SignalKind::interrupt())?,
            hangup: on(SignalKind::hangup())?,
            user1: on(SignalKind::user_defined1())?,
            user2: on(SignalKind::user_defined2())?,
            tick,
        })
    }

    async fn next(&mut self) -> Event {
        tokio::select! {
            _ = self.terminate.recv() => Event::Stop("SIGTERM"),
            _ = self.interrupt.recv() => Event::Stop("SIGINT"),
            _ = self.hangup.recv() => Event::Reload,
            _ = self.user1.recv() => Event::LogCounters,
            _ = self.user2.recv() => Event::Reset,
            _ = self.tick.tick() => Event::Tick,
        }
    }
}

/// The configuration the loop runs with now.
struct Running {
    control: ControlConfig,
    schedule: Schedule,
    /// The rig that supply-drift re-schedules use (the reloaded one).
    rig: RigFile,
}

struct Supervisor {
    /// The error frames and receive drops, classified.
    bus: BusWatch,
    loaded: Loaded,
    /// How far the running reference goes, for reloads to check.
    reach: Reach,
    /// The running reference as given (`--reference` or the socket).
    reference_text: String,
    operator: Operator,
    subscriptions: Subscriptions,
    /// The Prometheus registry and its endpoint, when asked for.
    metrics: Option<(Metrics, MetricsEndpoint)>,
    last_metrics: Instant,
    running: Running,
    shared: Arc<Shared>,
    settings: RtSettings,
    telemetry: Telemetry,
    reconfigure: rtrb::Producer<Reconfigure>,
    systemd: crate::run::systemd::Systemd,
    reported_realtime: bool,
    last_status: Instant,
    started: Instant,
    duration_s: Option<f64>,
    /// The model estimate differs from the running schedule (logged once).
    model_drifted: bool,
    /// The CAN interface whose frames an MCAP record carries (none on
    /// the loopback).
    frames_iface: Option<String>,
}

impl Supervisor {
    /// Until the loop stops: signals, ticks and the `control` socket's
    /// requests, each answered at once.
    async fn run(&mut self, mut control: Option<ControlSocket>) -> Result<()> {
        let mut signals = Signals::install()?;
        loop {
            tokio::select! {
                event = signals.next() => self.handle(event),
                Some(call) = next_call(&mut control) => self.answer(call),
            }
            self.look_at_the_loop()?;
            if self.shared.stopped.load(Ordering::Acquire) {
                return Ok(());
            }
        }
    }

    fn handle(&mut self, event: Event) {
        match event {
            Event::Stop(signal) => {
                info!("{signal}: ramping the current down");
                self.stop();
            }
            Event::Reload => self.reload(),
            Event::LogCounters => self.log_counters(),
            Event::Reset => {
                info!("SIGUSR2: operator reset of the fault");
                let _ = self.request_reset();
            }
            Event::Tick => {}
        }
    }

    /// The periodic work, after every event.
    fn look_at_the_loop(&mut self) -> Result<()> {
        if !self.reported_realtime && self.shared.heartbeat.load(Ordering::Acquire) > 0 {
            self.reported_realtime = true;
            report_realtime(&self.shared, &self.settings);
        }
        self.drain_records()?;
        self.bus.drain(&self.shared);
        if let Some(why) = self.bus.refusal() {
            anyhow::bail!("{why}; the loop does not start");
        }
        self.systemd
            .watchdog(self.shared.heartbeat.load(Ordering::Acquire));
        self.reschedule_on_supply_drift();
        self.check_model_drift();
        self.update_metrics();
        if self.last_status.elapsed() >= STATUS_EVERY {
            self.last_status = Instant::now();
            self.publish_status();
        }
        self.stop_after_duration();
        Ok(())
    }

    fn stop(&mut self) {
        self.shared.shutdown.store(true, Ordering::Relaxed);
        self.systemd.stopping();
    }

    fn stop_after_duration(&mut self) {
        let Some(d) = self.duration_s else {
            return;
        };
        if self.started.elapsed().as_secs_f64() >= d
            && !self.shared.shutdown.load(Ordering::Relaxed)
        {
            info!("--duration-s {d} reached: ramping the current down");
            self.shared.shutdown.store(true, Ordering::Relaxed);
        }
    }

    /// Hands a new configuration to the loop; `false` (with a warning) when
    /// its ring is full, i.e. the loop has not taken the earlier ones.
    fn install(&mut self, config: ControlConfig, schedule: Schedule) -> bool {
        let taken = self
            .reconfigure
            .push(Reconfigure::Control { config, schedule })
            .is_ok();
        if !taken {
            warn!("the loop has not taken the earlier configurations yet; this one is dropped");
        }
        taken
    }

    fn reload(&mut self) {
        match reload::reload(&self.loaded, &self.running.control, &self.reach) {
            Ok((control, schedule, rig)) => {
                log_schedule("reload (SIGHUP)", &schedule);
                if self.install(control, schedule) {
                    self.running = Running {
                        control,
                        schedule,
                        rig,
                    };
                }
            }
            Err(e) => error!("reload refused, keeping the running configuration: {e:#}"),
        }
    }

    /// The records off the ring: state-change logs, readiness, the
    /// record file, and the subscriptions' status lines.
    fn drain_records(&mut self) -> Result<()> {
        let shared = &self.shared;
        let subscriptions = &mut self.subscriptions;
        let metrics = self.metrics.as_ref().map(|(m, _)| m);
        let mut due = Vec::new();
        let mut became_ready = false;
        self.telemetry.drain(|r, change| {
            subscriptions.due(r.record.cycle, |i| due.push((i, *r)));
            if let Some(m) = metrics {
                m.observe(r);
            }
            let Some(old) = change else {
                return;
            };
            let new = r.record.state;
            let old = old.map_or("-", state_name);
            if new == ControllerState::Fault.raw() {
                let fault = EmcyCode(shared.fault.load(Ordering::Relaxed) as u16);
                let fault = format!("{:#06x} {}", fault.0, fault.name().unwrap_or(""));
                error!(cycle = r.record.cycle, fault = %fault, "state {old} -> fault");
            } else {
                info!(cycle = r.record.cycle, "state {old} -> {}", state_name(new));
            }
            became_ready |=
                new == ControllerState::Hold.raw() || new == ControllerState::Active.raw();
        })?;
        if became_ready {
            // READY=1 after the first consistent feedback, with the same
            // STATUS= line as every later one.
            self.systemd.ready(&self.status_now().one_line());
        }
        self.send_subscriptions(&due);
        Ok(())
    }

    /// STATUS=: the line `servod ctl status` prints first.
    fn publish_status(&self) {
        self.systemd.status(&self.status_now().one_line());
    }

    fn log_counters(&self) {
        let w = self.telemetry.wakeup();
        info!(
            "counters: {} records_lost={} wakeup_us p50={:.1} p99={:.1} max={:.1}",
            self.shared.counters.snapshot().log_line(),
            self.shared.records_lost.load(Ordering::Relaxed),
            w.p50,
            w.p99,
            w.max
        );
    }

    /// After the loop stopped: the last records, the file flushed, the
    /// summary.
    fn finish(mut self) -> Result<Summary> {
        self.telemetry.drain(|_, _| {})?;
        // Closes the record (an MCAP file gets its summary and index).
        self.telemetry.stop_record()?;
        self.bus.drain(&self.shared);
        let model = self.model_figures();
        Ok(Summary::collect(
            &self.shared,
            &self.telemetry,
            &self.running.schedule,
            self.bus.summary(),
            model,
        ))
    }
}

/// The next call of the control socket, if there is one (else never).
async fn next_call(control: &mut Option<ControlSocket>) -> Option<Call> {
    match control {
        Some(socket) => socket.next().await,
        None => std::future::pending().await,
    }
}

/// Before the loop starts on `cpu`: every thread of servod so far (the
/// supervisor, the NMT master, the frame recorder, the loopback's rig) is
/// kept off `cpu`, and those started later inherit it; the loop, started
/// next, pins itself there. Logged here, the outcome in `shared`.
fn keep_others_off(cpu: usize, shared: &Shared) {
    let code = match crate::run::rt_sys::keep_threads_off_cpu(cpu) {
        Ok(moved) => {
            info!("servod's other threads ({moved}) kept off CPU {cpu}, the loop's");
            1
        }
        Err(e) => {
            warn!(
                "keeping servod's other threads off CPU {cpu}, the loop's: {e}; \
                 their system calls may delay the loop's wake-ups there"
            );
            -e.raw_os_error().unwrap_or(libc::EINVAL)
        }
    };
    shared.others_off_cpu.store(code, Ordering::Relaxed);
}

/// Logs how the real-time thread runs: a WARN for each setting that was
/// asked for and failed (SCHED_FIFO, mlockall, the CPU pin), then one INFO.
fn report_realtime(shared: &Shared, settings: &RtSettings) {
    let describe = |code: i32| match code {
        1 => "in effect".to_string(),
        0 => "not requested".to_string(),
        e => format!("FAILED: {}", std::io::Error::from_raw_os_error(-e)),
    };
    let fifo = shared.fifo.load(Ordering::Relaxed);
    let mlock = shared.mlock.load(Ordering::Relaxed);
    let pinned = shared.pinned.load(Ordering::Relaxed);
    if settings.priority.is_some() && fifo != 1 {
        warn!(
            "SCHED_FIFO priority {:?} {}: the loop runs under the normal scheduler (grant CAP_SYS_NICE or LimitRTPRIO=); \
             latency figures are still recorded",
            settings.priority,
            describe(fifo)
        );
    }
    if settings.lock_memory && mlock != 1 {
        warn!(
            "mlockall {} (grant LimitMEMLOCK=infinity); page faults may delay the loop",
            describe(mlock)
        );
    }
    if let Some(cpu) = settings.cpu.filter(|_| pinned != 1) {
        warn!(
            "pinning the loop thread to CPU {cpu} {}: it runs on any CPU \
             (is the CPU online and in the service's CPUAffinity=/cpuset?)",
            describe(pinned)
        );
    }
    info!(
        sched_fifo = %describe(fifo),
        mlockall = %describe(mlock),
        pinned = %describe(pinned),
        "real-time thread running"
    );
}
