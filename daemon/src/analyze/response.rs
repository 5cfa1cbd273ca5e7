//! `servod analyze response`: the exact response to a recorded spool motion.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use firmware_model::analysis::line_fit::{fit_lines, rms_error};
use firmware_model::analysis::normalize::Normalization;
use firmware_model::analysis::response::{Breakpoint, Propagator, Sampler};

use serde::Serialize;

use super::num;
use crate::rig_load;

/// Arguments of `servod analyze response`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Spool motion as CSV with columns `time_s,spool_m` (a header row is
    /// optional, and must name those two columns); times increasing,
    /// |spool| within the rig's stroke. The motion is taken as straight
    /// between samples.
    #[arg(long, value_name = "FILE")]
    input: PathBuf,
    /// Rig file (TOML); default: the paper's Fig. 11 rig.
    #[arg(long, value_name = "FILE")]
    rig: Option<PathBuf>,
    /// Approximate the input by this many connected straight lines of equal
    /// length (least integrated squared error, Sec. 3) before solving,
    /// instead of using every sample as a corner.
    #[arg(long, value_name = "N", allow_hyphen_values = true, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    segments: Option<u32>,
    /// Piston velocity at the first sample, m/s (default 0: from rest); of
    /// the sign of the first spool sample (Eq. 3), 0 if that is 0.
    #[arg(
        long,
        value_name = "M_S",
        default_value_t = 0.0,
        allow_hyphen_values = true,
        value_parser = super::finite_number
    )]
    initial_velocity_m_s: f64,
    /// Write the CSV (or the JSON) here instead of stdout.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Print JSON (`{"rows": [{time_s, spool_m, velocity_m_s,
    /// displacement_m}, …]}`) instead of CSV.
    #[arg(long)]
    json: bool,
}

/// The columns of the input, in order.
const INPUT_COLUMNS: [&str; 2] = ["time_s", "spool_m"];

/// One row of the output.
#[derive(Serialize)]
struct Row {
    time_s: f64,
    spool_m: f64,
    velocity_m_s: f64,
    displacement_m: f64,
}

#[derive(Serialize)]
struct Report {
    rows: Vec<Row>,
}

/// Reads `time_s,spool_m` rows.
pub fn read_input(path: &Path, stroke_m: f64) -> Result<(Vec<f64>, Vec<f64>)> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_path(path)
        .with_context(|| format!("opening input {}", path.display()))?;
    let (mut times, mut spools) = (Vec::new(), Vec::new());
    for (index, record) in reader.records().enumerate() {
        let record =
            record.with_context(|| format!("{}: reading row {}", path.display(), index + 1))?;
        let line = record.position().map_or(index as u64 + 1, |p| p.line());
        if record.len() != 2 {
            bail!(
                "{} line {line}: expected 2 columns (time_s, spool_m), found {}",
                path.display(),
                record.len()
            );
        }
        let parse = |field: &str, name: &str| -> Result<f64> {
            let v: f64 = field.parse().with_context(|| {
                format!(
                    "{} line {line}: {name} '{field}' is not a number",
                    path.display()
                )
            })?;
            if !v.is_finite() {
                bail!(
                    "{} line {line}: {name} '{field}' is not a finite number",
                    path.display()
                );
            }
            Ok(v)
        };
        if index == 0 && record[0].parse::<f64>().is_err() {
            // A header row: it must name the columns this reads.
            let names: Vec<&str> = record.iter().collect();
            if names != INPUT_COLUMNS {
                bail!(
                    "{} line {line}: the header names the columns `{}`, but this reads `{}` \
                     (a spool motion: time in s, spool displacement in m)",
                    path.display(),
                    names.join(","),
                    INPUT_COLUMNS.join(",")
                );
            }
            continue;
        }
        let t = parse(&record[0], "time_s")?;
        let y = parse(&record[1], "spool_m")?;
        if let Some(&previous) = times.last() {
            if t <= previous {
                bail!(
                    "{} line {line}: time_s = {} does not increase (previous row {})",
                    path.display(),
                    num(t),
                    num(previous)
                );
            }
        }
        if y.abs() > stroke_m * (1.0 + 1e-12) {
            bail!(
                "{} line {line}: spool_m = {} lies beyond the stoppers at ±{} m (spool_stroke_m of the rig)",
                path.display(),
                num(y),
                num(stroke_m)
            );
        }
        times.push(t);
        spools.push(y);
    }
    if times.len() < 2 {
        bail!(
            "{}: need at least two rows of time_s,spool_m, found {}",
            path.display(),
            times.len()
        );
    }
    Ok((times, spools))
}

