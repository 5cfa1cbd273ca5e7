//! `servod plot-record`: reference, position and current of a `--record`
//! CSV as an SVG, for a person who would rather look than read.
//!
//! The record is checked as it is read: time must be a number that
//! increases from row to row (a reversed or broken axis tells the reader
//! nothing), the other columns numbers (a position may be NaN: no feedback
//! that cycle, a gap in the curve). With dither on, the current is drawn
//! raw (thin) and as its mean over one dither period, which is what moves
//! the piston.

use std::path::{Path, PathBuf};

use anyhow::{bail, ensure, Context, Result};
use plotters::prelude::*;

use crate::figure::{self, chart, px, Axis, Curve, Panel, Stroke};

/// Arguments of `servod plot-record`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The record written by `servod run --record` (CSV, or MCAP by the
    /// extension .mcap).
    #[arg(long, value_name = "FILE.csv|FILE.mcap")]
    record: PathBuf,
    /// Write the SVG here: a name ending in .svg, never the record itself;
    /// `-` writes it to stdout.
    #[arg(long, value_name = "FILE.svg")]
    out: PathBuf,
}

/// The columns plotted, one entry per row of the record.
struct Rows {
    t: Vec<f64>,
    reference_mm: Vec<f64>,
    /// NaN where the cycle had no position.
    position_mm: Vec<f64>,
    current_ma: Vec<f64>,
    dither_sign: Vec<i8>,
}

fn read(path: &Path) -> Result<Rows> {
    // An MCAP record (by its extension) is read as the CSV it holds.
    let text = if crate::run::mcap_record::McapRecord::is_mcap(path) {
        crate::run::mcap_record::to_csv(path)?
    } else {
        std::fs::read_to_string(path).with_context(|| format!("opening {}", path.display()))?
    };
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let headers = reader.headers()?.clone();
    let col = |name: &str| {
        headers.iter().position(|h| h == name).with_context(|| {
            format!(
                "{}: no column `{name}` (not a servod record?)",
                path.display()
            )
        })
    };
    let (ct, cr, cp, cc, cd) = (
        col("time_s")?,
        col("reference_m")?,
        col("position_m")?,
        col("current_a")?,
        col("dither_sign")?,
    );
    let mut rows = Rows {
        t: Vec::new(),
        reference_mm: Vec::new(),
        position_mm: Vec::new(),
        current_ma: Vec::new(),
        dither_sign: Vec::new(),
    };
    // Values in messages as `{:?}`: 1e300, not three hundred digits.
    for (i, record) in reader.records().enumerate() {
        let row = i + 2;
        let record = record.with_context(|| format!("{}: row {row}", path.display()))?;
        let field = |c: usize, name: &str| -> Result<f64> {
            let text = record.get(c).unwrap_or("");
            text.trim().parse::<f64>().map_err(|_| {
                anyhow::anyhow!(
                    "{}: row {row}: {name} `{text}` is not a number",
                    path.display()
                )
            })
        };
        let finite = |c: usize, name: &str| -> Result<f64> {
            let v = field(c, name)?;
            ensure!(
                v.is_finite(),
                "{}: row {row}: {name} {v} is not finite",
                path.display()
            );
            Ok(v)
        };
        let t = finite(ct, "time_s")?;
        if let Some(&before) = rows.t.last() {
            ensure!(
                t > before,
                "{}: row {row}: time_s {t:?} does not come after {before:?} of the row before \
                 (a record's time increases)",
                path.display()
            );
        }
        let sign = finite(cd, "dither_sign")?;
        ensure!(
            [-1.0, 0.0, 1.0].contains(&sign),
            "{}: row {row}: dither_sign {sign:?} is not -1, 0 or 1",
            path.display()
        );
        rows.t.push(t);
        rows.reference_mm.push(finite(cr, "reference_m")? * 1e3);
        rows.position_mm.push(field(cp, "position_m")? * 1e3);
        rows.current_ma.push(finite(cc, "current_a")? * 1e3);
        rows.dither_sign.push(sign as i8);
    }
    if rows.position_mm.iter().filter(|p| p.is_finite()).count() < 2 {
        bail!(
            "{}: fewer than two rows with a measured position",
            path.display()
        );
    }
    Ok(rows)
}

/// The dither period in cycles: twice the most common length of the runs
/// of one dither sign, not counting the first and last run (cut by the
/// record's ends). `None` without dither or with too few runs to tell.
fn dither_period_cycles(signs: &[i8]) -> Option<usize> {
    let mut runs: Vec<usize> = Vec::new();
    let mut length = 0usize;
    for pair in signs.windows(2) {
        length += 1;
        if pair[0] != pair[1] {
            if pair[0] != 0 {
                runs.push(length);
            }
            length = 0;
        }
    }
    if runs.len() < 3 {
        return None;
    }
    let inner = &runs[1..];
    let most = inner
        .iter()
        .copied()
        .max_by_key(|n| inner.iter().filter(|m| *m == n).count())?;
    Some(2 * most)
}

