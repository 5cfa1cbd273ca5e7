//! `servod analyze plot FIGURE --out FILE.svg`: the paper's figures 1, 2, 4,
//! 5, 7, 8, 9 and 10 redrawn from this project's own computation, as SVG
//! (plotters' SVG backend writes text as `<text>` elements and needs no
//! font files).
//!
//! Every plotted value comes from `firmware-model`; this file only samples
//! the functions and draws the curves.

use std::f64::consts::{FRAC_1_SQRT_2, PI};
use std::ops::Range;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};
use firmware_model::analysis::dither::Dither;
use firmware_model::analysis::frequency_response::{eq33_gain, eq33_phase_rad, FrequencyResponse};
use firmware_model::analysis::segment::{straight_solutions, Line, Segment};
use firmware_model::analysis::static_load;
use firmware_model::analysis::trapezoid::Trapezoid;
use plotters::coord::ranged1d::{AsRangedCoord, Ranged, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Arguments of `servod analyze plot`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Which figure of the paper to draw.
    #[arg(value_enum)]
    figure: Figure,
    /// Write the SVG here.
    #[arg(long, value_name = "FILE.svg")]
    out: PathBuf,
}

/// The figures that can be drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Figure {
    /// Fig. 1: q against tau1 while the orifice opens (Eqs. 4-5).
    #[value(name = "fig1", alias = "1")]
    Fig1,
    /// Fig. 2: q against tau2 while the orifice closes (Eqs. 10-11).
    #[value(name = "fig2", alias = "2")]
    Fig2,
    /// Fig. 4: input trapezoid and q over a half period for several m Omega.
    #[value(name = "fig4", alias = "4")]
    Fig4,
    /// Fig. 5: gain q1 and phase phi1 against m Omega, with Eq. 33.
    #[value(name = "fig5", alias = "5")]
    Fig5,
    /// Fig. 7: zeta against m Omega with y_d/y_m as parameter.
    #[value(name = "fig7", alias = "7")]
    Fig7,
    /// Fig. 8: alpha against m Omega.
    #[value(name = "fig8", alias = "8")]
    Fig8,
    /// Fig. 9: q_T against lambda with y_d/y_m as parameter, m Omega = 5.
    #[value(name = "fig9", alias = "9")]
    Fig9,
    /// Fig. 10: beta against m Omega.
    #[value(name = "fig10", alias = "10")]
    Fig10,
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

fn drawing(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow!("drawing the figure: {e}")
}

/// How a curve is stroked.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Stroke {
    Solid,
    /// Broken line.
    Dashed,
    /// Chain line (dash-dot), as the paper draws its equivalent transfer
    /// functions.
    Chain,
}

struct Curve {
    label: Option<String>,
    points: Vec<(f64, f64)>,
    color: RGBColor,
    stroke: Stroke,
}

impl Curve {
    fn new(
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
        }
    }

    fn unlabelled(points: Vec<(f64, f64)>, color: RGBColor, stroke: Stroke) -> Self {
        Curve {
            label: None,
            points,
            color,
            stroke,
        }
    }
}

const FONT: &str = "sans-serif";

/// One colour per curve, from blue to red.
fn palette(i: usize, n: usize) -> RGBColor {
    let t = if n > 1 {
        i as f64 / (n - 1) as f64
    } else {
        0.0
    };
    let lerp = |a: f64, b: f64| (a + (b - a) * t).round() as u8;
    RGBColor(lerp(20.0, 200.0), lerp(60.0, 30.0), lerp(200.0, 40.0))
}

/// Log-spaced samples over [lo, hi].
fn log_samples(lo: f64, hi: f64, per_decade: usize) -> Vec<f64> {
    let decades = (hi / lo).log10();
    let n = (decades * per_decade as f64).round() as usize;
    (0..=n)
        .map(|k| lo * 10f64.powf(decades * k as f64 / n as f64))
        .collect()
}

