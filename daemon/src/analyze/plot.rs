//! `servod analyze plot FIGURE --out FILE.svg`: the paper's figures 1, 2, 4,
//! 5, 7, 8, 9 and 10 redrawn from this project's own computation, as SVG
//! (plotters' SVG backend writes text as `<text>` elements and needs no
//! font files).
//!
//! Every plotted value comes from `firmware-model`; this file only samples
//! the functions and draws the curves.

use std::f64::consts::{FRAC_1_SQRT_2, PI};
use std::path::PathBuf;

use anyhow::Result;
use firmware_model::analysis::dither::Dither;
use firmware_model::analysis::frequency_response::{eq33_gain, eq33_phase_rad, FrequencyResponse};
use firmware_model::analysis::segment::{straight_solutions, Line, Segment};
use firmware_model::analysis::static_load;
use firmware_model::analysis::trapezoid::Trapezoid;
use plotters::prelude::*;

use crate::figure::{self, chart, px, Area, Axis, Curve, Note, Panel, Stroke};

/// Arguments of `servod analyze plot`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Which figure of the paper to draw.
    #[arg(value_enum)]
    figure: Figure,
    /// Write the SVG here (`-`: stdout).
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

/// The y axis that holds every curve, padded by 5 % (not below `floor`
/// when given).
fn y_range(curves: &[Curve], floor: Option<f64>) -> Axis {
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
    Axis::Linear(lo - if floor == Some(lo) { 0.0 } else { pad }, hi + pad)
}

/// The figure as SVG text.
pub fn render(figure: Figure) -> Result<String> {
    figure::svg(860, 600, |root| match figure {
        Figure::Fig1 => fig1(root),
        Figure::Fig2 => fig2(root),
        Figure::Fig4 => fig4(root),
        Figure::Fig5 => fig5(root),
        Figure::Fig7 => fig7(root),
        Figure::Fig8 => fig8(root),
        Figure::Fig9 => fig9(root),
        Figure::Fig10 => fig10(root),
    })
}

pub fn run(args: Args) -> Result<()> {
    figure::check_svg_name("--out", &args.out)?;
    let svg = render(args.figure)?;
    figure::write(&args.out, &svg)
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

/// What differs between Fig. 1 (opening, Eqs. 4-5) and Fig. 2 (closing,
/// Eqs. 10-11).
struct Orifice {
    caption: &'static str,
    x_desc: &'static str,
    y: Axis,
    /// The straight solutions' labels: valid, not valid.
    straight: [&'static str; 2],
    /// Eq. 5 or Eq. 11, q_A or q_C, τ₁ or τ₂.
    solution: (&'static str, &'static str, &'static str),
    /// The starting points (τ, q) of the curves.
    starts: [(f64, f64); 6],
    /// +1 closing (η falls; τ₂ runs to the left), −1 opening.
    sign: f64,
}

fn orifice(root: &Area, o: &Orifice) -> Result<()> {
    let tau_max = 3.0;
    let (plus, minus) = straight_slopes(o.sign);
    let mut curves = vec![
        Curve::new(
            o.straight[0],
            vec![(0.0, 0.0), (tau_max, plus * tau_max)],
            BLACK,
            Stroke::Dashed,
        ),
        Curve::new(
            o.straight[1],
            vec![(0.0, 0.0), (tau_max, minus * tau_max)],
            RGBColor(130, 130, 130),
            Stroke::Dotted,
        ),
    ];
    let (equation, q_name, tau_name) = o.solution;
    for (i, &(tau_start, q_start)) in o.starts.iter().enumerate() {
        // Opening runs from τ₁ = τ_A to τ_max, closing from τ₂ = τ_C down
        // to 0.
        let duration = if o.sign > 0.0 {
            tau_start
        } else {
            tau_max - tau_start
        };
        let seg = Segment::solve(
            FIG12_M,
            0.0,
            Line {
                eta0: FIG12_NU * tau_start,
                nu: -o.sign * FIG12_NU,
                duration,
            },
            q_start,
        )?;
        // Dense where q turns fast (from its start, Eqs. 5 and 11 decay
        // like e^(−mτ) there): t = duration·(k/n)².
        let points = samples(0.0, 1.0, 600)
            .into_iter()
            .map(|u| duration * u * u)
            .map(|t| (tau_start - o.sign * t, seg.q(t)))
            .collect();
        curves.push(Curve::new(
            format!("{equation} from {q_name} = {q_start} at {tau_name} = {tau_start}"),
            points,
            figure::palette(i),
            Stroke::Solid,
        ));
    }
    chart(
        root,
        &Panel {
            caption: o.caption,
            x_desc: o.x_desc,
            y_desc: "q",
            x: Axis::Linear(0.0, tau_max),
            y: o.y,
            curves: &curves,
            notes: &[],
        },
    )
}

fn fig1(root: &Area) -> Result<()> {
    orifice(
        root,
        &Orifice {
            caption: "Fig. 1  Opening the orifice: q against τ₁ (mν = 1)",
            x_desc: "τ₁ = τ + η₀/ν",
            y: Axis::Linear(-1.5, 2.0),
            straight: [
                "Eq. 4: q = ντ₁(mν/4)(−1 + φ)",
                "Eq. 4: q = ντ₁(mν/4)(−1 − φ), q < 0: not valid",
            ],
            solution: ("Eq. 5", "q_A", "τ₁"),
            starts: [
                (0.5, 0.0),
                (0.5, 0.6),
                (0.5, 1.2),
                (0.5, 1.8),
                (1.5, 0.0),
                (1.5, 1.8),
            ],
            sign: -1.0,
        },
    )
}

fn fig2(root: &Area) -> Result<()> {
    orifice(
        root,
        &Orifice {
            caption: "Fig. 2  Closing the orifice: q against τ₂ (mν = 1; time runs to the left)",
            x_desc: "τ₂ = η₀/ν − τ",
            y: Axis::Linear(-1.5, 4.5),
            straight: [
                "Eq. 10: q = ντ₂(mν/4)(1 + φ)",
                "Eq. 10: q = ντ₂(mν/4)(1 − φ), q < 0: not valid",
            ],
            solution: ("Eq. 11", "q_C", "τ₂"),
            starts: [
                (3.0, 0.0),
                (3.0, 1.0),
                (3.0, 2.0),
                (3.0, 4.0),
                (1.5, 0.0),
                (1.5, 3.0),
            ],
            sign: 1.0,
        },
    )
}

fn fig4(root: &Area) -> Result<()> {
    let fr = FrequencyResponse::new();
    let trapezoid = Trapezoid::optimal();
    let thetas = samples(0.0, PI, 720);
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
            figure::palette(i),
            Stroke::Solid,
        ));
    }
    chart(
        root,
        &Panel {
            caption: "Fig. 4  Velocity responses to the trapezoidal input over a half period",
            x_desc: "θ = ωt, deg",
            y_desc: "y/y₀,  q",
            x: Axis::Linear(0.0, 180.0),
            y: Axis::Linear(0.0, 1.0),
            curves: &curves,
            notes: &[],
        },
    )
}

