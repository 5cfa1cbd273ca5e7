//! `servod identify --plot`: the measured frequency-response points on the
//! curves the fitted and the prior rig predict (gain and phase of the
//! piston velocity's fundamental per unit spool fundamental), as the
//! paper's Fig. 12 sets its measurements on the analysis.

use anyhow::{ensure, Context, Result};
use firmware_model::rig_file::RigFile;
use hil_sim::identify::fundamental::predicted_curve;
use hil_sim::identify::Identification;

use crate::figure::{self, chart, px, Axis, Curve, Panel, Stroke};

/// Points of each predicted curve.
const CURVE_POINTS: usize = 120;

/// The lowest and highest of `values` with 5 % of the span (at least
/// `least`) around them.
fn padded(values: &[f64], least: f64) -> Axis {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.iter().filter(|v| v.is_finite()) {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    let pad = (0.05 * (hi - lo)).max(least);
    Axis::Linear(lo - pad, hi + pad)
}

/// The figure as SVG text.
pub fn render(id: &Identification, prior: &RigFile) -> Result<String> {
    ensure!(
        !id.points.is_empty(),
        "--plot: no frequency-response point was measured (give --m-omega)"
    );
    let f: Vec<f64> = id.points.iter().map(|p| p.measured.frequency_hz).collect();
    let (lo, hi) = figure::decade_bounds(
        f.iter().copied().fold(f64::INFINITY, f64::min),
        f.iter().copied().fold(0.0, f64::max),
    );
    let fitted = predicted_curve(&id.fit.rig, prior, lo, hi, CURVE_POINTS)
        .context("the fitted rig's curve")?;
    let before =
        predicted_curve(prior, prior, lo, hi, CURVE_POINTS).context("the prior rig's curve")?;
    let hi = fitted.last().map_or(hi, |p| p.frequency_hz);
    let gain = |c: &[hil_sim::identify::fundamental::FrequencyPoint]| -> Vec<(f64, f64)> {
        c.iter().map(|p| (p.frequency_hz, p.gain_per_s)).collect()
    };
    let phase = |c: &[hil_sim::identify::fundamental::FrequencyPoint]| -> Vec<(f64, f64)> {
        c.iter()
            .map(|p| (p.frequency_hz, p.phase_rad.to_degrees()))
            .collect()
    };
    let measured: Vec<_> = id.points.iter().map(|p| p.measured).collect();
    let gains = [
        Curve::new(
            "fitted rig (exact analysis)",
            gain(&fitted),
            figure::palette(1),
            Stroke::Solid,
        ),
        Curve::new(
            "prior rig",
            gain(&before),
            figure::palette(0),
            Stroke::Dashed,
        ),
        Curve::points(
            "measured through the bus",
            gain(&measured),
            figure::palette(2),
        ),
    ];
    let phases = [
        Curve::new(
            "fitted rig (exact analysis)",
            phase(&fitted),
            figure::palette(1),
            Stroke::Solid,
        ),
        Curve::new(
            "prior rig",
            phase(&before),
            figure::palette(0),
            Stroke::Dashed,
        ),
        Curve::points(
            "measured through the bus",
            phase(&measured),
            figure::palette(2),
        ),
    ];
    let all = |curves: &[Curve]| -> Vec<f64> {
        curves
            .iter()
            .flat_map(|c| c.points.iter().map(|p| p.1))
            .collect()
    };
    let x = Axis::Log(lo, hi);
    figure::svg(900, 760, |root| {
        let (top, bottom) = root.split_vertically(px(380));
        chart(
            &top,
            &Panel {
                caption: "servod identify: piston velocity per spool amplitude (Fig. 12)",
                x_desc: "frequency, Hz",
                y_desc: "|V1| / y0, 1/s",
                x,
                y: padded(&all(&gains), 1.0),
                curves: &gains,
                notes: &[],
            },
        )?;
        chart(
            &bottom,
            &Panel {
                caption: "phase of the piston velocity's fundamental",
                x_desc: "frequency, Hz",
                y_desc: "phase, deg",
                x,
                y: padded(&all(&phases), 1.0),
                curves: &phases,
                notes: &[],
            },
        )
    })
}
