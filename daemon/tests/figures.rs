//! `servod analyze plot`: every figure is a well-formed SVG whose axes and
//! curves can be read back from the drawing itself: the tick labels (what
//! they say and where they stand), the extent of each curve against its
//! axis, and values the paper states read off the curve through the ticks.

mod common;

use common::servod;

const FIGURES: [&str; 8] = [
    "fig1", "fig2", "fig4", "fig5", "fig7", "fig8", "fig9", "fig10",
];

/// A text of the drawing: where it stands, how it is anchored, what it says.
#[derive(Debug, Clone)]
struct Label {
    x: f64,
    y: f64,
    anchor: String,
    text: String,
}

impl Label {
    /// The label as a number (a true minus sign read as `-`).
    fn number(&self) -> Option<f64> {
        self.text.replace('\u{2212}', "-").parse().ok()
    }
}

/// A stroked polyline: its colour and points.
#[derive(Debug)]
struct Line {
    stroke: String,
    points: Vec<(f64, f64)>,
}

struct Drawing {
    labels: Vec<Label>,
    lines: Vec<Line>,
}

fn attr(n: &roxmltree::Node, name: &str) -> f64 {
    n.attribute(name)
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN)
}

fn draw(name: &str) -> (String, Drawing) {
    let text = common::stdout_of(&["analyze", "plot", name, "--out", "-"]);
    let doc = roxmltree::Document::parse(&text)
        .unwrap_or_else(|e| panic!("{name}: not well-formed XML: {e}"));
    assert_eq!(doc.root_element().tag_name().name(), "svg", "{name}");
    let labels = doc
        .descendants()
        .filter(|n| n.has_tag_name("text"))
        .map(|n| Label {
            x: attr(&n, "x"),
            y: attr(&n, "y"),
            anchor: n.attribute("text-anchor").unwrap_or("").to_owned(),
            text: n.text().unwrap_or("").trim().to_owned(),
        })
        .collect();
    let lines = doc
        .descendants()
        .filter(|n| n.has_tag_name("polyline"))
        .map(|n| Line {
            stroke: n.attribute("stroke").unwrap_or("").to_owned(),
            points: n
                .attribute("points")
                .unwrap_or("")
                .split_whitespace()
                .filter_map(|p| {
                    let (x, y) = p.split_once(',')?;
                    Some((x.parse().ok()?, y.parse().ok()?))
                })
                .collect(),
        })
        .collect();
    (text, Drawing { labels, lines })
}

/// Numeric labels that share a row (x ticks: centred, one y) or a column
/// (y ticks: right-aligned, one x), at least three of them, in order.
fn tick_groups(d: &Drawing, anchor: &str) -> Vec<Vec<Label>> {
    let mut groups: Vec<Vec<Label>> = Vec::new();
    for l in d
        .labels
        .iter()
        .filter(|l| l.anchor == anchor && l.number().is_some())
    {
        let key = |m: &Label| if anchor == "end" { m.x } else { m.y };
        match groups.iter_mut().find(|g| key(&g[0]) == key(l)) {
            Some(g) => g.push(l.clone()),
            None => groups.push(vec![l.clone()]),
        }
    }
    groups.retain(|g| g.len() >= 3);
    groups
}

/// A linear axis's ticks: equal steps in value and in position, one number
/// of decimals, no "−0". Returns (value → position) as (scale, offset).
fn check_linear(name: &str, ticks: &[Label], along_x: bool) -> (f64, f64) {
    let pos = |l: &Label| if along_x { l.x } else { l.y };
    let values: Vec<f64> = ticks.iter().map(|l| l.number().unwrap()).collect();
    let decimals = |t: &str| t.split_once('.').map_or(0, |(_, d)| d.len());
    for l in ticks {
        assert_eq!(
            decimals(&l.text),
            decimals(&ticks[0].text),
            "{name}: {ticks:?}"
        );
        let negative_zero = l.number() == Some(0.0) && !l.text.starts_with('0');
        assert!(!negative_zero, "{name}: tick {:?}", l.text);
    }
    let step = values[1] - values[0];
    let pixels = pos(&ticks[1]) - pos(&ticks[0]);
    for (pair, labels) in values.windows(2).zip(ticks.windows(2)) {
        assert!(
            ((pair[1] - pair[0]) - step).abs() < 1e-9 * step.abs().max(1.0),
            "{name}: {values:?}"
        );
        let gap = pos(&labels[1]) - pos(&labels[0]);
        assert!(
            (gap - pixels).abs() <= 1.0,
            "{name}: uneven tick spacing {ticks:?}"
        );
    }
    let scale = pixels / step;
    (scale, pos(&ticks[0]) - scale * values[0])
}

/// The solid curve of the data with the most points inside the axes (a
/// dashed one is drawn in many short pieces).
fn longest<'a>(d: &'a Drawing, colour: &str, x_row_y: f64, top: f64) -> &'a [(f64, f64)] {
    d.lines
        .iter()
        .filter(|l| l.stroke == colour && l.points.iter().all(|p| p.1 < x_row_y && p.1 > top))
        .max_by_key(|l| l.points.len())
        .map(|l| l.points.as_slice())
        .unwrap_or(&[])
}