/// The mΩ axis of Figs. 5, 7, 8 and 10.
const M_OMEGA_AXIS: Axis = Axis::Log(0.01, 100.0);
/// Samples per decade of mΩ.
const PER_DECADE: usize = 60;

fn fig5(root: &Area) -> Result<()> {
    let fr = FrequencyResponse::new();
    let m_omegas = log_samples(0.01, 100.0, PER_DECADE);
    let mut gain = Vec::new();
    let mut phase = Vec::new();
    for &m in &m_omegas {
        let p = fr.point(m)?;
        gain.push((m, p.gain));
        phase.push((m, p.phase_rad.to_degrees()));
    }
    let (top, bottom) = root.split_vertically(px(300));
    let blue = figure::palette(0);
    let red = figure::palette(1);
    chart(
        &top,
        &Panel {
            caption: "Fig. 5  Normalized gain and phase of the frequency response",
            x_desc: "mΩ",
            y_desc: "gain q₁",
            x: M_OMEGA_AXIS,
            y: Axis::Linear(0.0, 0.8),
            curves: &[
                Curve::new("q₁ (trapezoids, exact)", gain, blue, Stroke::Solid),
                Curve::new(
                    "Eq. 33: (1/√2)/√(1 + (mΩ/3)²)",
                    m_omegas.iter().map(|&m| (m, eq33_gain(m))).collect(),
                    blue,
                    Stroke::Chain,
                ),
            ],
            notes: &[],
        },
    )?;
    chart(
        &bottom,
        &Panel {
            caption: "",
            x_desc: "mΩ",
            y_desc: "phase φ₁, deg",
            x: M_OMEGA_AXIS,
            y: Axis::Linear(-90.0, 0.0),
            curves: &[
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
            notes: &[],
        },
    )
}

fn fig7(root: &Area) -> Result<()> {
    let d = Dither::new();
    let m_omegas = log_samples(0.01, 100.0, PER_DECADE);
    let ratios = [-0.8, -0.6, -0.4, -0.2, 0.0, 0.2, 0.4, 0.6, 0.8, 1.0];
    let mut curves = Vec::new();
    let mut notes = Vec::new();
    for (i, &r) in ratios.iter().enumerate() {
        let mut points = Vec::with_capacity(m_omegas.len());
        for &m in &m_omegas {
            points.push((m, d.zeta(m, r)?.total()));
        }
        // Colours cycle; negative y_d/y_m dashed. Each curve is labelled
        // where the curves lie far apart (low mΩ).
        let color = figure::palette(i);
        notes.push(Note {
            text: figure::tick_label(r, 1),
            at: (0.0115, points[0].1),
            color,
        });
        curves.push(Curve {
            label: None,
            points,
            color,
            stroke: if r < 0.0 {
                Stroke::Dashed
            } else {
                Stroke::Solid
            },
            width: 2.0,
            marker: None,
        });
    }
    let Axis::Linear(y_lo, y_hi) = y_range(&curves, Some(0.0)) else {
        unreachable!("y_range gives a linear axis")
    };
    let y = Axis::Linear(y_lo, y_hi * 1.04);
    notes.push(Note {
        text: "y_d/y_m".into(),
        at: (0.0115, y_hi * 0.985),
        color: BLACK,
    });
    // Eq. 44's abscissae for mΩ = 5, λ = 0.6: three strokes, one each.
    let (primed, double_primed) = static_load::eq44_m_omega(5.0, 0.6);
    for (m, label, stroke) in [
        (5.0, "mΩ = 5".to_string(), Stroke::Dotted),
        (
            primed,
            format!("Eq. 44: (mΩ)′ = {primed:.3} (λ = 0.6)"),
            Stroke::Dashed,
        ),
        (
            double_primed,
            format!("Eq. 44: (mΩ)″ = {double_primed:.3}"),
            Stroke::Chain,
        ),
    ] {
        curves.push(Curve::reference(
            Some(label),
            vec![(m, y_lo), (m, y_hi * 1.04)],
            stroke,
        ));
    }
    chart(
        root,
        &Panel {
            caption: "Fig. 7  ζ (half wave A–D) against mΩ, parameter y_d/y_m",
            x_desc: "mΩ",
            y_desc: "ζ",
            x: M_OMEGA_AXIS,
            y,
            curves: &curves,
            notes: &notes,
        },
    )
}

fn fig8(root: &Area) -> Result<()> {
    let d = Dither::new();
    let m_omegas = log_samples(0.01, 100.0, PER_DECADE);
    let mut points = Vec::new();
    for &m in &m_omegas {
        points.push((m, d.alpha(m)?));
    }
    chart(
        root,
        &Panel {
            caption: "Fig. 8  DC gain α with dither against mΩ",
            x_desc: "mΩ",
            y_desc: "α = dq_T / d(y_d/y₀)",
            x: M_OMEGA_AXIS,
            y: Axis::Linear(0.0, 0.8),
            curves: &[
                Curve::new("α", points, figure::palette(0), Stroke::Solid),
                Curve::reference(
                    Some("1/√2 (mΩ → 0)".into()),
                    vec![(0.01, FRAC_1_SQRT_2), (100.0, FRAC_1_SQRT_2)],
                    Stroke::Dashed,
                ),
            ],
            notes: &[],
        },
    )
}

fn fig9(root: &Area) -> Result<()> {
    let d = Dither::new();
    let m_omega = 5.0;
    let loads = samples(-0.99, 0.99, 396);
    let ratios = [-1.0, -0.6, -0.2, 0.0, 0.2, 0.6, 1.0];
    let mut curves = Vec::new();
    for (i, &r) in ratios.iter().enumerate() {
        let mut points = Vec::with_capacity(loads.len());
        for &l in &loads {
            points.push((l, d.average_velocity(m_omega, r, l)?));
        }
        curves.push(Curve::new(
            format!("y_d/y_m = {}", figure::tick_label(r, 1)),
            points,
            figure::palette(i),
            if r < 0.0 {
                Stroke::Dashed
            } else {
                Stroke::Solid
            },
        ));
    }
    let beta = static_load::beta(&d, m_omega)?;
    curves.push(Curve::new(
        format!("Eq. 46 at y_d = 0: q_T = −βλ, β = {beta:.4}"),
        vec![(-0.99, 0.99 * beta), (0.99, -0.99 * beta)],
        BLACK,
        Stroke::Chain,
    ));
    let y = y_range(&curves, None);
    chart(
        root,
        &Panel {
            caption: "Fig. 9  Static characteristics with dither, mΩ = 5",
            x_desc: "λ = (P_l/A_a)/(p_s − F_l/A_a)",
            y_desc: "q_T",
            x: Axis::Linear(-1.0, 1.0),
            y,
            curves: &curves,
            notes: &[],
        },
    )
}

fn fig10(root: &Area) -> Result<()> {
    let d = Dither::new();
    let m_omegas = log_samples(0.01, 100.0, PER_DECADE);
    let mut points = Vec::new();
    for &m in &m_omegas {
        points.push((m, static_load::beta(&d, m)?));
    }
    chart(
        root,
        &Panel {
            caption: "Fig. 10  Load slope β against mΩ",
            x_desc: "mΩ",
            y_desc: "β = −∂q_T/∂λ",
            x: M_OMEGA_AXIS,
            y: Axis::Linear(0.0, 0.26),
            // One curve, named by the axis: no legend.
            curves: &[Curve {
                label: None,
                ..Curve::new("β", points, figure::palette(1), Stroke::Solid)
            }],
            notes: &[],
        },
    )
}
