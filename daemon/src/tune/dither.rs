//! `servod tune dither`: the dither for a rig and a loop rate
//! (`firmware_model::control::dither_tuning`), printed with its gain
//! schedule and, on request, written into a servod.toml.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use firmware_model::analysis::transfer_function::alpha_beta;
use firmware_model::control::config::DitherConfig;
use firmware_model::control::dither_tuning::{
    self, Candidate, Request, Verdict, MAX_LOOP_GAIN_PER_DITHER_RAD, MIN_M_OMEGA,
};
use firmware_model::control::schedule::{GainLimit, Schedule};
use serde::Serialize;

use crate::analyze::{non_negative_number, positive_number};
use crate::output::{print_json, sig, Table};
use crate::run::{self, config};

/// Arguments of `servod tune dither`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// servod.toml to tune for (default: the built-in configuration); its
    /// loop rate, current limit and damping are used, its dither replaced.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Rig file, overriding the config's `rig` (default: the paper's
    /// Fig. 11 rig).
    #[arg(long, value_name = "RIG.toml")]
    rig: Option<PathBuf>,
    /// Loop rate to tune for, Hz (default: the config's control.loop_hz).
    /// The candidate frequencies are loop_hz / (2n), n = 1..16.
    #[arg(long, value_name = "HZ", allow_hyphen_values = true, value_parser = loop_hz)]
    loop_hz: Option<f64>,
    /// Largest position ripple amplitude (half the peak-to-peak) of the
    /// piston while holding, m.
    #[arg(long, value_name = "M", default_value_t = 10e-6, allow_hyphen_values = true, value_parser = positive_number)]
    ripple_bound_m: f64,
    /// Offset current at which the spool must still cross null in every
    /// dither period, A (added to the offset that holds the rig's static
    /// load; 0: holding only).
    #[arg(long, value_name = "A", default_value_t = 0.0, allow_hyphen_values = true, value_parser = non_negative_number)]
    offset_a: f64,
    /// Dither current amplitudes to try, A, comma-separated (default:
    /// 1/40 … 16/40 of the pilot's rated current).
    #[arg(long, value_name = "LIST", value_delimiter = ',', allow_hyphen_values = true, value_parser = positive_number)]
    amplitudes_a: Vec<f64>,
    /// Print JSON instead of tables.
    #[arg(long)]
    json: bool,
    /// Write the configuration with [control.dither] set to the choice
    /// (and control.loop_hz to --loop-hz) to this file; never the input.
    #[arg(long, value_name = "OUT.toml")]
    write_config: Option<PathBuf>,
}

/// A clap value parser for --loop-hz: as control.loop_hz allows it.
fn loop_hz(text: &str) -> Result<f64, String> {
    let value = positive_number(text)?;
    if value > 20_000.0 {
        return Err(format!(
            "{} is above 20000 Hz, the most control.loop_hz allows",
            text.trim()
        ));
    }
    Ok(value)
}

#[derive(Serialize)]
struct Row {
    frequency_hz: f64,
    half_period_cycles: u32,
    amplitude_a: f64,
    m_omega: f64,
    alpha: f64,
    beta: f64,
    kv_per_s: f64,
    tv_s: f64,
    spool_trapezoid_height_m: f64,
    spool_trapezoid_side_deg: f64,
    offset_ratio: f64,
    ripple_m: f64,
    loop_gain_per_dither_rad: Option<f64>,
    pass: bool,
    reason: String,
}

#[derive(Serialize)]
struct ScheduleOut {
    kv_per_s: f64,
    tv_s: f64,
    kp_m_per_m: f64,
    gain_a_per_m: f64,
    loop_gain_per_s: f64,
    gain_limited_by: &'static str,
    damping_ratio: f64,
    closed_loop_time_constant_s: f64,
    spool_limit_m: f64,
}

#[derive(Serialize)]
struct Report {
    loop_hz: f64,
    ripple_bound_m: f64,
    offset_a: f64,
    min_m_omega: f64,
    max_loop_gain_per_dither_rad: f64,
    criterion: &'static str,
    candidates: Vec<Row>,
    choice: Option<usize>,
    schedule: Option<ScheduleOut>,
    written: Option<PathBuf>,
}

const CRITERION: &str =
    "the smallest predicted ripple among the candidates that pass (ties: the larger amplitude)";

fn reason(v: &Verdict) -> String {
    match v {
        Verdict::Pass => "pass".into(),
        Verdict::Refused(e) => format!("refused: {e}"),
        Verdict::NotComputable => "alpha/beta not computable".into(),
        Verdict::MOmegaBelow { threshold } => format!("m Omega < {threshold}"),
        Verdict::Stroke {
            needed_m,
            allowed_m,
        } => {
            format!(
                "stroke: needs {} m of {} m",
                sig(*needed_m, 3),
                sig(*allowed_m, 3)
            )
        }
        Verdict::NullNotCrossed { offset_ratio } => {
            format!("no null crossing: offset/H = {offset_ratio:.2}")
        }
        Verdict::RippleAbove { bound_m } => format!("ripple > {} m", sig(*bound_m, 3)),
        Verdict::LoopTooFast { ratio } => {
            format!("loop too fast: K/omega = {ratio:.3} > {MAX_LOOP_GAIN_PER_DITHER_RAD}")
        }
    }
}