/// The corners of `n` connected straight lines of equal length fitted to
/// the samples (least integrated squared error, Sec. 3), within the stroke.
fn fitted_corners(
    n: usize,
    times: &[f64],
    spools: &[f64],
    stroke_m: f64,
) -> Result<(Vec<f64>, Vec<f64>)> {
    let (t0, t1) = (times[0], times[times.len() - 1]);
    let mut knots: Vec<f64> = (0..=n)
        .map(|k| t0 + (t1 - t0) * k as f64 / n as f64)
        .collect();
    knots[n] = t1;
    let mut values = vec![0.0; n + 1];
    let mut scratch = vec![0.0; 2 * (n + 1)];
    let error = fit_lines(times, spools, &knots, &mut values, &mut scratch)?;
    eprintln!(
        "fitted {n} straight lines: rms error {:.3e} m",
        rms_error(error, t1 - t0)
    );
    // The fit may overshoot the stoppers slightly; the spool cannot.
    for v in &mut values {
        *v = v.clamp(-stroke_m, stroke_m);
    }
    Ok((knots, values))
}

/// Writes the rows as CSV, or as JSON with `json`.
fn write_rows(out: &mut dyn Write, rows: Vec<Row>, json: bool) -> Result<()> {
    if json {
        serde_json::to_writer_pretty(&mut *out, &Report { rows })?;
        writeln!(out)?;
    } else {
        writeln!(out, "time_s,spool_m,velocity_m_s,displacement_m")?;
        for r in &rows {
            writeln!(
                out,
                "{},{},{:.9e},{:.9e}",
                num(r.time_s),
                num(r.spool_m),
                r.velocity_m_s,
                r.displacement_m
            )?;
        }
    }
    out.flush()?;
    Ok(())
}

pub fn run(args: Args) -> Result<()> {
    let rig = rig_load::load(args.rig.as_deref())?.hydraulics;
    let (times, spools) = read_input(&args.input, rig.spool_stroke_m)?;
    let norm = Normalization::new(&rig, rig.spool_stroke_m);
    let (corner_times, corner_spools) = match args.segments {
        None => (times.clone(), spools.clone()),
        Some(n) => fitted_corners(n as usize, &times, &spools, rig.spool_stroke_m)?,
    };
    let breakpoints: Vec<Breakpoint> = corner_times
        .iter()
        .zip(&corner_spools)
        .map(|(&t, &y)| Breakpoint {
            tau: norm.tau_from_time(t - corner_times[0]),
            eta: norm.eta_from_spool(y),
        })
        .collect();
    if let Some((&t, _)) = corner_times
        .iter()
        .zip(&breakpoints)
        .find(|(_, b)| !b.tau.is_finite())
    {
        bail!(
            "{}: time_s = {} lies {} s after the first sample, beyond double precision in the \
             normalized time of Eq. 2",
            args.input.display(),
            num(t),
            num(t - corner_times[0])
        );
    }
    let v0 = args.initial_velocity_m_s;
    if v0 != 0.0 && v0 * spools[0] <= 0.0 {
        bail!(
            "--initial-velocity-m-s {}: with the first spool sample at {} m the piston {} (Eq. 3 \
             gives it the sign of the opening)",
            num(v0),
            num(spools[0]),
            if spools[0] == 0.0 {
                "starts at rest: the valve is closed"
            } else {
                "cannot move against the opened orifice"
            }
        );
    }
    let q0 = norm.q_from_velocity(v0);
    let propagator = Propagator::new(&breakpoints, norm.m(), rig.load_ratio(), q0)?;
    let mut sampler = Sampler::new(propagator);
    let mut rows = Vec::with_capacity(times.len());
    for (line, (&t, &y)) in times.iter().zip(&spools).enumerate() {
        let tau = norm
            .tau_from_time(t - corner_times[0])
            .min(breakpoints[breakpoints.len() - 1].tau);
        let (q, xi) = sampler
            .sample(tau)
            .context("sample past the end of the input")??;
        let (velocity_m_s, displacement_m) =
            (norm.velocity_from_q(q), norm.displacement_from_xi(xi));
        if !(velocity_m_s.is_finite() && displacement_m.is_finite()) {
            bail!(
                "{}: the response at sample {} (time_s = {}, spool_m = {}) is not a finite \
                 number: the times or displacements lie beyond double precision",
                args.input.display(),
                line + 1,
                num(t),
                num(y)
            );
        }
        rows.push(Row {
            time_s: t,
            spool_m: y,
            velocity_m_s,
            displacement_m,
        });
    }
    let mut out: Box<dyn Write> = match &args.out {
        Some(p) => Box::new(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
    };
    write_rows(&mut out, rows, args.json)
}
