//! How servod draws a figure (`servod analyze plot`, `servod plot-record`):
//! the conventions of a journal figure on top of plotters' SVG backend.
//!
//! * Sub-pixel coordinates: plotters writes integer coordinates, which make
//!   a curve polygonal when the figure is enlarged. Figures are drawn
//!   [`SCALE`] times larger and the SVG's `width`/`height` say the display
//!   size (the `viewBox` keeps the drawing size), so coordinates fall on a
//!   sixteenth of a display pixel.
//! * Ticks: linear axes at 1, 2 or 5 × 10ᵏ with as many decimals as the
//!   step needs, a true minus sign and never "−0"; log axes at every decade
//!   in the range, both ends included, labelled 0.01, 0.1, 1, 10, 100.
//! * Strokes: solid, dashed, dotted and chain (dash-dot) patterns measured
//!   in display pixels along the curve, the same in the curve and in its
//!   legend swatch.
//! * A qualitative palette (Okabe & Ito) rather than a colour ramp.
//!
//! Sizes in this module's API are display pixels; [`px`] converts them to
//! the drawing's.

use std::io::Write;
use std::path::Path;

use anyhow::{anyhow, ensure, Context, Result};
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Drawing pixels per display pixel.
pub const SCALE: u32 = 16;

/// The drawing area of a figure.
pub type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// The font family of every text.
pub const FONT: &str = "sans-serif";

/// `display` pixels in drawing pixels.
pub fn px(display: u32) -> u32 {
    display * SCALE
}

/// `display` pixels in drawing pixels, signed.
pub fn pxi(display: i32) -> i32 {
    display * SCALE as i32
}

/// A plotters error as ours.
pub fn drawing(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("drawing the figure: {e}")
}

/// Draws a `width` × `height` (display pixels) figure with `draw` and
/// returns the SVG text.
pub fn svg(width: u32, height: u32, draw: impl FnOnce(&Area) -> Result<()>) -> Result<String> {
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, (px(width), px(height))).into_drawing_area();
        root.fill(&WHITE).map_err(drawing)?;
        draw(&root)?;
        root.present().map_err(drawing)?;
    }
    let drawn = format!("<svg width=\"{}\" height=\"{}\"", px(width), px(height));
    ensure!(
        text.starts_with(&drawn),
        "plotters' SVG header changed: {}",
        text.lines().next().unwrap_or("")
    );
    Ok(text.replacen(
        &drawn,
        &format!("<svg width=\"{width}\" height=\"{height}\""),
        1,
    ))
}

/// Writes `svg` to `out`: a file, or stdout for `-`.
pub fn write(out: &Path, svg: &str) -> Result<()> {
    if out == Path::new("-") {
        let mut stdout = std::io::stdout().lock();
        stdout
            .write_all(svg.as_bytes())
            .and_then(|()| stdout.flush())
            .context("writing the SVG to stdout")
    } else {
        std::fs::write(out, svg).with_context(|| format!("writing {}", out.display()))
    }
}

/// Refuses an `--out` that would not hold an SVG: a name ending in
/// anything but `.svg` (e.g. `.png`, `.csv`). `-` is stdout.
pub fn check_svg_name(flag: &str, out: &Path) -> Result<()> {
    if out == Path::new("-") {
        return Ok(());
    }
    let is_svg = out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("svg"));
    ensure!(
        is_svg,
        "{flag} {}: servod writes SVG; give a name ending in .svg (or - for stdout)",
        out.display()
    );
    Ok(())
}

/// An axis: where a value falls along it, as a fraction 0..=1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Axis {
    /// Linear from the first to the second value.
    Linear(f64, f64),
    /// Logarithmic from the first to the second value (both > 0).
    Log(f64, f64),
}

impl Axis {
    /// The fraction of the axis at `value`.
    pub fn unit(&self, value: f64) -> f64 {
        match *self {
            Axis::Linear(lo, hi) => (value - lo) / (hi - lo),
            Axis::Log(lo, hi) => (value / lo).ln() / (hi / lo).ln(),
        }
    }

    /// The value at fraction `unit` of the axis.
    pub fn value(&self, unit: f64) -> f64 {
        match *self {
            Axis::Linear(lo, hi) => lo + unit * (hi - lo),
            Axis::Log(lo, hi) => lo * (hi / lo).powf(unit),
        }
    }

    /// The tick label of `value` on this axis.
    pub fn label(&self, value: f64) -> String {
        match *self {
            Axis::Linear(lo, hi) => tick_label(value, linear_ticks(lo, hi).1),
            Axis::Log(..) => decade_label(value),
        }
    }
}