fn row(c: &Candidate) -> Row {
    Row {
        frequency_hz: c.dither.frequency_hz,
        half_period_cycles: c.half_period_cycles,
        amplitude_a: c.dither.amplitude_a,
        m_omega: c.model.m_omega,
        alpha: c.model.alpha,
        beta: c.model.beta,
        kv_per_s: c.model.kv_per_s,
        tv_s: c.model.tv_s,
        spool_trapezoid_height_m: c.model.trapezoid.height_m,
        spool_trapezoid_side_deg: c.model.trapezoid.ramp_angle_rad.to_degrees(),
        offset_ratio: c.offset_ratio,
        ripple_m: c.ripple_m,
        loop_gain_per_dither_rad: c.loop_gain_per_dither_rad,
        pass: c.verdict == Verdict::Pass,
        reason: reason(&c.verdict),
    }
}

fn schedule_out(s: &Schedule) -> ScheduleOut {
    ScheduleOut {
        kv_per_s: s.kv_per_s,
        tv_s: s.tv_s,
        kp_m_per_m: s.kp,
        gain_a_per_m: s.gain_a_per_m,
        loop_gain_per_s: s.loop_gain_per_s,
        gain_limited_by: match s.limited_by {
            GainLimit::Damping => "damping",
            GainLimit::Delay => "delay",
        },
        damping_ratio: s.damping_ratio,
        closed_loop_time_constant_s: s.closed_loop_time_constant_s,
        spool_limit_m: s.spool_limit_m,
    }
}

pub fn run(args: Args) -> Result<()> {
    let loaded = config::load(args.config.as_deref(), args.rig.as_deref())?;
    if let (Some(out), Some(input)) = (&args.write_config, &args.config) {
        if same_file(out, input) {
            bail!(
                "--write-config {} is the input --config: write the tuned configuration to another file",
                out.display()
            );
        }
    }
    let mut control = loaded.config.control;
    if let Some(hz) = args.loop_hz {
        control.loop_hz = hz;
    }
    let rig = &loaded.rig;
    let request = Request::new(
        rig.hydraulics,
        rig.pilot,
        control,
        args.ripple_bound_m,
        args.offset_a,
    );
    let amplitudes: Vec<f64> = if args.amplitudes_a.is_empty() {
        dither_tuning::default_amplitudes_a(&rig.pilot).collect()
    } else {
        args.amplitudes_a.clone()
    };
    let mut candidates = Vec::new();
    for (_, frequency_hz) in dither_tuning::frequencies(control.loop_hz) {
        for &amplitude_a in &amplitudes {
            let dither = DitherConfig {
                amplitude_a,
                frequency_hz,
            };
            candidates.push(dither_tuning::evaluate(&request, dither, &alpha_beta));
        }
    }
    let choice = dither_tuning::select(&candidates);
    let chosen = choice.map(|i| candidates[i]);
    let written = match (&args.write_config, chosen) {
        (Some(out), Some(c)) => {
            write_config(&args, &loaded, c.dither, control.loop_hz, out)?;
            Some(out.clone())
        }
        _ => None,
    };
    let report = Report {
        loop_hz: control.loop_hz,
        ripple_bound_m: args.ripple_bound_m,
        offset_a: args.offset_a,
        min_m_omega: MIN_M_OMEGA,
        max_loop_gain_per_dither_rad: MAX_LOOP_GAIN_PER_DITHER_RAD,
        criterion: CRITERION,
        candidates: candidates.iter().map(row).collect(),
        choice,
        schedule: chosen.and_then(|c| c.schedule).as_ref().map(schedule_out),
        written,
    };
    if args.json {
        print_json(&report)?;
    } else {
        print_report(&report);
    }
    if chosen.is_none() {
        bail!(
            "no dither meets every constraint at {} Hz: raise --ripple-bound-m ({} m), lower --offset-a, \
             or try other --amplitudes-a",
            control.loop_hz,
            sig(args.ripple_bound_m, 3)
        );
    }
    Ok(())
}

