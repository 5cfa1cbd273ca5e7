//! `servod identify`: the paper's experiment (Sec. 6, Fig. 12) and step
//! tests (Eq. 15) run through the bus, the exact model fitted to what the
//! position sensor reported, a rig file written from the fit. The tests,
//! the session, the measurements and the fit are `hil_sim::identify`
//! (sans-IO); this is the shell: arguments, files, the bus, the output.
//!
//! `--simulate RIG.toml` runs the session against the nodes of that
//! (true) rig in process (`hil_sim::identify::bus::PairBus`: the codec,
//! the fault layer of its `[faults]`, simulated time). `--iface IFACE`
//! runs the same session over servod's SocketCAN bus (`run_bus`: SYNCs
//! at absolute CLOCK_MONOTONIC times), to hil-sim or a rig.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use hil_sim::fault_config::{FaultConfig, FaultsSection};
use hil_sim::identify::analyse;
use hil_sim::identify::bus::{self, PairBus};
use hil_sim::identify::fit::FitSettings;
use hil_sim::identify::plan::{Plan, Settings};
use hil_sim::identify::session::{Progress, Session};

use crate::analyze::{finite_number, positive_number};
use crate::output::print_json;
use crate::run::socketcan_bus::SocketCanBus;
use crate::{figure, rig_load, run};
use run_bus::RunBus;

mod plot;
mod report;
mod run_bus;

/// Arguments of `servod identify`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Run against the in-process plant of this (true) rig file, through
    /// the codec and the fault layer of its `[faults]` section, in
    /// simulated time.
    #[arg(
        long,
        value_name = "RIG.toml",
        required_unless_present = "iface",
        conflicts_with = "iface"
    )]
    simulate: Option<PathBuf>,
    /// Run on this CAN interface (hil-sim or a rig answering there), at
    /// the config's loop rate, node ids and `can.fd`. Untested on vcan.
    #[arg(long, value_name = "IFACE")]
    iface: Option<String>,
    /// With --simulate: `sync` (default), the nodes' clock advancing one
    /// period per SYNC on an instant bus (deterministic, fastest); `wall`,
    /// the nodes on wall-clock time behind a 1 Mbit/s bus, each command
    /// acting when it arrives (its delay measured and modelled), as on a
    /// rig.
    #[arg(long, value_enum, default_value_t = SimulatedClock::Sync, requires = "simulate")]
    simulated_clock: SimulatedClock,
    /// With --iface: when the nodes apply a command. `arrival` (a rig, or
    /// hil-sim on wall-clock time): from when it arrives, the delay after
    /// the SYNC measured by servod and modelled; `sync` (hil-sim --clock
    /// sync): for the whole cycle of its SYNC.
    #[arg(long, value_enum, default_value_t = ActsFrom::Arrival, requires = "iface")]
    commands_act_from: ActsFrom,
    /// servod.toml: the loop rate, the current limit (the tests' amplitude
    /// limit) and the position limit (default: the built-in configuration).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The prior rig file, overriding the config's `rig` (default: the
    /// paper's Fig. 11 rig). The fitted file is this one with the fitted
    /// keys replaced.
    #[arg(long, value_name = "PRIOR.toml")]
    rig: Option<PathBuf>,
    /// Where to write the fitted rig file (never over an input).
    #[arg(long, value_name = "FITTED.toml")]
    out: PathBuf,
    /// Print JSON instead of tables.
    #[arg(long)]
    json: bool,
    /// Draw the measured points on the predicted curves (Fig. 12) as SVG.
    #[arg(long, value_name = "FILE.svg")]
    plot: Option<PathBuf>,
    /// mΩ of the frequency-response points (Eq. 26, on the prior),
    /// comma-separated.
    #[arg(long, value_name = "LIST", value_delimiter = ',', allow_hyphen_values = true,
          value_parser = positive_number, default_value = "0.5,1,2,4")]
    m_omega: Vec<f64>,
    /// Spool openings of the step tests, fractions of the stroke in
    /// (0, 1], comma-separated.
    #[arg(long, value_name = "LIST", value_delimiter = ',', allow_hyphen_values = true,
          value_parser = opening, default_value = "0.25,0.5,1")]
    step_openings: Vec<f64>,
    /// Periods measured at each frequency (after one period of settling).
    #[arg(long, value_name = "N", default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..=1000))]
    periods: u32,
    /// Mid-stroke position the tests are centred on, m.
    #[arg(long, value_name = "M", default_value_t = 0.0, allow_hyphen_values = true, value_parser = finite_number)]
    mid_m: f64,
    /// Largest excursion from mid-stroke allowed during the tests, m
    /// (mid ± this must lie within control.position_limit_m).
    #[arg(long, value_name = "M", default_value_t = 0.02, allow_hyphen_values = true, value_parser = positive_number)]
    position_limit_m: f64,
    /// Largest current the tests command, A (default: the config's
    /// control.current_limit_a, and never above it).
    #[arg(long, value_name = "A", allow_hyphen_values = true, value_parser = positive_number)]
    max_current_a: Option<f64>,
    /// Most iterations of the Levenberg-Marquardt fit.
    #[arg(long, value_name = "N", default_value_t = 40, value_parser = clap::value_parser!(u32).range(1..=10000))]
    max_iterations: u32,
}

