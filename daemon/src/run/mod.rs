//! `servod run`: the fixed-rate position loop over SocketCAN.
//!
//! Threads: the real-time loop ([`rt`]) owns the socket and the
//! controller; the supervisor (this module, on a current-thread tokio
//! runtime) owns everything else: signals, configuration reloads, gain
//! re-scheduling, the record file, logs and systemd. They share atomics and
//! two lock-free rings only.

pub mod bus;
pub mod config;
pub mod loopback;
pub mod reference_arg;
pub mod rt;
pub mod rt_sys;
pub mod socketcan_bus;
pub mod systemd;
pub mod telemetry;

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use firmware_model::control::config::ControlConfig;
use firmware_model::control::cycle::{Controller, ReferenceSource};
use firmware_model::control::schedule::{self, Schedule};
use firmware_model::protocol::bus_load::{bus_load, BusLoadParams};
use firmware_model::protocol::{ControllerState, EmcyCode};
use firmware_model::rig_file::RigFile;
use serde::Serialize;
use tracing::{error, info, warn};

use crate::run::bus::Bus;
use crate::run::config::Loaded;
use crate::run::reference_arg::ReferenceSpec;
use crate::run::rt::{Reconfigure, RtSettings, Shared, TimedRecord};
use crate::run::telemetry::{Percentiles, Telemetry, Tracking};

/// Arguments of `servod run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// CAN interface (default: `can.iface` of the config, else can0).
    #[arg(long, value_name = "IFACE")]
    pub iface: Option<String>,
    /// servod.toml (see servod.example.toml); default: built-in values and
    /// the Fig. 11 rig, matching hil-sim's defaults.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Rig file, overriding the config's `rig`.
    #[arg(long, value_name = "FILE")]
    pub rig: Option<PathBuf>,
    /// The reference: hold | bus | csv:FILE | step:A[@T] | ramp:V[@T] |
    /// sine:A:F[@T] | trapezoid:A:P:R[@T], parts joined with '+'
    /// (offsets in m from the position at activation; times in s).
    #[arg(
        long,
        value_name = "SPEC",
        default_value = "hold",
        allow_hyphen_values = true
    )]
    pub reference: String,
    /// Write one CSV row per cycle here.
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Stop (as on SIGTERM) after this many seconds.
    #[arg(long, value_name = "S")]
    pub duration_s: Option<f64>,
    /// Write the closing summary as JSON here.
    #[arg(long, value_name = "FILE")]
    pub summary_json: Option<PathBuf>,
    /// Logs to journald instead of stderr (falls back to stderr).
    #[arg(long)]
    pub journald: bool,
}

/// The schedule for `loaded` at `supply_pressure_pa` (measured) or nominal.
pub fn schedule_for(
    rig: &RigFile,
    control: &ControlConfig,
    supply_pressure_pa: Option<f64>,
) -> Result<Schedule> {
    let s = schedule::compute(
        &rig.hydraulics,
        &rig.pilot,
        control,
        supply_pressure_pa,
        &firmware_model::analysis::transfer_function::alpha_beta,
    );
    if !(s.kp.is_finite() && s.kp > 0.0) {
        bail!(
            "no gain schedule: alpha/beta of the dither at m Omega = {:.4} could not be computed; \
             change control.dither.amplitude_a or frequency_hz",
            s.m_omega
        );
    }
    Ok(s)
}

/// Refuses a loop rate whose frames exceed the bus-load limit.
pub fn check_bus_load(loaded: &Loaded) -> Result<firmware_model::protocol::bus_load::BusLoad> {
    let c = &loaded.config;
    let mut p = BusLoadParams::new(c.control.loop_hz, c.can.bitrate_bps);
    p.load_limit = c.can.bus_load_limit;
    p.controller_status_every = c.control.status_every_cycles;
    let load = bus_load(&p)?;
    if !load.within_limit {
        bail!(
            "control.loop_hz = {} Hz needs {:.1} % of the bus at {} bit/s in its worst cycle, above can.bus_load_limit = {:.0} %; \
             at most {:.0} Hz fits",
            c.control.loop_hz,
            load.load_fraction * 100.0,
            c.can.bitrate_bps,
            c.can.bus_load_limit * 100.0,
            load.max_loop_hz.floor()
        );
    }
    Ok(load)
}

