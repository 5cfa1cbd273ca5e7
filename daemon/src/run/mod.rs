//! `servod run`: the fixed-rate position loop over SocketCAN.
//!
//! Threads: the real-time loop ([`rt`]) owns the socket and the
//! controller; the supervisor ([`supervise()`], on a current-thread tokio
//! runtime) owns everything else: signals, configuration reloads, gain
//! re-scheduling, the record file, logs and systemd. They share atomics and
//! two lock-free rings only. This module parses the arguments, checks
//! everything before the socket opens, and computes the schedules.

pub mod bus;
pub mod bus_watch;
pub mod can_link;
pub mod config;
pub mod counters;
pub mod frame_recorder;
pub mod heartbeats;
pub mod loopback;
pub mod mcap_record;
pub mod outputs;
pub mod reference_arg;
pub mod rt;
pub mod rt_sys;
pub mod socketcan_bus;
pub mod summary;
pub mod supervise;
pub mod systemd;
pub mod telemetry;
pub mod trajectory;

pub use summary::{LoopFigures, Summary};
pub use supervise::{supervise, Operator};

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use firmware_model::control::config::ControlConfig;
use firmware_model::control::schedule::{self, Schedule};
use firmware_model::protocol::bus_load::{bus_load, BusLoadParams};
use firmware_model::readable::Readable;
use firmware_model::rig_file::RigFile;
use tracing::{info, warn};

use crate::analyze::positive_number;
use crate::run::config::Loaded;
use crate::run::reference_arg::{Limits, ReferenceSpec};
use crate::run::rt::RtSettings;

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
    /// Stop (as on SIGTERM) after this many seconds (a finite number > 0).
    #[arg(long, value_name = "S", allow_negative_numbers = true, value_parser = positive_number)]
    pub duration_s: Option<f64>,
    /// Write the closing summary as JSON here.
    #[arg(long, value_name = "FILE")]
    pub summary_json: Option<PathBuf>,
    /// Logs to journald instead of stderr (falls back to stderr).
    #[arg(long)]
    pub journald: bool,
    /// Serve the control socket (JSON lines, see `servod ctl`) at this
    /// path, mode 0660; overrides the config's `control_socket.path`. The
    /// systemd unit uses /run/servod/control.sock.
    #[arg(long, value_name = "PATH")]
    pub control_socket: Option<PathBuf>,
    /// Serve Prometheus metrics at http://ADDR:PORT/metrics (e.g.
    /// 127.0.0.1:9464); overrides the config's `metrics.listen`. Off by
    /// default.
    #[arg(long, value_name = "ADDR:PORT")]
    pub metrics_listen: Option<std::net::SocketAddr>,
    /// Directory for the control socket's `record start` files (default:
    /// $STATE_DIRECTORY, which systemd's StateDirectory= sets; without
    /// either, `record start` is refused).
    #[arg(long, value_name = "DIR")]
    pub state_dir: Option<PathBuf>,
    /// Close the loop over an in-process loopback to hil-sim's simulated
    /// valve and sensor node instead of CAN: servod, its control socket
    /// and its tools on a machine without a bus. No NMT master.
    #[arg(long, conflicts_with = "iface")]
    pub loopback: bool,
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
    let mut p = match (c.can.fd, c.can.data_bitrate_bps) {
        (true, Some(data)) => BusLoadParams::fd(c.control.loop_hz, c.can.bitrate_bps, data),
        _ => BusLoadParams::new(c.control.loop_hz, c.can.bitrate_bps),
    };
    p.load_limit = c.can.bus_load_limit;
    p.controller_status_every = c.control.status_every_cycles;
    let load = bus_load(&p)?;
    if !load.within_limit {
        let bus = match p.data_bitrate_bps {
            Some(data) => format!(
                "CAN FD at {} bit/s arbitration and {data} bit/s data",
                c.can.bitrate_bps
            ),
            None => format!(
                "{} bit/s (classic CAN; `can.fd = true` allows more)",
                c.can.bitrate_bps
            ),
        };
        bail!(
            "control.loop_hz = {} Hz needs {:.1} % of the bus on {bus} in its worst cycle, above can.bus_load_limit = {:.0} %; \
             at most {:.0} Hz fits",
            c.control.loop_hz,
            load.load_fraction * 100.0,
            c.can.bus_load_limit * 100.0,
            load.max_loop_hz.floor()
        );
    }
    Ok(load)
}

/// Everything a loop run needs, built before the thread starts.
pub struct Prepared {
    /// Config and rig.
    pub loaded: Loaded,
    /// The initial schedule.
    pub schedule: Schedule,
    /// The reference.
    pub reference: ReferenceSpec,
    /// The reference as given.
    pub reference_text: String,
    /// How an operator reaches the loop besides signals: the control
    /// socket (none from [`prepare`]; `servod run` sets it from its flags).
    pub operator: Operator,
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
    let limits = Limits::of(&loaded.config.control, &loaded.rig);
    let reference_text = reference;
    let reference = reference_arg::parse(reference, &limits)?;
    Ok(Prepared {
        loaded,
        schedule,
        reference,
        reference_text: reference_text.trim().to_string(),
        operator: Operator::default(),
    })
}

/// A number in an error message (see [`Readable`]).
pub fn shown(v: f64) -> String {
    Readable(v).to_string()
}

/// Logs a new gain schedule and why it was made.
pub fn log_schedule(why: &str, s: &Schedule) {
    info!(
        kv_per_s = s.kv_per_s,
        tv_s = s.tv_s,
        m_omega = s.m_omega,
        gain_a_per_m = s.gain_a_per_m,
        limited_by = ?s.limited_by,
        "new gain schedule: {why}"
    );
}

