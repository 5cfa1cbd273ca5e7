//! The screen of `servod top`, laid out for 80x24 (it grows with the
//! terminal): a header line (state, fault, cycle, bus), the reference and
//! position traces, the current with and without the dither, a table of
//! latencies, counters and the schedule, and a line of keys and messages.

use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType, Paragraph, Row, Table};
use ratatui::Frame;

use super::Model;
use crate::control::protocol::Status;

/// Draws `model` into `frame`.
pub(crate) fn draw(frame: &mut Frame, model: &Model) {
    let [header, traces, current, figures, footer] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Min(7),
        Constraint::Length(6),
        Constraint::Length(7),
        Constraint::Length(1),
    ])
    .areas(frame.area());
    let Some(last) = model.history.back() else {
        frame.render_widget(
            Paragraph::new(format!(
                "servod top: waiting for status lines from {}",
                model.socket
            )),
            header,
        );
        frame.render_widget(Paragraph::new(model.message.as_str()), footer);
        return;
    };
    frame.render_widget(Paragraph::new(header_line(last, model)), header);
    let mm = |v: f64| v * 1e3;
    let ma = |v: f64| v * 1e3;
    trace(
        frame,
        traces,
        model,
        "position / reference, mm",
        [
            ("position", Color::Cyan, &|s: &Status| s.position_m.map(mm)),
            ("reference", Color::Yellow, &|s: &Status| {
                Some(mm(s.reference_m))
            }),
        ],
    );
    trace(
        frame,
        current,
        model,
        "current, mA",
        [
            ("with dither", Color::Magenta, &|s: &Status| {
                Some(ma(s.current_a))
            }),
            ("without", Color::Green, &|s: &Status| {
                Some(ma(s.current_without_dither_a))
            }),
        ],
    );
    frame.render_widget(figures_table(last), figures);
    frame.render_widget(
        Paragraph::new(Line::from(vec![
            Span::styled("r", Style::new().add_modifier(Modifier::BOLD)),
            Span::raw(" reset  "),
            Span::styled("h", Style::new().add_modifier(Modifier::BOLD)),
            Span::raw(" hold  "),
            Span::styled("q", Style::new().add_modifier(Modifier::BOLD)),
            Span::raw(" quit | "),
            Span::raw(model.message.as_str()),
        ])),
        footer,
    );
}

fn header_line(s: &Status, model: &Model) -> Line<'static> {
    let colour = match s.state.as_str() {
        "active" => Color::Green,
        "fault" => Color::Red,
        "hold" => Color::Yellow,
        _ => Color::Blue,
    };
    let fault = if s.fault.code == 0 {
        String::new()
    } else {
        format!(" {:#06x} {}", s.fault.code, s.fault.text)
    };
    let position = s
        .position_m
        .map_or_else(|| "-".to_string(), |p| format!("{:.3}", p * 1e3));
    Line::from(vec![
        Span::styled(
            format!("{}{fault}", s.state.to_uppercase()),
            Style::new().fg(colour).add_modifier(Modifier::BOLD),
        ),
        Span::raw(format!(
            " cycle {} pos {position} ref {:.3} mm | {} {}{}{}",
            s.cycle,
            s.reference_m * 1e3,
            s.bus.iface,
            s.bus.state,
            match model.dropped_lines {
                0 => String::new(),
                n => format!(" | {n} lines dropped"),
            },
            if model.closed { " | CLOSED" } else { "" }
        )),
    ])
}

/// A value of a status, or none for that line.
type Pick<'a> = &'a dyn Fn(&Status) -> Option<f64>;

/// Two traces over the history, x the cycle.
fn trace(
    frame: &mut Frame,
    area: Rect,
    model: &Model,
    title: &str,
    lines: [(&str, Color, Pick); 2],
) {
    let points: Vec<Vec<(f64, f64)>> = lines
        .iter()
        .map(|(_, _, pick)| {
            model
                .history
                .iter()
                .filter_map(|s| {
                    pick(s)
                        .filter(|v| v.is_finite())
                        .map(|v| (s.cycle as f64, v))
                })
                .collect()
        })
        .collect();
    let (x0, x1) = match (model.history.front(), model.history.back()) {
        (Some(a), Some(b)) => (a.cycle as f64, (b.cycle as f64).max(a.cycle as f64 + 1.0)),
        _ => (0.0, 1.0),
    };
    let (lo, hi) = points
        .iter()
        .flatten()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.1), hi.max(p.1))
        });
    let (lo, hi) = if lo.is_finite() && hi > lo {
        let pad = (hi - lo) * 0.05;
        (lo - pad, hi + pad)
    } else if lo.is_finite() {
        (lo - 0.001, lo + 0.001)
    } else {
        (-1.0, 1.0)
    };
    let datasets = lines
        .iter()
        .zip(&points)
        .map(|((name, colour, _), pts)| {
            Dataset::default()
                .name(*name)
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::new().fg(*colour))
                .data(pts)
        })
        .collect();
    let chart = Chart::new(datasets)
        .block(Block::bordered().title(title.to_string()))
        .x_axis(Axis::default().bounds([x0, x1]))
        .y_axis(
            Axis::default()
                .bounds([lo, hi])
                .labels([format!("{lo:.3}"), format!("{hi:.3}")]),
        );
    frame.render_widget(chart, area);
}

fn figures_table(s: &Status) -> Table<'static> {
    let l = &s.loop_figures;
    let g = &s.schedule;
    let c = &s.counters;
    let us = |v: f64| format!("{v:.0}");
    let rows = vec![
        Row::new(vec![
            "wake-up us".to_string(),
            us(l.wakeup_latency_us.p50),
            us(l.wakeup_latency_us.p99),
            us(l.wakeup_latency_us.max),
            format!("overruns {}", c.overruns),
            format!("K_v {:.1} 1/s", g.kv_per_s),
        ]),
        Row::new(vec![
            "receive us".to_string(),
            us(l.receive_latency_us.p50),
            us(l.receive_latency_us.p99),
            us(l.receive_latency_us.max),
            format!("missing {}", c.missing_feedback),
            format!("T_v {:.2} ms", g.tv_s * 1e3),
        ]),
        Row::new(vec![
            "compute us".to_string(),
            us(l.compute_us.p50),
            us(l.compute_us.p99),
            us(l.compute_us.max),
            format!("stale {}", c.stale),
            format!("mOmega {:.2}", g.m_omega),
        ]),
        Row::new(vec![
            format!("bus err {}", c.bus_errors),
            String::new(),
            String::new(),
            String::new(),
            format!("txdrop {}", c.tx_dropped),
            format!("gain {:.2} A/m", g.gain_a_per_m),
        ]),
    ];
    Table::new(
        rows,
        [
            Constraint::Length(11),
            Constraint::Length(7),
            Constraint::Length(7),
            Constraint::Length(7),
            Constraint::Length(16),
            Constraint::Min(16),
        ],
    )
    .header(
        Row::new(vec!["", "p50", "p99", "max", "counters", "schedule"])
            .style(Style::new().add_modifier(Modifier::BOLD)),
    )
    .block(Block::bordered())
}