/// The curves of the data (coloured, not grey or black) inside the axes
/// (above the x tick row), by colour, as their points.
fn curves(d: &Drawing, x_row_y: f64, top: f64) -> Vec<(String, Vec<(f64, f64)>)> {
    let grey = |s: &str| s.len() == 7 && s[1..3] == s[3..5] && s[3..5] == s[5..7];
    let mut by_colour: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for line in d.lines.iter().filter(|l| !grey(&l.stroke)) {
        if !line.points.iter().all(|p| p.1 < x_row_y && p.1 > top) {
            continue;
        }
        match by_colour.iter_mut().find(|(c, _)| *c == line.stroke) {
            Some((_, points)) => points.extend(&line.points),
            None => by_colour.push((line.stroke.clone(), line.points.clone())),
        }
    }
    by_colour
}

#[test]
fn every_figure_reads_back_from_its_axes() {
    for name in FIGURES {
        let (text, d) = draw(name);
        assert!(!text.contains("NaN"), "{name}");
        let mut x_rows = tick_groups(&d, "middle");
        x_rows.sort_by(|a, b| a[0].y.total_cmp(&b[0].y));
        let panels = if name == "fig5" { 2 } else { 1 };
        assert_eq!(x_rows.len(), panels, "{name}: x tick rows {x_rows:?}");
        // Each panel's y ticks stand above its x tick row and below the
        // row of the panel before.
        let y_ticks_of_all: Vec<Label> = tick_groups(&d, "end").concat();
        let y_columns: Vec<Vec<Label>> = x_rows
            .iter()
            .enumerate()
            .map(|(i, row)| {
                let above = if i == 0 {
                    f64::NEG_INFINITY
                } else {
                    x_rows[i - 1][0].y
                };
                let mut ticks: Vec<Label> = y_ticks_of_all
                    .iter()
                    .filter(|l| l.y < row[0].y && l.y > above)
                    .cloned()
                    .collect();
                ticks.sort_by(|a, b| b.y.total_cmp(&a.y));
                assert!(ticks.len() >= 3, "{name}: y ticks {ticks:?}");
                ticks
            })
            .collect();
        let log = ["fig5", "fig7", "fig8", "fig10"].contains(&name);
        for (panel, (x_ticks, y_ticks)) in x_rows.iter().zip(&y_columns).enumerate() {
            let (y_scale, y_offset) = check_linear(name, y_ticks, false);
            let first = &x_ticks[0];
            let last = &x_ticks[x_ticks.len() - 1];
            if log {
                let texts: Vec<&str> = x_ticks.iter().map(|l| l.text.as_str()).collect();
                assert_eq!(texts, ["0.01", "0.1", "1", "10", "100"], "{name}");
            } else {
                check_linear(name, x_ticks, true);
            }
            // The panel spans from its highest y tick up a little; above
            // that is the panel before (or the caption).
            let tick_gap = (y_ticks[0].y - y_ticks[1].y).abs();
            let top = y_ticks.iter().map(|l| l.y).fold(f64::INFINITY, f64::min) - 0.5 * tick_gap;
            let data = curves(&d, first.y, top);
            assert!(!data.is_empty(), "{name}: no curves");
            let axis = last.x - first.x;
            // A line's end may stand out by its rounding, no more.
            let slack = 0.002 * axis;
            for (colour, points) in &data {
                let lo = points.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
                let hi = points.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
                assert!(
                    lo >= first.x - slack && hi <= last.x + slack,
                    "{name}: curve {colour} leaves the axis: {lo}..{hi} of {}..{}",
                    first.x,
                    last.x
                );
                // Curves computed over the whole abscissa cover it.
                if log || name == "fig4" || name == "fig9" {
                    assert!(
                        hi - lo >= 0.98 * axis,
                        "{name}: curve {colour} spans {lo}..{hi} of {}..{}",
                        first.x,
                        last.x
                    );
                }
            }
            // Values the paper gives, read through the ticks: q₁ and α
            // start from 1/√2 as mΩ → 0 (Figs. 5 and 8).
            if (name == "fig5" && panel == 0) || name == "fig8" {
                let points = longest(&d, &data[0].0, first.y, top);
                let left = points.iter().min_by(|a, b| a.0.total_cmp(&b.0)).unwrap();
                let value = (left.1 - y_offset) / y_scale;
                assert!(
                    (value - std::f64::consts::FRAC_1_SQRT_2).abs() < 0.005,
                    "{name}: reads {value} at mΩ = 0.01"
                );
            }
            // The phase of the exact response levels out at −32.48° (Fig. 5).
            if name == "fig5" && panel == 1 {
                let points = longest(&d, &data[0].0, first.y, top);
                let right = points.iter().max_by(|a, b| a.0.total_cmp(&b.0)).unwrap();
                let value = (right.1 - y_offset) / y_scale;
                assert!(
                    (value + 32.4).abs() < 0.6,
                    "{name}: phase reads {value} at mΩ = 100"
                );
            }
        }
    }
}

#[test]
fn unknown_figure_is_rejected() {
    let out = servod()
        .args(["analyze", "plot", "fig3", "--out", "/tmp/never.svg"])
        .assert()
        .failure()
        .get_output()
        .clone();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("fig3"), "{stderr}");
}

#[test]
fn a_figure_is_written_only_under_an_svg_name() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("fig5.png");
    common::fails_with(
        &["analyze", "plot", "fig5", "--out", png.to_str().unwrap()],
        "give a name ending in .svg",
    );
    assert!(!png.exists());
    let svg = dir.path().join("fig5.svg");
    servod()
        .args(["analyze", "plot", "fig5", "--out", svg.to_str().unwrap()])
        .assert()
        .success();
    assert!(std::fs::read_to_string(svg)
        .unwrap()
        .starts_with("<svg width=\"860\" height=\"600\""));
}