/// Loop figures of a run.
#[derive(Debug, Clone, Serialize)]
pub struct LoopFigures {
    /// Cycles run.
    pub cycles: u64,
    /// Actual minus scheduled wake time.
    pub wakeup_latency_us: Percentiles,
    /// SYNC sent → last feedback frame received.
    pub receive_latency_us: Percentiles,
    /// Controller step + sends.
    pub compute_us: Percentiles,
    /// Cycles that ended after the next deadline.
    pub overruns: u64,
    /// Records the supervisor could not keep up with.
    pub records_lost: u64,
    /// SCHED_FIFO was in effect.
    pub sched_fifo: bool,
    /// mlockall was in effect.
    pub mlockall: bool,
}

/// What `servod run` prints when it ends.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Final state.
    pub final_state: String,
    /// Fault code (0: none).
    pub fault_code: u16,
    /// Loop figures.
    pub loop_figures: LoopFigures,
    /// Tracking error while active.
    pub tracking: Tracking,
    /// Scheduled gain, A/m.
    pub scheduled_gain_a_per_m: f64,
    /// K_v, 1/s.
    pub kv_per_s: f64,
    /// T_v, s.
    pub tv_s: f64,
    /// Dither mΩ (0: none).
    pub dither_m_omega: f64,
    /// Predicted closed-loop time constant, s.
    pub closed_loop_time_constant_s: f64,
    /// Counters by name.
    pub counters: Vec<(String, u64)>,
}

/// Everything a loop run needs, built before the thread starts.
pub struct Prepared {
    /// Config and rig.
    pub loaded: Loaded,
    /// The initial schedule.
    pub schedule: Schedule,
    /// The reference.
    pub reference: ReferenceSpec,
}

/// Loads, validates, schedules.
pub fn prepare(
    config: Option<&std::path::Path>,
    rig: Option<&std::path::Path>,
    reference: &str,
) -> Result<Prepared> {
    let loaded = config::load(config, rig)?;
    check_bus_load(&loaded)?;
    let schedule = schedule_for(&loaded.rig, &loaded.config.control, None)?;
    let reference = reference_arg::parse(reference, loaded.config.control.loop_hz)?;
    Ok(Prepared {
        loaded,
        schedule,
        reference,
    })
}

