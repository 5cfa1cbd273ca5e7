//! `servod analyze freq-response`.

use anyhow::Result;
use firmware_model::analysis::frequency_response::{eq33_gain, eq33_phase_rad, FrequencyResponse};
use serde::Serialize;

use crate::output::{print_json, sig, Table};

/// Arguments of `servod analyze freq-response`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Values of m Omega (Eq. 26), comma-separated, each in [1e-12, 1e12].
    #[arg(long, value_name = "LIST", value_delimiter = ',', required = true, allow_hyphen_values = true, value_parser = super::m_omega)]
    m_omega: Vec<f64>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Point {
    m_omega: f64,
    gain: f64,
    phase_deg: f64,
    eq33_gain: f64,
    eq33_phase_deg: f64,
}

#[derive(Serialize)]
struct Report {
    points: Vec<Point>,
    minus_3db_m_omega: f64,
    eq33_minus_3db_m_omega: f64,
}

pub fn run(args: Args) -> Result<()> {
    let fr = FrequencyResponse::new();
    let mut points = Vec::with_capacity(args.m_omega.len());
    for &m_omega in &args.m_omega {
        let p = fr.point(m_omega)?;
        points.push(Point {
            m_omega,
            gain: p.gain,
            phase_deg: p.phase_rad.to_degrees(),
            eq33_gain: eq33_gain(m_omega),
            eq33_phase_deg: eq33_phase_rad(m_omega).to_degrees(),
        });
    }
    let report = Report {
        points,
        minus_3db_m_omega: fr.minus_3db_m_omega()?,
        eq33_minus_3db_m_omega: 3.0,
    };
    if args.json {
        return print_json(&report);
    }
    println!("Frequency response by trapezoids (Fig. 5); gain q1 per unit y0, phase of the fundamental\n");
    let mut t = Table::new(&[
        "m Omega",
        "q1",
        "phi1, deg",
        "Eq. 33 gain",
        "Eq. 33 phase, deg",
    ]);
    for p in &report.points {
        t.row(vec![
            sig(p.m_omega, 4),
            format!("{:.5}", p.gain),
            format!("{:.2}", p.phase_deg),
            format!("{:.5}", p.eq33_gain),
            format!("{:.2}", p.eq33_phase_deg),
        ]);
    }
    t.print();
    println!(
        "\n-3 dB (q1 = 1/2) at m Omega = {:.4}; Eq. 33 places it at 3 by assumption.",
        report.minus_3db_m_omega
    );
    Ok(())
}