/// Linear samples over [lo, hi].
fn samples(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..=n)
        .map(|k| lo + (hi - lo) * k as f64 / n as f64)
        .collect()
}

/// Draws `curves` on one chart with axes `x` (linear or log) and `y`.
#[allow(clippy::too_many_arguments)]
fn chart<X>(
    area: &Area,
    caption: &str,
    x_desc: &str,
    y_desc: &str,
    x: X,
    y: Range<f64>,
    curves: &[Curve],
    legend: SeriesLabelPosition,
) -> Result<()>
where
    X: AsRangedCoord<Value = f64>,
    X::CoordDescType: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 20))
        .margin(12)
        .margin_right(36)
        .x_label_area_size(45)
        .y_label_area_size(65)
        .build_cartesian_2d(x, y)
        .map_err(drawing)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(200, 200, 200))
        .draw()
        .map_err(drawing)?;
    let mut any_label = false;
    for curve in curves {
        let color = curve.color;
        let style = ShapeStyle::from(color).stroke_width(2);
        let points = curve.points.clone();
        let annotation = match curve.stroke {
            Stroke::Solid => chart
                .draw_series(LineSeries::new(points, style))
                .map_err(drawing)?,
            Stroke::Dashed => chart
                .draw_series(DashedLineSeries::new(points, 10, 6, style))
                .map_err(drawing)?,
            Stroke::Chain => {
                chart
                    .draw_series(DottedLineSeries::new(points.clone(), 17, 22, move |c| {
                        Circle::new(c, 1, ShapeStyle::from(color).filled())
                    }))
                    .map_err(drawing)?;
                chart
                    .draw_series(DashedLineSeries::new(points, 14, 8, style))
                    .map_err(drawing)?
            }
        };
        if let Some(label) = &curve.label {
            any_label = true;
            let stroke = curve.stroke;
            annotation.label(label.clone()).legend(move |(x, y)| {
                let s = ShapeStyle::from(color).stroke_width(2);
                let path = match stroke {
                    Stroke::Solid => vec![(x, y), (x + 24, y)],
                    _ => vec![(x, y), (x + 9, y)],
                };
                PathElement::new(path, s)
            });
        }
    }
    if any_label {
        chart
            .configure_series_labels()
            .position(legend)
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .draw()
            .map_err(drawing)?;
    }
    Ok(())
}

/// The y range that holds every curve, padded by 5 %.
fn y_range(curves: &[Curve], floor: Option<f64>) -> Range<f64> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for c in curves {
        for &(_, y) in &c.points {
            lo = lo.min(y);
            hi = hi.max(y);
        }
    }
    if let Some(f) = floor {
        lo = lo.min(f);
    }
    let pad = 0.05 * (hi - lo);
    (lo - if floor == Some(lo) { 0.0 } else { pad })..(hi + pad)
}