/// Starts the real-time thread on `bus`, supervises it until it stops, and
/// returns the summary. Shared by `servod run` and `servod bench loop`.
pub fn supervise<B: Bus + Send + 'static>(
    prepared: Prepared,
    bus: B,
    settings: RtSettings,
    record: Option<&std::path::Path>,
    duration_s: Option<f64>,
) -> Result<Summary> {
    let Prepared {
        loaded,
        schedule,
        reference,
    } = prepared;
    let control = loaded.config.control;
    let (source, table) = match reference {
        ReferenceSpec::Program(r) => (ReferenceSource::Program(r), None),
        ReferenceSpec::Bus => (ReferenceSource::Bus, None),
        ReferenceSpec::Table(t) => (ReferenceSource::External, Some(t)),
    };
    let mut controller = Controller::new(loaded.config.nodes, control, schedule, source);
    let shared = Arc::new(Shared::default());
    let (mut rec_tx, rec_rx) = rtrb::RingBuffer::<TimedRecord>::new(1 << 16);
    let (mut cfg_tx, mut cfg_rx) = rtrb::RingBuffer::<Reconfigure>::new(8);
    let mut telemetry = Telemetry::new(rec_rx, record)?;
    let rt_shared = shared.clone();
    let rt = std::thread::Builder::new()
        .name("servod-rt".into())
        .spawn(move || {
            let mut bus = bus;
            rt::setup_thread(&settings, &rt_shared);
            rt::run_loop(
                &mut bus,
                &mut controller,
                &settings,
                &rt_shared,
                &mut rec_tx,
                &mut cfg_rx,
                table.as_deref(),
            );
        })
        .context("starting the real-time thread")?;

    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the supervisor runtime")?;
    let mut current = schedule;
    let mut current_control = control;
    let mut rig = loaded.rig.clone();
    let started = Instant::now();
    runtime.block_on(async {
        use tokio::signal::unix::{signal, SignalKind};
        let mut sigterm = signal(SignalKind::terminate())?;
        let mut sigint = signal(SignalKind::interrupt())?;
        let mut sighup = signal(SignalKind::hangup())?;
        let mut sigusr1 = signal(SignalKind::user_defined1())?;
        let mut sigusr2 = signal(SignalKind::user_defined2())?;
        let mut tick = tokio::time::interval(Duration::from_millis(10));
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let mut sd = systemd::Systemd::new();
        let mut reported_rt = false;
        let mut last_status = Instant::now();
        loop {
            tokio::select! {
                _ = sigterm.recv() => { info!("SIGTERM: ramping the current down"); shared.shutdown.store(true, Ordering::Relaxed); sd.stopping(); }
                _ = sigint.recv() => { info!("SIGINT: ramping the current down"); shared.shutdown.store(true, Ordering::Relaxed); sd.stopping(); }
                _ = sigusr1.recv() => { print_counters(&shared, &telemetry); }
                _ = sigusr2.recv() => { info!("SIGUSR2: operator reset of the fault"); shared.reset.store(true, Ordering::Relaxed); }
                _ = sighup.recv() => {
                    match reload(&loaded, &current_control) {
                        Ok((new_control, new_schedule, new_rig)) => {
                            log_schedule("reload (SIGHUP)", &new_schedule);
                            if cfg_tx.push(Reconfigure { config: new_control, schedule: new_schedule }).is_ok() {
                                current = new_schedule;
                                current_control = new_control;
                                rig = new_rig;
                            }
                        }
                        Err(e) => error!("reload refused, keeping the running configuration: {e:#}"),
                    }
                }
                _ = tick.tick() => {}
            }
            if !reported_rt && shared.heartbeat.load(Ordering::Acquire) > 0 {
                reported_rt = true;
                report_realtime(&shared, &settings);
            }
            telemetry.drain(|old, new, r| {
                let name = |s: u8| ControllerState::from_raw(s).map_or("?", |s| ControllerState::ALL[s.raw() as usize].1);
                let fault = EmcyCode(shared.fault.load(Ordering::Relaxed) as u16);
                if new == ControllerState::Fault.raw() {
                    error!(cycle = r.record.cycle, fault = %format!("{:#06x} {}", fault.0, fault.name().unwrap_or("")), "state {} -> fault", old.map_or("-", name));
                } else {
                    info!(cycle = r.record.cycle, "state {} -> {}", old.map_or("-", name), name(new));
                }
                if new == ControllerState::Hold.raw() || new == ControllerState::Active.raw() {
                    sd.ready("ready: consistent feedback");
                }
            })?;
            sd.watchdog(shared.heartbeat.load(Ordering::Acquire));
            let plausible = |p: f64| p > rig.hydraulics.friction_n / rig.hydraulics.piston_area_m2;
            if let Some(measured) = shared.supply_pressure_pa().filter(|p| plausible(*p)) {
                if current.supply_drifted(measured, current_control.supply_drift_fraction) {
                    match schedule_for(&rig, &current_control, Some(measured)) {
                        Ok(s) => {
                            log_schedule(&format!("supply pressure {:.0} Pa (was {:.0} Pa)", measured, current.supply_pressure_pa), &s);
                            if cfg_tx.push(Reconfigure { config: current_control, schedule: s }).is_ok() {
                                current = s;
                            }
                        }
                        Err(e) => warn!("supply pressure {measured:.0} Pa: {e:#}"),
                    }
                }
            }
            if last_status.elapsed() >= Duration::from_secs(1) {
                last_status = Instant::now();
                let w = telemetry.wakeup();
                let state = ControllerState::from_raw(shared.state.load(Ordering::Relaxed)).map_or("?", |s| ControllerState::ALL[s.raw() as usize].1);
                sd.status(&format!(
                    "{state}; {} cycles, wake-up p99 {:.0} us, {} overruns, gain {:.3} A/m",
                    shared.counter("cycles"), w.p99, shared.counter("overruns"), current.gain_a_per_m
                ));
            }
            if let Some(d) = duration_s {
                if started.elapsed().as_secs_f64() >= d && !shared.shutdown.load(Ordering::Relaxed) {
                    info!("--duration-s {d} reached: ramping the current down");
                    shared.shutdown.store(true, Ordering::Relaxed);
                }
            }
            if shared.stopped.load(Ordering::Acquire) {
                break;
            }
        }
        anyhow::Ok(())
    })?;
    rt.join()
        .map_err(|_| anyhow::anyhow!("the real-time thread panicked"))?;
    telemetry.drain(|_, _, _| {})?;
    telemetry.flush()?;
    let state = ControllerState::from_raw(shared.state.load(Ordering::Relaxed))
        .map_or("?", |s| ControllerState::ALL[s.raw() as usize].1);
    Ok(Summary {
        final_state: state.into(),
        fault_code: shared.fault.load(Ordering::Relaxed) as u16,
        loop_figures: LoopFigures {
            cycles: shared.counter("cycles"),
            wakeup_latency_us: telemetry.wakeup(),
            receive_latency_us: telemetry.receive(),
            compute_us: telemetry.compute(),
            overruns: shared.counter("overruns"),
            records_lost: shared.records_lost.load(Ordering::Relaxed),
            sched_fifo: shared.fifo.load(Ordering::Relaxed) == 1,
            mlockall: shared.mlock.load(Ordering::Relaxed) == 1,
        },
        tracking: telemetry.tracking(),
        scheduled_gain_a_per_m: current.gain_a_per_m,
        kv_per_s: current.kv_per_s,
        tv_s: current.tv_s,
        dither_m_omega: current.m_omega,
        closed_loop_time_constant_s: current.closed_loop_time_constant_s,
        counters: rt::COUNTER_NAMES
            .iter()
            .map(|n| (n.to_string(), shared.counter(n)))
            .collect(),
    })
}