/// A plotters coordinate with our ticks: bold (labelled) and light ones.
/// (plotters' own `with_key_points` loses the value formatter of an f64
/// axis, which the mesh needs even when it is given a label formatter.)
pub struct Ticked<R> {
    inner: R,
    bold: Vec<f64>,
    light: Vec<f64>,
}

impl<R: Ranged<ValueType = f64>> Ranged for Ticked<R> {
    type ValueType = f64;
    type FormatOption = DefaultFormatting;

    fn range(&self) -> std::ops::Range<f64> {
        self.inner.range()
    }

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.bold.clone()
        }
    }

    fn axis_pixel_range(&self, limit: (i32, i32)) -> std::ops::Range<i32> {
        self.inner.axis_pixel_range(limit)
    }
}

/// A linear plotters axis from `lo` to `hi` with [`linear_ticks`].
pub fn linear_coord(lo: f64, hi: f64) -> Ticked<plotters::coord::types::RangedCoordf64> {
    Ticked {
        inner: (lo..hi).into(),
        bold: linear_ticks(lo, hi).0,
        light: Vec::new(),
    }
}

/// A log plotters axis from `lo` to `hi` with [`decades`] and
/// [`log_minor_ticks`].
pub fn log_coord(lo: f64, hi: f64) -> Ticked<plotters::coord::combinators::LogCoord<f64>> {
    Ticked {
        inner: (lo..hi).log_scale().into(),
        bold: decades(lo, hi),
        light: log_minor_ticks(lo, hi),
    }
}

/// Ticks at 1, 2 or 5 × 10ᵏ (3 × 10ᵏ where that divides the range) from
/// `lo` to `hi`, at most 9 of them, and the decimals their step needs.
pub fn linear_ticks(lo: f64, hi: f64) -> (Vec<f64>, usize) {
    let span = hi - lo;
    if !(span > 0.0 && span.is_finite()) {
        return (vec![lo], 0);
    }
    let raw = span / 6.0;
    let decade = 10f64.powf(raw.log10().floor());
    // 3 × 10ᵏ only where it divides the range (degrees: 0..180 by 30).
    let whole = |x: f64| (x - x.round()).abs() < 1e-9;
    let step = [1.0, 2.0, 3.0, 5.0, 10.0]
        .iter()
        .map(|m| m * decade)
        .filter(|s| (*s / decade - 3.0).abs() > 0.5 || (whole(span / s) && whole(lo / s)))
        .find(|s| span / s <= 8.0)
        .unwrap_or(10.0 * decade);
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    let ticks = (first..=last).map(|k| k as f64 * step).collect();
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    (ticks, decimals)
}

/// `value` with `decimals` decimals, a true minus sign, and zero unsigned.
pub fn tick_label(value: f64, decimals: usize) -> String {
    let text = format!("{value:.decimals$}");
    let zero = text
        .trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.');
    if zero {
        text.trim_start_matches('-').to_owned()
    } else {
        text.replace('-', "\u{2212}")
    }
}

/// The decades 10ᵏ within [`lo`, `hi`], both ends included when they are
/// decades.
pub fn decades(lo: f64, hi: f64) -> Vec<f64> {
    let first = (lo.log10() - 1e-9).ceil() as i32;
    let last = (hi.log10() + 1e-9).floor() as i32;
    (first..=last).map(|k| 10f64.powi(k)).collect()
}

/// The minor ticks of a log axis: 2…9 × 10ᵏ within [`lo`, `hi`].
pub fn log_minor_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let first = lo.log10().floor() as i32;
    let last = hi.log10().ceil() as i32;
    (first..last)
        .flat_map(|k| (2..10).map(move |m| f64::from(m) * 10f64.powi(k)))
        .filter(|v| *v > lo && *v < hi)
        .collect()
}

/// A decade as a person writes it: 0.01, 0.1, 1, 10, 100.
pub fn decade_label(value: f64) -> String {
    let k = value.log10().round() as i32;
    if (-4..=5).contains(&k) {
        format!("{:.*}", k.min(0).unsigned_abs() as usize, 10f64.powi(k))
    } else {
        format!("1e{k}")
    }
}

/// How a curve is stroked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stroke {
    /// Continuous.
    Solid,
    /// Broken line.
    Dashed,
    /// Dots.
    Dotted,
    /// Chain line (dash-dot), as the paper draws its equivalent transfer
    /// functions.
    Chain,
}

