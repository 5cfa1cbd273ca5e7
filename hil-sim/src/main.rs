//! `hil-sim`: the binary, a thin shell over the `hil_sim` library. See
//! `hil-sim --help` and docs/hil-sim.md.

mod bench;
mod can;
mod cli;
mod progress;
mod rig_load;

use std::io::Write;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use firmware_model::protocol::NodeIds;
use hil_sim::experiment::{self, Drive, ExperimentConfig, MeasuredPoint};
use hil_sim::faults::FaultLayer;
use hil_sim::node::{Clock, FaultReset, NmtStartup, Node, NodeConfig};
use serde_json::json;

use crate::cli::{
    BenchArgs, Cli, ClockArg, Command, DriveArg, Experiment, FaultResetArg, FrequencyResponseArgs,
    NmtArg, RunArgs,
};

fn main() -> ExitCode {
    init_logging();
    let cli = Cli::parse_args();
    let result = match cli.command {
        None => run_nodes(&cli.run),
        Some(Command::Experiment {
            which: Experiment::FrequencyResponse(args),
        }) => frequency_response(&args),
        Some(Command::Bench(args)) => bench_command(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            if is_broken_pipe(&e) {
                return ExitCode::SUCCESS;
            }
            eprintln!("hil-sim: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn init_logging() {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    use std::io::IsTerminal;
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .init();
}

fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

fn run_nodes(args: &RunArgs) -> Result<()> {
    // clap requires --iface unless a subcommand is given.
    let Some(iface) = args.iface.clone() else {
        bail!("--iface IFACE is required (see hil-sim --help)");
    };
    let (file, faults) =
        rig_load::load_with_faults(args.rig.as_deref(), args.fidelity.map(Into::into))?;
    let faults = args.faults.apply(faults);
    faults.validate().context("the fault options")?;
    faults
        .validate_for(&file.hydraulics)
        .context("the fault options")?;
    let nodes = NodeIds::new(args.controller_node, args.valve_node, args.sensor_node)
        .context("the node ids")?;
    let config = NodeConfig {
        nodes,
        clock: match args.clock {
            ClockArg::Wall => Clock::Wall,
            ClockArg::Sync => Clock::Sync {
                period_s: args.sync_period_us as f64 * 1e-6,
            },
        },
        command_timeout_s: args.command_timeout_ms * 1e-3,
        heartbeat_period: Duration::from_millis(args.heartbeat_ms),
        fault_reset: match args.fault_reset {
            FaultResetArg::Command => FaultReset::Command,
            FaultResetArg::Auto => FaultReset::Auto,
        },
        nmt: match args.nmt {
            NmtArg::AutoStart => NmtStartup::AutoStart,
            NmtArg::PreOperational => NmtStartup::PreOperational,
        },
        fd: args.fd,
    };
    let node = Node::new(config, &file, Duration::ZERO).context("building the nodes")?;
    if let Some(timeout_syncs) = node.timeout_syncs() {
        tracing::info!(
            timeout_syncs,
            "--clock sync: the receive timeout counts SYNC periods"
        );
    }
    if faults.any() {
        tracing::info!(?faults, "fault injection configured");
    }
    let faults = FaultLayer::new(faults, nodes);
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&stop))
            .context("installing the signal handlers")?;
    }
    if let (Some(record), Some(rig)) = (&args.record, &args.rig) {
        // The rig exists (it was read); a record that does not exist yet
        // cannot be it.
        if record.canonicalize().ok() == Some(rig.canonicalize()?) {
            bail!(
                "--record {} is the same file as --rig {}: hil-sim would overwrite it",
                record.display(),
                rig.display()
            );
        }
    }
    // The value parser bounds it (MAX_DURATION_S).
    let duration = args.duration_s.map(Duration::from_secs_f64);
    can::Shell {
        iface,
        record: args.record.clone(),
        duration,
    }
    .run(node, faults, stop)
}