fn print_report(r: &Report) {
    println!(
        "Dither candidates at {} Hz: ripple bound {} m, offset {} A; m Omega >= {}, K/omega <= {}\n",
        r.loop_hz,
        sig(r.ripple_bound_m, 3),
        r.offset_a,
        r.min_m_omega,
        r.max_loop_gain_per_dither_rad
    );
    let mut t = Table::new(&[
        "f, Hz",
        "cycles/half",
        "amplitude, mA",
        "m Omega",
        "alpha",
        "beta",
        "ripple, um",
        "offset/H",
        "K/omega",
        "verdict",
    ]);
    for (i, c) in r.candidates.iter().enumerate() {
        let mark = if Some(i) == r.choice {
            " <- chosen"
        } else {
            ""
        };
        t.row(vec![
            sig(c.frequency_hz, 5),
            c.half_period_cycles.to_string(),
            sig(c.amplitude_a * 1e3, 4),
            sig(c.m_omega, 4),
            format!("{:.4}", c.alpha),
            format!("{:.4}", c.beta),
            sig(c.ripple_m * 1e6, 4),
            format!("{:.3}", c.offset_ratio),
            c.loop_gain_per_dither_rad
                .map_or("-".into(), |k| format!("{k:.3}")),
            format!("{}{mark}", c.reason),
        ]);
    }
    t.print();
    println!("\nCriterion: {}.", r.criterion);
    let (Some(i), Some(s)) = (r.choice, &r.schedule) else {
        println!("\nNo candidate passes.");
        return;
    };
    let c = &r.candidates[i];
    println!(
        "\nChosen: [control.dither] amplitude_a = {}, frequency_hz = {} ({} cycles per half period)\n",
        c.amplitude_a, c.frequency_hz, c.half_period_cycles
    );
    let mut t = Table::new(&["predicted", "value"]);
    let rows: [(&str, String); 14] = [
        ("dither m Omega (Eq. 26)", sig(c.m_omega, 4)),
        ("alpha (Eq. 46, Fig. 8)", format!("{:.4}", c.alpha)),
        ("beta (Eq. 46, Fig. 10)", format!("{:.4}", c.beta)),
        (
            "piston ripple amplitude while holding, m",
            sig(c.ripple_m, 4),
        ),
        (
            "spool trapezoid height H, m",
            sig(c.spool_trapezoid_height_m, 4),
        ),
        (
            "spool trapezoid side theta_s, deg",
            format!("{:.1}", c.spool_trapezoid_side_deg),
        ),
        ("K_v (Eq. 49), 1/s", sig(s.kv_per_s, 5)),
        ("T_v (Eq. 49), s", sig(s.tv_s, 5)),
        ("K_p, m spool per m error", sig(s.kp_m_per_m, 4)),
        ("scheduled gain, A/m", sig(s.gain_a_per_m, 4)),
        ("loop gain K, 1/s", sig(s.loop_gain_per_s, 4)),
        ("gain limited by", s.gain_limited_by.into()),
        (
            "closed-loop damping ratio",
            format!("{:.3}", s.damping_ratio),
        ),
        (
            "closed-loop time constant, s",
            sig(s.closed_loop_time_constant_s, 4),
        ),
    ];
    for (k, v) in rows {
        t.row(vec![k.into(), v]);
    }
    t.print();
    if let Some(path) = &r.written {
        println!("\nWrote {}", path.display());
    }
}

/// Whether `a` and `b` name the same file (the same path, or the same
/// file once both exist).
fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}

/// Writes the input configuration (or an empty one: the defaults) with
/// `control.dither` = `dither` and `control.loop_hz` = `loop_hz`, and the
/// rig as an absolute path, every other line (comments and layout
/// included) as the input has it (`toml_edit`); checked as `servod
/// check-config` checks a file before it is written.
fn write_config(
    args: &Args,
    loaded: &config::Loaded,
    dither: DitherConfig,
    loop_hz: f64,
    out: &Path,
) -> Result<()> {
    let mut doc: toml_edit::DocumentMut = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading config {}", p.display()))?;
            text.parse()
                .with_context(|| format!("in config {}", p.display()))?
        }
        None => toml_edit::DocumentMut::new(),
    };
    // The rig that was tuned for, as a path that resolves from anywhere.
    let rig_path = args.rig.clone().or_else(|| {
        loaded.config.rig.as_ref().map(|p| {
            args.config
                .as_deref()
                .and_then(Path::parent)
                .map_or(p.clone(), |dir| dir.join(p))
        })
    });
    if let Some(p) = rig_path {
        let absolute = p
            .canonicalize()
            .with_context(|| format!("rig file {}", p.display()))?;
        doc["rig"] = toml_edit::value(absolute.to_string_lossy().into_owned());
    }
    let Some(control) = doc
        .entry("control")
        .or_insert(toml_edit::table())
        .as_table_like_mut()
    else {
        bail!("`control` in the config is not a table");
    };
    control.insert("loop_hz", toml_edit::value(loop_hz));
    let Some(d) = control
        .entry("dither")
        .or_insert(toml_edit::table())
        .as_table_like_mut()
    else {
        bail!("`control.dither` in the config is not a table");
    };
    d.insert("amplitude_a", toml_edit::value(dither.amplitude_a));
    d.insert("frequency_hz", toml_edit::value(dither.frequency_hz));
    let text = format!(
        "# Written by `servod tune dither` ({} Hz, ripple bound {} m).\n{}",
        loop_hz, args.ripple_bound_m, doc
    );
    // What check-config would say of it, before it exists.
    let (config, rig) = config::parse(&text, Some(out), None)
        .context("the tuned configuration would not be valid")?;
    run::check_bus_load(&config::Loaded {
        config,
        rig,
        path: Some(out.to_path_buf()),
        rig_override: None,
    })
    .with_context(|| format!("the tuned configuration at {loop_hz} Hz would be refused"))?;
    std::fs::write(out, text).with_context(|| format!("writing {}", out.display()))?;
    Ok(())
}