/// The simulated nodes' clock (`--simulated-clock`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum SimulatedClock {
    /// One period per SYNC, instant bus.
    Sync,
    /// Wall-clock nodes, 1 Mbit/s bus.
    Wall,
}

/// When the nodes apply a command (`--commands-act-from`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ActsFrom {
    /// From its arrival.
    Arrival,
    /// For the whole cycle of its SYNC.
    Sync,
}

/// A clap value parser for a step opening in (0, 1].
fn opening(text: &str) -> Result<f64, String> {
    let value = positive_number(text)?;
    if value > 1.0 {
        return Err(format!(
            "{} is above 1: an opening is a fraction of the spool stroke",
            text.trim()
        ));
    }
    Ok(value)
}

/// The true rig and its `[faults]` from `path`.
fn load_truth(path: &Path) -> Result<(firmware_model::rig_file::RigFile, FaultConfig)> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the --simulate rig file {}", path.display()))?;
    let within = || format!("in the --simulate rig file {}", path.display());
    let file = rig_load::parse(&text).with_context(within)?;
    let faults = toml::from_str::<FaultsSection>(&text)
        .map_err(|e| anyhow::anyhow!("{}", e.to_string().trim_end()))
        .with_context(within)?
        .faults;
    faults.validate().with_context(within)?;
    faults.validate_for(&file.hydraulics).with_context(within)?;
    Ok((file, faults))
}

/// The progress line on stderr, on a terminal only.
struct ProgressLine {
    on: bool,
    last: Option<(usize, u64)>,
    period_s: f64,
}

impl ProgressLine {
    fn show(&mut self, p: Progress, name: &str) {
        let step = (p.test, p.test_cycles_done / 100);
        if !self.on || self.last == Some(step) {
            return;
        }
        self.last = Some(step);
        let left = p.test_cycles_total.saturating_sub(p.test_cycles_done);
        eprint!(
            "\r\x1b[Ktest {}/{} {name}: {}/{} test cycles, {} s of tests left",
            p.test + 1,
            p.tests,
            p.test_cycles_done,
            p.test_cycles_total,
            crate::output::sig(left as f64 * self.period_s, 2)
        );
    }

    fn fit(&mut self, iteration: u32, rms_m: f64) {
        if self.on {
            eprint!(
                "\r\x1b[Kfit: iteration {iteration}, residual rms {} m",
                crate::output::sig(rms_m, 3)
            );
        }
    }

    fn clear(&self) {
        if self.on {
            eprint!("\r\x1b[K");
        }
    }
}