fn frequency_response(args: &FrequencyResponseArgs) -> Result<()> {
    if args.m_omega.is_empty() {
        bail!("--m-omega needs at least one value");
    }
    let file = rig_load::load(args.rig.as_deref(), args.fidelity.map(Into::into))?;
    if file.hydraulics.static_load_n != 0.0 {
        tracing::warn!(
            static_load_n = file.hydraulics.static_load_n,
            "the analytic gain is for no static load; with one the piston drifts and the \
             comparison does not hold"
        );
    }
    let config = ExperimentConfig {
        drive: match args.drive {
            DriveArg::Override => Drive::Override,
            DriveArg::Current => Drive::Current,
        },
        settle_periods: args.settle_periods,
        measure_periods: args.measure_periods,
        samples_per_period: args.samples_per_period,
        ..ExperimentConfig::default()
    };
    let fidelity = experiment::fidelity_name(file.plant.fidelity);
    let drive = match config.drive {
        Drive::Override => "override",
        Drive::Current => "current",
    };
    let total = args.m_omega.len();
    let start = Instant::now();
    let mut points: Vec<MeasuredPoint> = Vec::with_capacity(total);
    let bar = progress::bar(args.quiet, "periods");
    for (i, &m_omega) in args.m_omega.iter().enumerate() {
        let t0 = Instant::now();
        bar.set_message(format!("[{}/{total}] m_omega = {m_omega}", i + 1));
        let p = experiment::measure_point_with_progress(&file, m_omega, &config, |done, all| {
            bar.set_length(all);
            bar.set_position(done);
        })
        .with_context(|| format!("measuring m_omega = {}", cli::shown(m_omega)))?;
        if !args.quiet {
            bar.suspend(|| {
                eprintln!(
                "[{}/{total}] m_omega = {m_omega}: {:.2} Hz, measured q1 = {:.5}, analytic {:.5} \
                 (rel. diff {:+.2e}), {} periods settled, {:.2} s",
                i + 1,
                p.frequency_hz,
                p.measured_gain,
                p.analytic_gain,
                p.relative_difference(),
                p.settle_periods,
                t0.elapsed().as_secs_f64()
            )
            });
            if p.stroke_lengthened {
                bar.suspend(|| {
                    eprintln!(
                        "      the excursion needs a longer piston: stroke {:.1} mm used for this point",
                        p.piston_stroke_m * 1e3
                    )
                });
            }
        }
        points.push(p);
    }
    bar.finish_and_clear();
    if !args.quiet {
        eprintln!("done in {:.2} s", start.elapsed().as_secs_f64());
    }
    let mut out = std::io::stdout().lock();
    if args.json {
        let value = json!({
            "fidelity": fidelity,
            "drive": drive,
            "points": points.iter().map(|p| json!({
                "m_omega": p.m_omega,
                "measured_gain": p.measured_gain,
                "analytic_gain": p.analytic_gain,
                "relative_difference": p.relative_difference(),
                "frequency_hz": p.frequency_hz,
                "measured_phase_deg": p.measured_phase_rad.to_degrees(),
                "analytic_phase_deg": p.analytic_phase_rad.to_degrees(),
                "piston_stroke_m": p.piston_stroke_m,
                "max_excursion_m": p.max_excursion_m,
                "min_chamber_pressure_pa": p.min_chamber_pressure_pa,
                "max_chamber_pressure_pa": p.max_chamber_pressure_pa,
            })).collect::<Vec<_>>(),
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&value)?)?;
    } else {
        writeln!(
            out,
            "Frequency response (Fig. 12): fundamental of the piston velocity per unit y0\n\
             fidelity {fidelity}, spool drive {drive}; analytic = trapezoid method (Eqs. 24-33);\n\
             supply {:.3} MPa (a chamber pressure below 0 gauge is one a real rig cannot reach)\n",
            file.hydraulics.supply_pressure_pa * 1e-6
        )?;
        writeln!(
            out,
            "{:>7}  {:>8}  {:>11}  {:>11}  {:>10}  {:>14}  {:>14}  {:>16}",
            "m Omega",
            "f, Hz",
            "measured q1",
            "analytic q1",
            "rel. diff",
            "meas. phi, deg",
            "anal. phi, deg",
            "p_a,b range, MPa"
        )?;
        writeln!(
            out,
            "{:->7}  {:->8}  {:->11}  {:->11}  {:->10}  {:->14}  {:->14}  {:->16}",
            "", "", "", "", "", "", "", ""
        )?;
        for p in &points {
            writeln!(
                out,
                "{:>7}  {:>8.2}  {:>11.5}  {:>11.5}  {:>+10.2e}  {:>14.2}  {:>14.2}  {:>16}",
                p.m_omega,
                p.frequency_hz,
                p.measured_gain,
                p.analytic_gain,
                p.relative_difference(),
                p.measured_phase_rad.to_degrees(),
                p.analytic_phase_rad.to_degrees(),
                format!(
                    "{:.2} .. {:.2}",
                    p.min_chamber_pressure_pa * 1e-6,
                    p.max_chamber_pressure_pa * 1e-6
                )
            )?;
        }
    }
    out.flush()?;
    Ok(())
}

fn bench_command(args: &BenchArgs) -> Result<()> {
    let file = rig_load::load(args.rig.as_deref(), None)?;
    let period_s = args.sync_period_us as f64 * 1e-6;
    if cfg!(debug_assertions) {
        eprintln!("hil-sim bench: this is a debug build; use --release for meaningful figures");
    }
    let results = bench::run(&file, args.sim_seconds, period_s, args.repeat)?;
    let mut out = std::io::stdout().lock();
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&results)?)?;
    } else {
        writeln!(
            out,
            "Simulated seconds per wall-clock second, --clock sync, SYNC period {} us, \
             internal step {} us; least time of {} runs of each case, alternated\n",
            args.sync_period_us,
            file.plant.internal_step_s * 1e6,
            args.repeat
        )?;
        writeln!(
            out,
            "{:>12}  {:>25}  {:>8}  {:>20}  {:>12}  {:>12}  {:>12}",
            "fidelity",
            "current",
            "sim, s",
            "node (SYNC+command)",
            "plant alone",
            "node, us",
            "plant, us"
        )?;
        writeln!(
            out,
            "{:->12}  {:->25}  {:->8}  {:->20}  {:->12}  {:->12}  {:->12}",
            "", "", "", "", "", "", ""
        )?;
        for r in &results {
            writeln!(
                out,
                "{:>12}  {:>25}  {:>8.3}  {:>19.1}x  {:>11.1}x  {:>12.2}  {:>12.2}",
                r.fidelity,
                r.scenario,
                r.sim_s,
                r.node_sim_s_per_wall_s,
                r.plant_sim_s_per_wall_s,
                r.node_us_per_cycle,
                r.plant_us_per_cycle
            )?;
        }
        if let Some(spread) = bench::Spread::of(&results) {
            writeln!(
                out,
                "\nslowest case / fastest case, per cycle: {:.2} through the nodes, {:.2} for \
                 the plant alone",
                spread.node, spread.plant
            )?;
        }
    }
    out.flush()?;
    Ok(())
}