impl Stroke {
    /// On and off lengths in display pixels (empty: solid).
    pub fn pattern(self) -> &'static [f64] {
        match self {
            Stroke::Solid => &[],
            Stroke::Dashed => &[9.0, 5.0],
            Stroke::Dotted => &[2.0, 3.5],
            Stroke::Chain => &[13.0, 4.0, 2.5, 4.0],
        }
    }
}

/// Cuts the polyline `points` (display pixels) into the pieces that a
/// stroke of `pattern` draws, measuring along the line.
pub fn dash(points: &[(f64, f64)], pattern: &[f64]) -> Vec<Vec<(f64, f64)>> {
    if pattern.is_empty() || points.len() < 2 {
        return vec![points.to_vec()];
    }
    let mut pieces = Vec::new();
    let mut current: Vec<(f64, f64)> = vec![points[0]];
    let (mut index, mut left) = (0usize, pattern[0]);
    let on = |i: usize| i % 2 == 0;
    for pair in points.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let length = (b.0 - a.0).hypot(b.1 - a.1);
        let mut done = 0.0;
        while length - done > left {
            done += left;
            let t = done / length;
            let p = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            if on(index) {
                current.push(p);
                pieces.push(std::mem::take(&mut current));
            } else {
                current = vec![p];
            }
            index = (index + 1) % pattern.len();
            left = pattern[index];
        }
        left -= length - done;
        if on(index) {
            current.push(b);
        }
    }
    if on(index) && current.len() > 1 {
        pieces.push(current);
    }
    pieces
}

/// The parts of the polyline `points` inside the box `[0, w] × [0, h]`
/// (each segment cut where it leaves or enters, Liang–Barsky).
pub fn clip(points: &[(f64, f64)], w: f64, h: f64) -> Vec<Vec<(f64, f64)>> {
    let mut parts: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut current: Vec<(f64, f64)> = Vec::new();
    for pair in points.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        let mut inside = true;
        for (p, q) in [(-dx, a.0), (dx, w - a.0), (-dy, a.1), (dy, h - a.1)] {
            if p == 0.0 {
                inside &= q >= 0.0;
            } else {
                let t = q / p;
                if p < 0.0 {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
            }
        }
        if !inside || t0 > t1 {
            if current.len() > 1 {
                parts.push(std::mem::take(&mut current));
            }
            current.clear();
            continue;
        }
        let start = (a.0 + t0 * dx, a.1 + t0 * dy);
        let end = (a.0 + t1 * dx, a.1 + t1 * dy);
        if current.last() != Some(&start) {
            if current.len() > 1 {
                parts.push(std::mem::take(&mut current));
            }
            current = vec![start];
        }
        current.push(end);
        if t1 < 1.0 {
            parts.push(std::mem::take(&mut current));
        }
    }
    if current.len() > 1 {
        parts.push(current);
    }
    parts
}

/// Colour `i` of a qualitative palette (Okabe & Ito's, without yellow,
/// which is too light on white).
pub fn palette(i: usize) -> RGBColor {
    const COLOURS: [RGBColor; 6] = [
        RGBColor(0, 114, 178),   // blue
        RGBColor(213, 94, 0),    // vermillion
        RGBColor(0, 158, 115),   // bluish green
        RGBColor(204, 121, 167), // reddish purple
        RGBColor(230, 159, 0),   // orange
        RGBColor(86, 180, 233),  // sky blue
    ];
    COLOURS[i % COLOURS.len()]
}

/// A curve of a figure, in data coordinates.
pub struct Curve {
    pub label: Option<String>,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub stroke: Stroke,
    /// Line width, display pixels.
    pub width: f64,
}

impl Curve {
    pub fn new(
        label: impl Into<String>,
        points: Vec<(f64, f64)>,
        color: RGBColor,
        stroke: Stroke,
    ) -> Self {
        Curve {
            label: Some(label.into()),
            points,
            color,
            stroke,
            width: 2.0,
        }
    }

    /// A thin grey reference line (an asymptote, a marked abscissa).
    pub fn reference(label: Option<String>, points: Vec<(f64, f64)>, stroke: Stroke) -> Self {
        Curve {
            label,
            points,
            color: RGBColor(90, 90, 90),
            stroke,
            width: 1.25,
        }
    }

    fn style(&self) -> ShapeStyle {
        ShapeStyle::from(self.color).stroke_width((self.width * f64::from(SCALE)).round() as u32)
    }
}