pub fn run(args: Args) -> Result<()> {
    if let Some(plot) = &args.plot {
        figure::check_svg_name("--plot", plot)?;
        if plot == Path::new("-") {
            bail!("--plot -: the report goes to stdout; give the figure a file name");
        }
    }
    let mut inputs: Vec<(&str, &Path)> = Vec::new();
    if let Some(t) = &args.simulate {
        inputs.push(("--simulate", t));
    }
    if let Some(c) = &args.config {
        inputs.push(("--config", c));
    }
    if let Some(r) = &args.rig {
        inputs.push(("--rig", r));
    }
    let mut outputs: Vec<(&str, &Path)> = vec![("--out", &args.out)];
    if let Some(p) = &args.plot {
        outputs.push(("--plot", p));
    }
    run::outputs::check(&outputs, &inputs)?;
    let loaded = run::config::load(args.config.as_deref(), args.rig.as_deref())?;
    let prior = loaded.rig.clone();
    let control = &loaded.config.control;
    let max_current_a = args.max_current_a.unwrap_or(control.current_limit_a);
    if max_current_a > control.current_limit_a {
        bail!(
            "--max-current-a {max_current_a} is above control.current_limit_a = {}",
            control.current_limit_a
        );
    }
    if args.mid_m.abs() + args.position_limit_m > control.position_limit_m {
        bail!(
            "--mid-m {} with --position-limit-m {} reaches beyond control.position_limit_m = {} m",
            args.mid_m,
            args.position_limit_m,
            control.position_limit_m
        );
    }
    let settings = Settings {
        period_s: 1.0 / control.loop_hz,
        m_omegas: args.m_omega.clone(),
        step_openings: args.step_openings.clone(),
        measure_periods: args.periods,
        mid_m: args.mid_m,
        position_limit_m: args.position_limit_m,
        max_current_a,
        ..Settings::default()
    };
    let plan = Plan::new(&prior, &settings).context("planning the tests on the prior rig")?;
    let names: Vec<String> = plan.tests.iter().map(|t| t.name()).collect();
    let mut line = ProgressLine {
        on: std::io::stderr().is_terminal(),
        last: None,
        period_s: settings.period_s,
    };
    let session = Session::new(plan, &prior);
    let mut show = |p: Progress| line.show(p, names.get(p.test).map_or("", String::as_str));
    let records = match (&args.simulate, &args.iface) {
        (Some(path), _) => {
            let (truth, faults) = load_truth(path)?;
            let window = loaded.config.realtime.receive_deadline_fraction;
            let mut bus = match args.simulated_clock {
                SimulatedClock::Sync => PairBus::new(&truth, faults, settings.period_s),
                SimulatedClock::Wall => {
                    PairBus::wall_clock(&truth, faults, settings.period_s, window)
                }
            }
            .context("building the simulated nodes of the --simulate rig")?;
            bus::run(&mut bus, session, &mut show).map_err(anyhow::Error::from)
        }
        (None, Some(iface)) => {
            let c = &loaded.config;
            let socket = SocketCanBus::open(iface, &c.nodes, c.can.fd)?;
            let mut bus = RunBus::new(
                socket,
                c.nodes,
                c.can.fd,
                settings.period_s,
                c.realtime.receive_deadline_fraction,
                match args.commands_act_from {
                    ActsFrom::Arrival => Some(c.can.bitrate_bps),
                    ActsFrom::Sync => None,
                },
            );
            bus::run(&mut bus, session, &mut show).map_err(anyhow::Error::from)
        }
        (None, None) => bail!("give --simulate RIG.toml or --iface IFACE"),
    };
    line.clear();
    let records = records.context("running the identification tests (nothing was written)")?;
    let fit_settings = FitSettings {
        max_iterations: args.max_iterations,
        ..FitSettings::default()
    };
    let identification = analyse(
        &prior,
        &records,
        settings.period_s,
        &fit_settings,
        |i, r| line.fit(i, r),
    );
    line.clear();
    let identification =
        identification.context("fitting the model to the measurements (no rig file written)")?;
    let report = report::Report::new(
        &identification,
        &records,
        &prior,
        &settings,
        &loaded.config.control,
        &args,
    )?;
    // Everything is made before anything is written.
    let text = report::rig_file_text(&identification, &args)?;
    let svg = match &args.plot {
        Some(_) => Some(plot::render(&identification, &prior)?),
        None => None,
    };
    std::fs::write(&args.out, text).with_context(|| format!("writing {}", args.out.display()))?;
    if let (Some(path), Some(svg)) = (&args.plot, &svg) {
        figure::write(path, svg)?;
    }
    if args.json {
        print_json(&report)?;
    } else {
        report.print();
    }
    let test_cycles: u32 = records.iter().map(|r| r.test.cycles).sum();
    eprintln!(
        "identified {} tests ({} s of tests): K_v {} 1/s, T_v {} s; wrote {}",
        records.len(),
        crate::output::sig(f64::from(test_cycles) * settings.period_s, 3),
        crate::output::sig(identification.equivalent.kv_per_s.value, 4),
        crate::output::sig(identification.equivalent.tv_s.value, 4),
        args.out.display()
    );
    Ok(())
}
