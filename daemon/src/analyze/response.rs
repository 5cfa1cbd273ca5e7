//! `servod analyze response`: the exact response to a recorded spool motion.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use firmware_model::analysis::line_fit::fit_lines;
use firmware_model::analysis::normalize::Normalization;
use firmware_model::analysis::response::{Breakpoint, Propagator, Sampler};

use crate::rig_load;

/// Arguments of `servod analyze response`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Spool motion as CSV with columns `time_s,spool_m` (a header row is
    /// optional); times increasing, |spool| within the rig's stroke. The
    /// motion is taken as straight between samples.
    #[arg(long, value_name = "FILE")]
    input: PathBuf,
    /// Rig file (TOML); default: the paper's Fig. 11 rig.
    #[arg(long, value_name = "FILE")]
    rig: Option<PathBuf>,
    /// Approximate the input by this many connected straight lines of equal
    /// length (least integrated squared error, Sec. 3) before solving,
    /// instead of using every sample as a corner.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=100_000))]
    segments: Option<u32>,
    /// Piston velocity at the first sample, m/s (default 0: from rest).
    #[arg(
        long,
        value_name = "M_S",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    initial_velocity_m_s: f64,
    /// Write the CSV here instead of stdout.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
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
                bail!("{} line {line}: {name} = {v} is not finite", path.display());
            }
            Ok(v)
        };
        if index == 0 && record[0].parse::<f64>().is_err() {
            continue; // header row
        }
        let t = parse(&record[0], "time_s")?;
        let y = parse(&record[1], "spool_m")?;
        if let Some(&previous) = times.last() {
            if t <= previous {
                bail!(
                    "{} line {line}: time_s = {t} does not increase (previous row {previous})",
                    path.display()
                );
            }
        }
        if y.abs() > stroke_m * (1.0 + 1e-12) {
            bail!(
                "{} line {line}: spool_m = {y} lies beyond the stoppers at ±{stroke_m} m (spool_stroke_m)",
                path.display()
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

pub fn run(args: Args) -> Result<()> {
    let rig = rig_load::load(args.rig.as_deref())?.hydraulics;
    let (times, spools) = read_input(&args.input, rig.spool_stroke_m)?;
    let norm = Normalization::new(&rig, rig.spool_stroke_m);
    let (corner_times, corner_spools) = match args.segments {
        None => (times.clone(), spools.clone()),
        Some(n) => {
            let n = n as usize;
            let (t0, t1) = (times[0], times[times.len() - 1]);
            let mut knots: Vec<f64> = (0..=n)
                .map(|k| t0 + (t1 - t0) * k as f64 / n as f64)
                .collect();
            knots[n] = t1;
            let mut values = vec![0.0; n + 1];
            let mut scratch = vec![0.0; 2 * (n + 1)];
            let error = fit_lines(&times, &spools, &knots, &mut values, &mut scratch)?;
            eprintln!(
                "fitted {n} straight lines: rms error {:.3e} m",
                (error / (t1 - t0)).sqrt()
            );
            // The fit may overshoot the stoppers slightly; the spool cannot.
            for v in &mut values {
                *v = v.clamp(-rig.spool_stroke_m, rig.spool_stroke_m);
            }
            (knots, values)
        }
    };
    let breakpoints: Vec<Breakpoint> = corner_times
        .iter()
        .zip(&corner_spools)
        .map(|(&t, &y)| Breakpoint {
            tau: norm.tau_from_time(t - corner_times[0]),
            eta: norm.eta_from_spool(y),
        })
        .collect();
    let q0 = norm.q_from_velocity(args.initial_velocity_m_s);
    let propagator = Propagator::new(&breakpoints, norm.m(), rig.load_ratio(), q0)?;
    let mut sampler = Sampler::new(propagator);
    let mut out: Box<dyn Write> = match &args.out {
        Some(p) => Box::new(std::io::BufWriter::new(
            std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?,
        )),
        None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
    };
    writeln!(out, "time_s,spool_m,velocity_m_s,displacement_m")?;
    for (&t, &y) in times.iter().zip(&spools) {
        let tau = norm
            .tau_from_time(t - corner_times[0])
            .min(breakpoints[breakpoints.len() - 1].tau);
        let (q, xi) = sampler
            .sample(tau)
            .context("sample past the end of the input")??;
        writeln!(
            out,
            "{t},{y},{:.9e},{:.9e}",
            norm.velocity_from_q(q),
            norm.displacement_from_xi(xi)
        )?;
    }
    out.flush()?;
    Ok(())
}