/// A text written beside a curve (a direct label), in data coordinates.
pub struct Note {
    pub text: String,
    pub at: (f64, f64),
    pub color: RGBColor,
}

/// One panel: axes, curves, notes; the legend goes below the axes, where
/// no curve can run into it.
pub struct Panel<'a> {
    pub caption: &'a str,
    pub x_desc: &'a str,
    pub y_desc: &'a str,
    pub x: Axis,
    pub y: Axis,
    pub curves: &'a [Curve],
    pub notes: &'a [Note],
}

/// Legend entries per row.
const LEGEND_COLUMNS: usize = 2;
/// Height of one legend row, display pixels.
const LEGEND_ROW: u32 = 19;
/// Width of the plot's y label area and left margin, display pixels.
const Y_LABEL_AREA: u32 = 65;
const MARGIN: u32 = 12;

/// Draws `panel` on `area`: the axes and curves above, the legend below.
pub fn chart(area: &Area, panel: &Panel) -> Result<()> {
    let entries: Vec<&Curve> = panel.curves.iter().filter(|c| c.label.is_some()).collect();
    let rows = entries.len().div_ceil(LEGEND_COLUMNS) as u32;
    let legend_height = if rows == 0 { 0 } else { rows * LEGEND_ROW + 8 };
    let (_, height) = area.dim_in_pixel();
    let (plot, legend) = area.split_vertically(height - px(legend_height));
    match panel.x {
        Axis::Linear(lo, hi) => axes(&plot, panel, linear_coord(lo, hi))?,
        Axis::Log(lo, hi) => axes(&plot, panel, log_coord(lo, hi))?,
    }
    let text = (FONT, f64::from(px(13))).into_font();
    let column = (legend.dim_in_pixel().0 - px(Y_LABEL_AREA + MARGIN)) / LEGEND_COLUMNS as u32;
    for (i, curve) in entries.iter().enumerate() {
        let x0 = f64::from(px(Y_LABEL_AREA + MARGIN) + column * (i % LEGEND_COLUMNS) as u32);
        let y = f64::from(px(LEGEND_ROW * (i / LEGEND_COLUMNS) as u32
            + LEGEND_ROW / 2
            + 4));
        let swatch = [(0.0, 0.0), (34.0, 0.0)];
        for piece in dash(&swatch, curve.stroke.pattern()) {
            let path: Vec<(i32, i32)> = piece
                .iter()
                .map(|&(u, _)| ((x0 + u * f64::from(SCALE)) as i32, y as i32))
                .collect();
            legend
                .draw(&PathElement::new(path, curve.style()))
                .map_err(drawing)?;
        }
        let label = curve.label.as_deref().unwrap_or_default();
        legend
            .draw(&Text::new(
                label.to_owned(),
                (x0 as i32 + pxi(42), y as i32),
                TextStyle::from(text.clone()).pos(Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(drawing)?;
    }
    Ok(())
}

/// The axes, grid, curves and notes of `panel` with the x coordinate `x`
/// (linear or log, with its ticks bound).
fn axes<X>(area: &Area, panel: &Panel, x: X) -> Result<()>
where
    X: Ranged<ValueType = f64, FormatOption = DefaultFormatting>,
{
    let Axis::Linear(y_lo, y_hi) = panel.y else {
        anyhow::bail!("log y axes are not drawn");
    };
    let mut builder = ChartBuilder::on(area);
    if !panel.caption.is_empty() {
        builder.caption(panel.caption, (FONT, f64::from(px(18))));
    }
    let mut chart = builder
        .margin(px(MARGIN))
        .margin_right(px(28))
        .x_label_area_size(px(45))
        .y_label_area_size(px(Y_LABEL_AREA))
        .build_cartesian_2d(x, linear_coord(y_lo, y_hi))
        .map_err(drawing)?;
    let (x_axis, y_axis) = (panel.x, panel.y);
    let x_label = move |v: &f64| x_axis.label(*v);
    let y_label = move |v: &f64| y_axis.label(*v);
    chart
        .configure_mesh()
        .x_desc(panel.x_desc)
        .y_desc(panel.y_desc)
        .x_labels(40)
        .y_labels(40)
        .x_label_formatter(&x_label)
        .y_label_formatter(&y_label)
        .label_style((FONT, f64::from(px(14))))
        .axis_desc_style((FONT, f64::from(px(16))))
        .axis_style(ShapeStyle::from(BLACK).stroke_width(SCALE))
        .set_all_tick_mark_size(px(5))
        .light_line_style(ShapeStyle::from(RGBColor(240, 240, 240)).stroke_width(SCALE))
        .bold_line_style(ShapeStyle::from(RGBColor(215, 215, 215)).stroke_width(SCALE))
        .draw()
        .map_err(drawing)?;
    // Curves: clipped to the axes and stroked in display-pixel space, so
    // that a dash is as long on a steep curve as on a flat one.
    let (w, h) = chart.plotting_area().dim_in_pixel();
    let (w, h) = (f64::from(w / SCALE), f64::from(h / SCALE));
    let to_px = |&(x, y): &(f64, f64)| (x_axis.unit(x) * w, y_axis.unit(y) * h);
    let to_data = |&(u, v): &(f64, f64)| (x_axis.value(u / w), y_axis.value(v / h));
    for curve in panel.curves {
        // A non-finite point (no measurement) is a gap in the curve.
        let runs = curve
            .points
            .split(|p| !(p.0.is_finite() && p.1.is_finite()))
            .map(|run| run.iter().map(to_px).collect::<Vec<_>>());
        for part in runs.flat_map(|run| clip(&run, w, h)) {
            for piece in dash(&part, curve.stroke.pattern()) {
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        piece.iter().map(to_data).collect::<Vec<_>>(),
                        curve.style(),
                    )))
                    .map_err(drawing)?;
            }
        }
    }
    for note in panel.notes {
        chart
            .draw_series(std::iter::once(Text::new(
                note.text.clone(),
                note.at,
                (FONT, f64::from(px(12)))
                    .into_font()
                    .color(&note.color)
                    .pos(Pos::new(HPos::Left, VPos::Bottom)),
            )))
            .map_err(drawing)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_ticks_are_round_and_labelled_without_minus_zero() {
        let (ticks, decimals) = linear_ticks(-0.26, 0.26);
        assert_eq!(decimals, 1);
        let labels: Vec<String> = ticks.iter().map(|t| tick_label(*t, decimals)).collect();
        assert_eq!(labels, ["\u{2212}0.2", "\u{2212}0.1", "0.0", "0.1", "0.2"]);
        assert_eq!(tick_label(-1e-17, 2), "0.00");
        let (ticks, decimals) = linear_ticks(-90.0, 0.0);
        assert_eq!((ticks.len(), decimals), (5, 0));
        assert_eq!(linear_ticks(0.0, 180.0).0.len(), 7);
        assert_eq!(linear_ticks(-1.0, 1.0).0.len(), 5);
    }

    #[test]
    fn decades_include_both_ends() {
        let d = decades(0.01, 100.0);
        let labels: Vec<String> = d.iter().map(|v| decade_label(*v)).collect();
        assert_eq!(labels, ["0.01", "0.1", "1", "10", "100"]);
        assert_eq!(log_minor_ticks(0.01, 0.1).len(), 8);
    }

    #[test]
    fn a_dashed_line_is_on_for_its_dashes() {
        let pieces = dash(&[(0.0, 0.0), (30.0, 0.0)], &[10.0, 5.0]);
        let spans: Vec<(f64, f64)> = pieces.iter().map(|p| (p[0].0, p[p.len() - 1].0)).collect();
        assert_eq!(spans, [(0.0, 10.0), (15.0, 25.0)]);
        assert_eq!(dash(&[(0.0, 0.0), (1.0, 1.0)], &[]).len(), 1);
    }

    #[test]
    fn clipping_keeps_what_is_inside() {
        let parts = clip(
            &[(-10.0, 5.0), (10.0, 5.0), (10.0, 20.0), (5.0, 5.0)],
            10.0,
            10.0,
        );
        assert_eq!(parts[0], [(0.0, 5.0), (10.0, 5.0), (10.0, 10.0)]);
        assert_eq!(parts.len(), 2);
        let (start, end) = (parts[1][0], parts[1][1]);
        assert!((start.0 - 20.0 / 3.0).abs() < 1e-12 && (start.1 - 10.0).abs() < 1e-12);
        assert_eq!(end, (5.0, 5.0));
    }

    #[test]
    fn only_svg_names_are_taken() {
        assert!(check_svg_name("--out", Path::new("a.SVG")).is_ok());
        assert!(check_svg_name("--out", Path::new("-")).is_ok());
        assert!(check_svg_name("--out", Path::new("a.png")).is_err());
        assert!(check_svg_name("--out", Path::new("record.csv")).is_err());
    }
}
