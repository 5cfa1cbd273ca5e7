//! `servod plot-record`: reference, position and current of a `--record`
//! CSV as an SVG, for a person who would rather look than read.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use plotters::prelude::*;

/// Arguments of `servod plot-record`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The CSV written by `servod run --record`.
    #[arg(long, value_name = "FILE.csv")]
    record: PathBuf,
    /// Write the SVG here.
    #[arg(long, value_name = "FILE.svg")]
    out: PathBuf,
}

struct Rows {
    t: Vec<f64>,
    reference_mm: Vec<f64>,
    position_mm: Vec<f64>,
    current_ma: Vec<f64>,
}

fn read(path: &Path) -> Result<Rows> {
    let mut reader =
        csv::Reader::from_path(path).with_context(|| format!("opening {}", path.display()))?;
    let headers = reader.headers()?.clone();
    let col = |name: &str| {
        headers.iter().position(|h| h == name).with_context(|| {
            format!(
                "{}: no column `{name}` (not a servod record?)",
                path.display()
            )
        })
    };
    let (ct, cr, cp, cc) = (
        col("time_s")?,
        col("reference_m")?,
        col("position_m")?,
        col("current_a")?,
    );
    let mut rows = Rows {
        t: Vec::new(),
        reference_mm: Vec::new(),
        position_mm: Vec::new(),
        current_ma: Vec::new(),
    };
    for (i, record) in reader.records().enumerate() {
        let record = record.with_context(|| format!("{}: row {}", path.display(), i + 2))?;
        let num = |c: usize| {
            record
                .get(c)
                .and_then(|v| v.parse::<f64>().ok())
                .unwrap_or(f64::NAN)
        };
        let p = num(cp);
        if !p.is_finite() {
            continue;
        }
        rows.t.push(num(ct));
        rows.reference_mm.push(num(cr) * 1e3);
        rows.position_mm.push(p * 1e3);
        rows.current_ma.push(num(cc) * 1e3);
    }
    if rows.t.len() < 2 {
        bail!(
            "{}: fewer than two rows with a measured position",
            path.display()
        );
    }
    Ok(rows)
}

fn range(values: &[&[f64]]) -> std::ops::Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values
        .iter()
        .flat_map(|s| s.iter())
        .filter(|v| v.is_finite())
    {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    let pad = ((hi - lo) * 0.05).max(1e-6);
    (lo - pad)..(hi + pad)
}

/// Renders `record` to `out`.
pub fn render(record: &Path, out: &Path) -> Result<()> {
    let rows = read(record)?;
    let draw = |e: &dyn std::fmt::Display| anyhow::anyhow!("drawing {}: {e}", out.display());
    let root = SVGBackend::new(out, (1000, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw(&e))?;
    let (top, bottom) = root.split_vertically(440);
    let t_range = rows.t[0]..rows.t[rows.t.len() - 1];
    let mut chart = ChartBuilder::on(&top)
        .caption(
            "servod: reference and actuator position",
            ("sans-serif", 20),
        )
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(
            t_range.clone(),
            range(&[&rows.reference_mm, &rows.position_mm]),
        )
        .map_err(|e| draw(&e))?;
    chart
        .configure_mesh()
        .x_desc("time, s")
        .y_desc("position, mm")
        .draw()
        .map_err(|e| draw(&e))?;
    chart
        .draw_series(LineSeries::new(
            rows.t
                .iter()
                .copied()
                .zip(rows.reference_mm.iter().copied()),
            &BLUE,
        ))
        .map_err(|e| draw(&e))?
        .label("reference")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    chart
        .draw_series(LineSeries::new(
            rows.t.iter().copied().zip(rows.position_mm.iter().copied()),
            &RED,
        ))
        .map_err(|e| draw(&e))?
        .label("position")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| draw(&e))?;
    let mut chart = ChartBuilder::on(&bottom)
        .caption("torque-motor current (with dither)", ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(t_range, range(&[&rows.current_ma]))
        .map_err(|e| draw(&e))?;
    chart
        .configure_mesh()
        .x_desc("time, s")
        .y_desc("current, mA")
        .draw()
        .map_err(|e| draw(&e))?;
    chart
        .draw_series(LineSeries::new(
            rows.t.iter().copied().zip(rows.current_ma.iter().copied()),
            &BLACK,
        ))
        .map_err(|e| draw(&e))?;
    root.present().map_err(|e| draw(&e))?;
    Ok(())
}

pub fn run(args: Args) -> Result<()> {
    render(&args.record, &args.out)?;
    println!("wrote {}", args.out.display());
    Ok(())
}