/// Re-reads the config (and its rig, or the `--rig` given at start):
/// the new control settings, their schedule and the rig that later
/// re-schedules (supply drift) must use.
fn reload(loaded: &Loaded, running: &ControlConfig) -> Result<(ControlConfig, Schedule, RigFile)> {
    let Some(path) = loaded.path.as_deref() else {
        bail!("servod was started without --config: nothing to reload");
    };
    let fresh = config::load(Some(path), loaded.rig_override.as_deref())?;
    if fresh.config.control.loop_hz != running.loop_hz {
        bail!(
            "control.loop_hz changed from {} to {}: the loop rate cannot change while running; restart servod",
            running.loop_hz,
            fresh.config.control.loop_hz
        );
    }
    let schedule = schedule_for(&fresh.rig, &fresh.config.control, None)?;
    Ok((fresh.config.control, schedule, fresh.rig))
}

fn log_schedule(why: &str, s: &Schedule) {
    info!(
        kv_per_s = s.kv_per_s,
        tv_s = s.tv_s,
        m_omega = s.m_omega,
        gain_a_per_m = s.gain_a_per_m,
        limited_by = ?s.limited_by,
        "new gain schedule: {why}"
    );
}

fn report_realtime(shared: &Shared, settings: &RtSettings) {
    let describe = |code: i32| match code {
        1 => "in effect".to_string(),
        0 => "not requested".to_string(),
        e => format!("FAILED: {}", std::io::Error::from_raw_os_error(-e)),
    };
    let fifo = shared.fifo.load(Ordering::Relaxed);
    let mlock = shared.mlock.load(Ordering::Relaxed);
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
    info!(
        sched_fifo = %describe(fifo),
        mlockall = %describe(mlock),
        pinned = %describe(shared.pinned.load(Ordering::Relaxed)),
        "real-time thread running"
    );
}