/// Renders one figure into `path`.
pub fn render(figure: Figure, path: &Path) -> Result<()> {
    let root = SVGBackend::new(path, (860, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(drawing)?;
    match figure {
        Figure::Fig1 => fig1(&root)?,
        Figure::Fig2 => fig2(&root)?,
        Figure::Fig4 => fig4(&root)?,
        Figure::Fig5 => fig5(&root)?,
        Figure::Fig7 => fig7(&root)?,
        Figure::Fig8 => fig8(&root)?,
        Figure::Fig9 => fig9(&root)?,
        Figure::Fig10 => fig10(&root)?,
    }
    root.present()
        .map_err(drawing)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

pub fn run(args: Args) -> Result<()> {
    render(args.figure, &args.out)
}

/// m and ν of Figs. 1 and 2 (mν = 1, φ = 3).
const FIG12_M: f64 = 1.0;
const FIG12_NU: f64 = 1.0;

/// The two straight solutions q = ν τ (mν/4)(s ± φ) of Eqs. 4 (s = −1) and
/// 10 (s = +1) as slopes dq/dτ: the "+" one and the "−" one.
fn straight_slopes(sign: f64) -> (f64, f64) {
    let w = straight_solutions(FIG12_M * FIG12_NU);
    let (plus, minus) = if sign > 0.0 {
        (w.closing, w.closing_invalid)
    } else {
        (w.opening, w.opening_invalid)
    };
    (FIG12_NU * plus, FIG12_NU * minus)
}

fn fig1(root: &Area) -> Result<()> {
    let tau_max = 3.0;
    let (plus, minus) = straight_slopes(-1.0);
    let mut curves = vec![
        Curve::new(
            "Eq. 4: q = ντ₁(mν/4)(−1 + φ)",
            vec![(0.0, 0.0), (tau_max, plus * tau_max)],
            BLACK,
            Stroke::Dashed,
        ),
        Curve::new(
            "Eq. 4: q = ντ₁(mν/4)(−1 − φ), q < 0: not valid",
            vec![(0.0, 0.0), (1.5 / -minus, 1.5 * minus / -minus)],
            RGBColor(120, 120, 120),
            Stroke::Dashed,
        ),
    ];
    let starts = [
        (0.5, 0.0),
        (0.5, 0.6),
        (0.5, 1.2),
        (0.5, 1.8),
        (1.5, 0.0),
        (1.5, 1.8),
    ];
    for (i, &(tau1_a, q_a)) in starts.iter().enumerate() {
        let seg = Segment::solve(
            FIG12_M,
            0.0,
            Line {
                eta0: FIG12_NU * tau1_a,
                nu: FIG12_NU,
                duration: tau_max - tau1_a,
            },
            q_a,
        )?;
        let points = samples(0.0, tau_max - tau1_a, 200)
            .into_iter()
            .map(|t| (tau1_a + t, seg.q(t)))
            .collect();
        curves.push(Curve::new(
            format!("Eq. 5 from q_A = {q_a} at τ₁ = {tau1_a}"),
            points,
            palette(i, starts.len()),
            Stroke::Solid,
        ));
    }
    chart(
        root,
        "Fig. 1  Opening the orifice: q against τ₁ (mν = 1)",
        "τ₁ = τ + η₀/ν",
        "q",
        0.0..tau_max,
        -1.5..2.0,
        &curves,
        SeriesLabelPosition::LowerRight,
    )
}

fn fig2(root: &Area) -> Result<()> {
    let tau_max = 3.0;
    let (plus, minus) = straight_slopes(1.0);
    let mut curves = vec![
        Curve::new(
            "Eq. 10: q = ντ₂(mν/4)(1 + φ)",
            vec![(0.0, 0.0), (tau_max, plus * tau_max)],
            BLACK,
            Stroke::Dashed,
        ),
        Curve::new(
            "Eq. 10: q = ντ₂(mν/4)(1 − φ), q < 0: not valid",
            vec![(0.0, 0.0), (tau_max, minus * tau_max)],
            RGBColor(120, 120, 120),
            Stroke::Dashed,
        ),
    ];
    let starts = [
        (3.0, 0.0),
        (3.0, 1.0),
        (3.0, 2.0),
        (3.0, 4.0),
        (1.5, 0.0),
        (1.5, 3.0),
    ];
    for (i, &(tau2_c, q_c)) in starts.iter().enumerate() {
        let seg = Segment::solve(
            FIG12_M,
            0.0,
            Line {
                eta0: FIG12_NU * tau2_c,
                nu: -FIG12_NU,
                duration: tau2_c,
            },
            q_c,
        )?;
        let points = samples(0.0, tau2_c, 200)
            .into_iter()
            .map(|t| (tau2_c - t, seg.q(t)))
            .collect();
        curves.push(Curve::new(
            format!("Eq. 11 from q_C = {q_c} at τ₂ = {tau2_c}"),
            points,
            palette(i, starts.len()),
            Stroke::Solid,
        ));
    }
    chart(
        root,
        "Fig. 2  Closing the orifice: q against τ₂ (mν = 1; time runs to the left)",
        "τ₂ = η₀/ν − τ",
        "q",
        0.0..tau_max,
        -1.5..4.5,
        &curves,
        SeriesLabelPosition::UpperLeft,
    )
}

fn fig4(root: &Area) -> Result<()> {
    let fr = FrequencyResponse::new();
    let trapezoid = Trapezoid::optimal();
    let thetas = samples(0.0, PI, 360);
    let mut curves = vec![Curve::new(
        "input y/y₀ (optimal trapezoid)",
        thetas
            .iter()
            .map(|&t| (t.to_degrees(), trapezoid.value(t)))
            .collect(),
        BLACK,
        Stroke::Dashed,
    )];
    let m_omegas = [0.1, 0.3, 1.0, 3.0, 10.0];
    for (i, &m_omega) in m_omegas.iter().enumerate() {
        let response = fr.half_period(m_omega)?;
        curves.push(Curve::new(
            format!("q, mΩ = {m_omega}"),
            thetas
                .iter()
                .map(|&t| (t.to_degrees(), response.q(t)))
                .collect(),
            palette(i, m_omegas.len()),
            Stroke::Solid,
        ));
    }
    chart(
        root,
        "Fig. 4  Velocity responses to the trapezoidal input over a half period",
        "θ = ωt, deg",
        "y/y₀,  q",
        0.0..180.0,
        0.0..1.0,
        &curves,
        SeriesLabelPosition::UpperRight,
    )
}

fn fig5(root: &Area) -> Result<()> {
    let fr = FrequencyResponse::new();
    let m_omegas = log_samples(0.01, 100.0, 20);
    let mut gain = Vec::new();
    let mut phase = Vec::new();
    for &m in &m_omegas {
        let p = fr.point(m)?;
        gain.push((m, p.gain));
        phase.push((m, p.phase_rad.to_degrees()));
    }
    let (top, bottom) = root.split_vertically(300);
    let blue = RGBColor(20, 60, 200);
    let red = RGBColor(200, 30, 40);
    chart(
        &top,
        "Fig. 5  Normalized gain and phase of the frequency response",
        "mΩ",
        "gain q₁",
        (0.01f64..100.0).log_scale(),
        0.0..0.8,
        &[
            Curve::new("q₁ (trapezoids, exact)", gain, blue, Stroke::Solid),
            Curve::new(
                "Eq. 33: (1/√2)/√(1 + (mΩ/3)²)",
                m_omegas.iter().map(|&m| (m, eq33_gain(m))).collect(),
                blue,
                Stroke::Chain,
            ),
        ],
        SeriesLabelPosition::LowerLeft,
    )?;
    chart(
        &bottom,
        "",
        "mΩ",
        "phase φ₁, deg",
        (0.01f64..100.0).log_scale(),
        -90.0..0.0,
        &[
            Curve::new("φ₁ (trapezoids, exact)", phase, red, Stroke::Solid),
            Curve::new(
                "Eq. 33: −atan(mΩ/3)",
                m_omegas
                    .iter()
                    .map(|&m| (m, eq33_phase_rad(m).to_degrees()))
                    .collect(),
                red,
                Stroke::Chain,
            ),
        ],
        SeriesLabelPosition::LowerLeft,
    )
}

fn fig7(root: &Area) -> Result<()> {
    let d = Dither::new();
    let m_omegas = log_samples(0.01, 100.0, 20);
    let ratios = [-0.8, -0.6, -0.4, -0.2, 0.0, 0.2, 0.4, 0.6, 0.8, 1.0];
    let mut curves = Vec::new();
    for (i, &r) in ratios.iter().enumerate() {
        let mut points = Vec::with_capacity(m_omegas.len());
        for &m in &m_omegas {
            points.push((m, d.zeta(m, r)?.total()));
        }
        curves.push(Curve::new(
            format!("y_d/y_m = {r}"),
            points,
            palette(i, ratios.len()),
            Stroke::Solid,
        ));
    }
    let range = y_range(&curves, Some(0.0));
    // Eq. 44's broken lines for mΩ = 5, λ = 0.6.
    let (primed, double_primed) = static_load::eq44_m_omega(5.0, 0.6);
    for (m, label) in [
        (5.0, "mΩ = 5".to_string()),
        (primed, format!("(mΩ)′ = {primed:.3} (λ = 0.6)")),
        (double_primed, format!("(mΩ)″ = {double_primed:.3}")),
    ] {
        curves.push(Curve::new(
            label,
            vec![(m, range.start), (m, range.end)],
            RGBColor(90, 90, 90),
            Stroke::Dashed,
        ));
    }
    chart(
        root,
        "Fig. 7  ζ (half wave A–D) against mΩ, parameter y_d/y_m",
        "mΩ",
        "ζ",
        (0.01f64..100.0).log_scale(),
        range,
        &curves,
        SeriesLabelPosition::UpperRight,
    )
}

fn fig8(root: &Area) -> Result<()> {
    let d = Dither::new();
    let m_omegas = log_samples(0.01, 100.0, 20);
    let mut points = Vec::new();
    for &m in &m_omegas {
        points.push((m, d.alpha(m)?));
    }
    chart(
        root,
        "Fig. 8  DC gain α with dither against mΩ",
        "mΩ",
        "α = dq_T / d(y_d/y₀)",
        (0.01f64..100.0).log_scale(),
        0.0..0.8,
        &[
            Curve::new("α", points, RGBColor(20, 60, 200), Stroke::Solid),
            Curve::new(
                "1/√2 (mΩ → 0)",
                vec![(0.01, FRAC_1_SQRT_2), (100.0, FRAC_1_SQRT_2)],
                BLACK,
                Stroke::Dashed,
            ),
        ],
        SeriesLabelPosition::LowerLeft,
    )
}

fn fig9(root: &Area) -> Result<()> {
    let d = Dither::new();
    let m_omega = 5.0;
    let loads = samples(-0.99, 0.99, 198);
    let ratios = [-1.0, -0.6, -0.2, 0.0, 0.2, 0.6, 1.0];
    let mut curves = Vec::new();
    for (i, &r) in ratios.iter().enumerate() {
        let mut points = Vec::with_capacity(loads.len());
        for &l in &loads {
            points.push((l, d.average_velocity(m_omega, r, l)?));
        }
        curves.push(Curve::new(
            format!("y_d/y_m = {r}"),
            points,
            palette(i, ratios.len()),
            Stroke::Solid,
        ));
    }
    let beta = static_load::beta(&d, m_omega)?;
    curves.push(Curve::new(
        format!("Eq. 46 at y_d = 0: q_T = −βλ, β = {beta:.4}"),
        vec![(-0.99, 0.99 * beta), (0.99, -0.99 * beta)],
        BLACK,
        Stroke::Dashed,
    ));
    curves.push(Curve::unlabelled(
        vec![(-1.0, 0.0), (1.0, 0.0)],
        RGBColor(150, 150, 150),
        Stroke::Solid,
    ));
    let range = y_range(&curves, None);
    chart(
        root,
        "Fig. 9  Static characteristics with dither, mΩ = 5",
        "λ = (P_l/A_a)/(p_s − F_l/A_a)",
        "q_T",
        -1.0..1.0,
        range,
        &curves,
        SeriesLabelPosition::UpperRight,
    )
}

fn fig10(root: &Area) -> Result<()> {
    let d = Dither::new();
    let m_omegas = log_samples(0.01, 100.0, 20);
    let mut points = Vec::new();
    for &m in &m_omegas {
        points.push((m, static_load::beta(&d, m)?));
    }
    chart(
        root,
        "Fig. 10  Load slope β against mΩ",
        "mΩ",
        "β = −∂q_T/∂λ",
        (0.01f64..100.0).log_scale(),
        0.0..0.26,
        &[Curve::new(
            "β",
            points,
            RGBColor(200, 30, 40),
            Stroke::Solid,
        )],
        SeriesLabelPosition::LowerLeft,
    )
}
