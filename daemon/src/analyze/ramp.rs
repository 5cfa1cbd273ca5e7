//! `servod analyze ramp`.

use anyhow::Result;
use firmware_model::analysis::step_ramp::ramp_q_over_nu_tau;
use serde::Serialize;

use crate::output::{print_json, sig, Table};

/// Arguments of `servod analyze ramp`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Values of m nu (Eqs. 2, 17), comma-separated, each > 0.
    #[arg(long, value_name = "LIST", value_delimiter = ',', required = true, allow_hyphen_values = true, value_parser = super::positive_number)]
    m_nu: Vec<f64>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Point {
    m_nu: f64,
    q_over_nu_tau: f64,
}

#[derive(Serialize)]
struct Report {
    points: Vec<Point>,
}

pub fn run(args: Args) -> Result<()> {
    let report = Report {
        points: args
            .m_nu
            .iter()
            .map(|&m_nu| Point {
                m_nu,
                q_over_nu_tau: ramp_q_over_nu_tau(m_nu),
            })
            .collect(),
    };
    if args.json {
        return print_json(&report);
    }
    println!("Ramp of the spool from rest: q = nu tau (m nu/4)(phi(m nu) - 1) (Eq. 16)\n");
    let mut t = Table::new(&["m nu", "q/(nu tau)", "relative to 1/sqrt2"]);
    for p in &report.points {
        t.row(vec![
            sig(p.m_nu, 4),
            format!("{:.6}", p.q_over_nu_tau),
            format!("{:.4}", p.q_over_nu_tau * std::f64::consts::SQRT_2),
        ]);
    }
    t.print();
    Ok(())
}