fn print_counters(shared: &Shared, telemetry: &Telemetry) {
    let w = telemetry.wakeup();
    let mut line = String::new();
    for n in rt::COUNTER_NAMES {
        line.push_str(&format!("{n}={} ", shared.counter(n)));
    }
    info!(
        "counters: {line}records_lost={} wakeup_us p50={:.1} p99={:.1} max={:.1}",
        shared.records_lost.load(Ordering::Relaxed),
        w.p50,
        w.p99,
        w.max
    );
}

/// `servod run`.
pub fn run(args: RunArgs) -> Result<()> {
    crate::logging::init(args.journald);
    let prepared = prepare(args.config.as_deref(), args.rig.as_deref(), &args.reference)?;
    let c = &prepared.loaded.config;
    let iface = args.iface.clone().unwrap_or_else(|| c.can.iface.clone());
    let settings = RtSettings {
        priority: (c.realtime.priority > 0).then_some(c.realtime.priority),
        cpu: c.realtime.cpu,
        lock_memory: c.realtime.lock_memory,
        receive_deadline_fraction: c.realtime.receive_deadline_fraction,
        max_cycles: None,
    };
    log_schedule("start", &prepared.schedule);
    let bus = socketcan_bus::SocketCanBus::open(&iface, &c.nodes)?;
    info!(iface, loop_hz = c.control.loop_hz, reference = %args.reference, "servod running");
    let summary = supervise(
        prepared,
        bus,
        settings,
        args.record.as_deref(),
        args.duration_s,
    )?;
    print_summary(&summary);
    if let Some(p) = &args.summary_json {
        std::fs::write(p, serde_json::to_string_pretty(&summary)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if summary.fault_code != 0 {
        warn!("servod stopped in fault {:#06x}", summary.fault_code);
    }
    Ok(())
}

/// Prints the closing summary.
pub fn print_summary(s: &Summary) {
    let l = &s.loop_figures;
    println!("servod summary");
    println!(
        "  final state            {} (fault code {:#06x})",
        s.final_state, s.fault_code
    );
    println!(
        "  cycles                 {} ({} overruns)",
        l.cycles, l.overruns
    );
    println!(
        "  wake-up latency, us    p50 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}",
        l.wakeup_latency_us.p50,
        l.wakeup_latency_us.p99,
        l.wakeup_latency_us.p999,
        l.wakeup_latency_us.max
    );
    println!(
        "  receive latency, us    p50 {:.1}  p99 {:.1}  max {:.1}",
        l.receive_latency_us.p50, l.receive_latency_us.p99, l.receive_latency_us.max
    );
    println!("  SCHED_FIFO / mlockall  {} / {}", l.sched_fifo, l.mlockall);
    println!(
        "  tracking error         rms {:.3} mm, max {:.3} mm over {} active cycles",
        s.tracking.rms_m * 1e3,
        s.tracking.max_abs_m * 1e3,
        s.tracking.samples
    );
    println!(
        "  schedule               gain {:.3} A/m, K_v {:.1} 1/s, T_v {:.3} ms, dither mOmega {:.3}, closed-loop tau {:.2} ms",
        s.scheduled_gain_a_per_m,
        s.kv_per_s,
        s.tv_s * 1e3,
        s.dither_m_omega,
        s.closed_loop_time_constant_s * 1e3
    );
}