/// `--record` and `--summary-json` against each other and the files read.
fn check_outputs(args: &RunArgs, loaded: &Loaded) -> Result<()> {
    let config_rig = loaded.config.rig.as_ref().map(|rig| {
        let dir = args.config.as_deref().and_then(std::path::Path::parent);
        dir.map_or(rig.clone(), |d| d.join(rig))
    });
    let csv = args
        .reference
        .trim()
        .strip_prefix("csv:")
        .map(PathBuf::from);
    let mut inputs = Vec::new();
    let named = [
        ("--config", args.config.as_ref()),
        ("--rig", args.rig.as_ref()),
        ("the config's rig", config_rig.as_ref()),
        ("--reference csv:", csv.as_ref()),
    ];
    for (flag, path) in named {
        if let Some(p) = path {
            inputs.push((flag, p.as_path()));
        }
    }
    let mut written = Vec::new();
    if let Some(p) = &args.record {
        written.push(("--record", p.as_path()));
    }
    if let Some(p) = &args.summary_json {
        written.push(("--summary-json", p.as_path()));
    }
    outputs::check(&written, &inputs)
}

/// `servod run`.
pub fn run(args: RunArgs) -> Result<()> {
    crate::logging::init(args.journald);
    let mut prepared = prepare(args.config.as_deref(), args.rig.as_deref(), &args.reference)?;
    if args.loopback {
        // The in-process nodes start themselves: no NMT master (nor a
        // re-boot of the nodes after a bus-off) on the loopback.
        prepared.loaded.config.canopen.manage = false;
    }
    let c = &prepared.loaded.config;
    let iface = match &args.iface {
        Some(name) => config::check_iface_name(name).context("--iface")?,
        None => c.can.iface.clone(),
    };
    let settings = RtSettings {
        priority: (c.realtime.priority > 0).then_some(c.realtime.priority),
        cpu: c.realtime.cpu,
        lock_memory: c.realtime.lock_memory,
        receive_deadline_fraction: c.realtime.receive_deadline_fraction,
        max_cycles: None,
    };
    check_outputs(&args, &prepared.loaded)?;
    prepared.operator = Operator {
        control_socket: args
            .control_socket
            .clone()
            .or_else(|| c.control_socket.path.clone()),
        state_dir: state_dir(args.state_dir.as_deref())?,
        metrics_listen: args.metrics_listen.or(c.metrics.listen),
        bus_name: if args.loopback {
            "loopback".into()
        } else {
            iface.clone()
        },
    };
    log_schedule("start", &prepared.schedule);
    let shared = std::sync::Arc::new(rt::Shared::default());
    let record = args.record.as_deref();
    // Held until the run ends; opened here, never on the real-time thread.
    let _latency = rt_sys::hold_cpu_dma_latency(c.realtime.cpu_dma_latency_request_us());
    let summary = if args.loopback {
        let (bus, rig) = loopback::pair_in_mode(
            prepared.loaded.rig.clone(),
            c.nodes,
            c.control.period_s(),
            c.can.fd,
        )?;
        if c.realtime.priority > 0 {
            rig.raise_below(c.realtime.priority);
        }
        info!(loop_hz = c.control.loop_hz, reference = %args.reference, "servod running on the loopback to the simulated rig");
        let summary = supervise(shared, prepared, bus, settings, record, args.duration_s);
        drop(rig);
        summary?
    } else {
        // The interface as the kernel describes it: a controller at another
        // bit rate is refused; on vcan there is nothing to check (said once).
        can_link::check(&iface, c.can.bitrate_bps)?;
        // The nodes booted, checked, configured and started before the first SYNC.
        let mut master = crate::canopen::master::Master::boot(&iface, &c.canopen, &c.nodes)?;
        let bus = socketcan_bus::SocketCanBus::open(&iface, &c.nodes, c.can.fd)?;
        info!(iface, loop_hz = c.control.loop_hz, reference = %args.reference, "servod running");
        if let Some(m) = &mut master {
            m.watch(shared.clone())?;
        }
        let summary = supervise(shared, prepared, bus, settings, record, args.duration_s);
        if let Some(m) = master {
            m.finish()?;
        }
        summary?
    };
    summary.print();
    if let Some(p) = &args.summary_json {
        std::fs::write(p, serde_json::to_string_pretty(&summary)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if summary.fault_code != 0 {
        warn!("servod stopped in fault {:#06x}", summary.fault_code);
    }
    Ok(())
}

/// Where the control socket's `record start` writes: `--state-dir`, else
/// the first of systemd's `$STATE_DIRECTORY` (StateDirectory=); it must be
/// a directory.
fn state_dir(flag: Option<&std::path::Path>) -> Result<Option<PathBuf>> {
    let (dir, from) = match flag {
        Some(d) => (d.to_path_buf(), "--state-dir"),
        None => match std::env::var_os("STATE_DIRECTORY") {
            Some(v) if !v.is_empty() => {
                let first = v
                    .to_string_lossy()
                    .split(':')
                    .next()
                    .unwrap_or_default()
                    .to_string();
                (PathBuf::from(first), "$STATE_DIRECTORY")
            }
            _ => return Ok(None),
        },
    };
    if !dir.is_dir() {
        bail!(
            "{from} {}: not a directory (the control socket's records go there)",
            dir.display()
        );
    }
    Ok(Some(dir))
}
