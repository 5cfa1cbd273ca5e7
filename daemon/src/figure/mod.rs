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
use plotters::coord::ranged1d::{DefaultFormatting, Ranged};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

mod axis;
mod stroke;

pub use axis::*;
pub use stroke::*;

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

/// A curve of a figure, in data coordinates.
pub struct Curve {
    pub label: Option<String>,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub stroke: Stroke,
    /// Line width, display pixels.
    pub width: f64,
    /// Drawn as separate markers (measured points: circles of this radius,
    /// display pixels) rather than a line.
    pub marker: Option<u32>,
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
            marker: None,
        }
    }

    /// Measured points: circles, no line.
    pub fn points(label: impl Into<String>, points: Vec<(f64, f64)>, color: RGBColor) -> Self {
        Curve {
            marker: Some(4),
            ..Curve::new(label, points, color, Stroke::Solid)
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
            marker: None,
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
        if let Some(r) = curve.marker {
            legend
                .draw(&Circle::new(
                    ((x0 + 17.0 * f64::from(SCALE)) as i32, y as i32),
                    px(r),
                    curve.style(),
                ))
                .map_err(drawing)?;
        }
        let pieces = if curve.marker.is_some() {
            Vec::new()
        } else {
            dash(&swatch, curve.stroke.pattern())
        };
        for piece in pieces {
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
        if let Some(r) = curve.marker {
            let inside = curve.points.iter().filter(|p| {
                let (u, v) = to_px(p);
                p.0.is_finite()
                    && p.1.is_finite()
                    && (0.0..=w).contains(&u)
                    && (0.0..=h).contains(&v)
            });
            chart
                .draw_series(inside.map(|&p| Circle::new(p, px(r), curve.style())))
                .map_err(drawing)?;
            continue;
        }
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
    fn decade_bounds_round_out_to_decades() {
        assert_eq!(decade_bounds(2.08, 66.7), (1.0, 100.0));
        assert_eq!(decade_bounds(1.0, 10.0), (1.0, 10.0));
        assert_eq!(decade_bounds(0.03, 0.5), (0.01, 1.0));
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