/// The mean of `values` over a centred window of `window` samples, where
/// the whole window lies inside the record (the rectangular dither
/// averages out exactly over one period).
fn window_mean(t: &[f64], values: &[f64], window: usize) -> Vec<(f64, f64)> {
    if window == 0 || values.len() < window {
        return Vec::new();
    }
    let mut sum: f64 = values[..window].iter().sum();
    let mut out = Vec::with_capacity(values.len() - window + 1);
    for start in 0..=values.len() - window {
        if start > 0 {
            sum += values[start + window - 1] - values[start - 1];
        }
        let middle = 0.5 * (t[start] + t[start + window - 1]);
        out.push((middle, sum / window as f64));
    }
    out
}

/// An axis holding `values`, padded by 5 % of their span or of their size,
/// and by at least `least` (a constant gets a readable axis, not ten
/// ticks of 0.0).
fn padded(values: &[f64], least: f64) -> Axis {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.iter().filter(|v| v.is_finite()) {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    let pad = (0.05 * (hi - lo))
        .max(0.05 * lo.abs().max(hi.abs()))
        .max(least);
    Axis::Linear(lo - pad, hi + pad)
}

/// The record as SVG text.
fn render(rows: &Rows) -> Result<String> {
    let t = &rows.t;
    let time = Axis::Linear(t[0], t[t.len() - 1]);
    let series = |values: &[f64]| -> Vec<(f64, f64)> {
        t.iter().copied().zip(values.iter().copied()).collect()
    };
    let dither = rows.dither_sign.iter().any(|s| *s != 0);
    let period = if dither {
        dither_period_cycles(&rows.dither_sign)
    } else {
        None
    };
    let position_curves = [
        Curve::new(
            "reference",
            series(&rows.reference_mm),
            figure::palette(0),
            Stroke::Dashed,
        ),
        Curve::new(
            "measured position",
            series(&rows.position_mm),
            figure::palette(1),
            Stroke::Solid,
        ),
    ];
    let mut current_curves = Vec::new();
    let caption = match (dither, period) {
        (false, _) => "torque-motor current".to_string(),
        (true, None) => "torque-motor current (with dither)".to_string(),
        (true, Some(n)) => {
            format!("torque-motor current with dither, and its mean over one dither period ({n} cycles)")
        }
    };
    current_curves.push(Curve {
        width: if period.is_some() { 0.75 } else { 1.5 },
        ..Curve::new(
            if dither { "current (raw)" } else { "current" },
            series(&rows.current_ma),
            if period.is_some() {
                RGBColor(150, 150, 150)
            } else {
                BLACK
            },
            Stroke::Solid,
        )
    });
    if let Some(n) = period {
        current_curves.push(Curve::new(
            format!("mean over {n} cycles"),
            window_mean(t, &rows.current_ma, n),
            BLACK,
            Stroke::Solid,
        ));
    }
    figure::svg(1000, 720, |root| {
        let (top, bottom) = root.split_vertically(px(420));
        chart(
            &top,
            &Panel {
                caption: "servod: reference and actuator position",
                x_desc: "time, s",
                y_desc: "position, mm",
                x: time,
                y: padded(
                    &[rows.reference_mm.as_slice(), rows.position_mm.as_slice()].concat(),
                    0.05,
                ),
                curves: &position_curves,
                notes: &[],
            },
        )?;
        chart(
            &bottom,
            &Panel {
                caption: &caption,
                x_desc: "time, s",
                y_desc: "current, mA",
                x: time,
                y: padded(&rows.current_ma, 0.5),
                curves: &current_curves,
                notes: &[],
            },
        )
    })
}

/// Checks `out` against `record` before anything is read or written: an
/// SVG name (or `-`), and never the record itself.
fn check_out(record: &Path, out: &Path) -> Result<()> {
    figure::check_svg_name("--out", out)?;
    if out != Path::new("-") {
        crate::run::outputs::check(&[("--out", out)], &[("--record", record)])?;
    }
    Ok(())
}

pub fn run(args: Args) -> Result<()> {
    check_out(&args.record, &args.out)?;
    let rows = read(&args.record)?;
    let svg = render(&rows)?;
    figure::write(&args.out, &svg)?;
    if args.out != Path::new("-") {
        eprintln!("wrote {}", args.out.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_dither_period_is_read_from_the_signs() {
        // Cut first run, then runs of 3: period 6.
        let signs = [1, -1, -1, -1, 1, 1, 1, -1, -1, -1, 1, 1];
        assert_eq!(dither_period_cycles(&signs), Some(6));
        assert_eq!(dither_period_cycles(&[0; 10]), None);
    }

    #[test]
    fn the_window_mean_removes_a_rectangular_dither() {
        let t: Vec<f64> = (0..12).map(f64::from).collect();
        let v: Vec<f64> = (0..12)
            .map(|k| if (k / 2) % 2 == 0 { 3.0 } else { 1.0 })
            .collect();
        let mean = window_mean(&t, &v, 4);
        assert_eq!(mean.len(), 9);
        assert!(mean.iter().all(|&(_, m)| m == 2.0));
        assert_eq!(mean[0].0, 1.5);
    }
}
