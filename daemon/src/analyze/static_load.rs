//! `servod analyze static-load`: q_T against the load ratio λ with y_d/y_m
//! as parameter at one mΩ (Eqs. 43–46, Fig. 9).

use anyhow::Result;
use firmware_model::analysis::dither::Dither;
use firmware_model::analysis::static_load::{self, eq46_average_velocity};
use serde::Serialize;

use super::num;
use crate::output::{print_json, sig, Table};

/// Arguments of `servod analyze static-load`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// m Omega of the dither (Eq. 26), in [1e-12, 1e12].
    #[arg(long, value_name = "M", default_value_t = 5.0, allow_hyphen_values = true, value_parser = super::m_omega)]
    m_omega: f64,
    /// Offset ratios y_d/y_m, comma-separated, each with |y_d/y_m| <= 1.
    #[arg(long, value_name = "LIST", value_delimiter = ',', required = true, allow_hyphen_values = true, value_parser = super::dither::offset_ratio)]
    offset_ratio: Vec<f64>,
    /// Load ratios lambda (Eq. 45), comma-separated, each with |lambda| < 1.
    #[arg(long, value_name = "LIST", value_delimiter = ',', required = true, allow_hyphen_values = true, value_parser = load_ratio)]
    load_ratio: Vec<f64>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// A clap value parser for λ: a finite number with |λ| < 1.
pub fn load_ratio(text: &str) -> Result<f64, String> {
    let value = super::finite_number(text)?;
    if value.abs() >= 1.0 {
        return Err(format!(
            "{} must be a finite number with |lambda| < 1 (Eq. 45: at 1 the load stalls the piston)",
            text.trim()
        ));
    }
    Ok(value)
}

#[derive(Serialize)]
struct Point {
    offset_ratio: f64,
    load_ratio: f64,
    q_t: f64,
    q_t_eq46: f64,
}

#[derive(Serialize)]
struct Report {
    m_omega: f64,
    alpha: f64,
    beta: f64,
    points: Vec<Point>,
}

pub fn run(args: Args) -> Result<()> {
    let d = Dither::new();
    let m_omega = args.m_omega;
    let alpha = d.alpha(m_omega)?;
    let beta = static_load::beta(&d, m_omega)?;
    let mut points = Vec::with_capacity(args.offset_ratio.len() * args.load_ratio.len());
    for &r in &args.offset_ratio {
        for &load in &args.load_ratio {
            points.push(Point {
                offset_ratio: r,
                load_ratio: load,
                q_t: d.average_velocity(m_omega, r, load)?,
                q_t_eq46: eq46_average_velocity(alpha, beta, d.offset_over_amplitude(r), load),
            });
        }
    }
    let report = Report {
        m_omega,
        alpha,
        beta,
        points,
    };
    if args.json {
        return print_json(&report);
    }
    println!(
        "Static characteristics with dither (Fig. 9) at m Omega = {}: q_T, and Eq. 46 in brackets\n",
        sig(m_omega, 4)
    );
    let mut header = vec!["y_d/y_m \\ lambda".to_string()];
    header.extend(args.load_ratio.iter().map(|&l| num(l)));
    let header: Vec<&str> = header.iter().map(String::as_str).collect();
    let mut table = Table::new(&header);
    for (i, &r) in args.offset_ratio.iter().enumerate() {
        let mut row = vec![num(r)];
        for p in &report.points[i * args.load_ratio.len()..(i + 1) * args.load_ratio.len()] {
            row.push(format!("{:.5} ({:.5})", p.q_t, p.q_t_eq46));
        }
        table.row(row);
    }
    table.print();
    println!(
        "\nEq. 46: q_T = alpha y_d/y0 - beta lambda with alpha = {alpha:.6}, beta = {beta:.6}."
    );
    Ok(())
}
