//! `servod analyze dither`: ζ, q_T, α and β against mΩ (Eqs. 34–46,
//! Figs. 7, 8, 10), and the printed constants of Eqs. 35–40.

use anyhow::Result;
use firmware_model::analysis::dither::Dither;
use firmware_model::analysis::static_load::{self, eq46_average_velocity};
use serde::Serialize;

use crate::output::{print_json, sig, Table};

/// Arguments of `servod analyze dither`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Values of m Omega of the dither (Eq. 26 with y0 = the dither
    /// amplitude), comma-separated, each in [1e-12, 1e12].
    #[arg(long, value_name = "LIST", value_delimiter = ',', required = true, allow_hyphen_values = true, value_parser = super::m_omega)]
    m_omega: Vec<f64>,
    /// Offset ratio y_d/y_m (Fig. 7's parameter) for the zeta and q_T
    /// columns, |y_d/y_m| <= 1.
    #[arg(long, value_name = "R", default_value_t = 0.1, allow_hyphen_values = true, value_parser = offset_ratio)]
    offset_ratio: f64,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// A clap value parser for y_d/y_m: a finite number with |y_d/y_m| <= 1.
pub fn offset_ratio(text: &str) -> Result<f64, String> {
    let value = super::finite_number(text)?;
    if value.abs() > 1.0 {
        return Err(format!(
            "{} must be a finite number with |y_d/y_m| <= 1 (the spool must pass through zero in every dither period)",
            text.trim()
        ));
    }
    Ok(value)
}

#[derive(Serialize)]
struct Point {
    m_omega: f64,
    alpha: f64,
    beta: f64,
    offset_ratio: f64,
    offset_over_amplitude: f64,
    zeta_a: f64,
    zeta_b: f64,
    zeta_c: f64,
    zeta: f64,
    zeta_negative_half: f64,
    q_t: f64,
    q_t_linear: f64,
}

#[derive(Serialize)]
struct Report {
    theta_s_deg: f64,
    y_m_over_y0: f64,
    points: Vec<Point>,
    constants: Vec<super::Constant>,
}

pub fn run(args: Args) -> Result<()> {
    let d = Dither::new();
    let r = args.offset_ratio;
    let mut points = Vec::with_capacity(args.m_omega.len());
    for &m_omega in &args.m_omega {
        let alpha = d.alpha(m_omega)?;
        let z = d.zeta(m_omega, r)?;
        let negative = d.zeta(m_omega, -r)?.total();
        let q_t = d.average_velocity(m_omega, r, 0.0)?;
        let offset_over_amplitude = d.offset_over_amplitude(r);
        points.push(Point {
            m_omega,
            alpha,
            beta: static_load::beta(&d, m_omega)?,
            offset_ratio: r,
            offset_over_amplitude,
            zeta_a: z.zeta_a,
            zeta_b: z.zeta_b,
            zeta_c: z.zeta_c,
            zeta: z.total(),
            zeta_negative_half: negative,
            q_t,
            q_t_linear: eq46_average_velocity(alpha, 0.0, offset_over_amplitude, 0.0),
        });
    }
    let t = d.trapezoid();
    let report = Report {
        theta_s_deg: t.ramp_angle_deg(),
        y_m_over_y0: t.height_ratio,
        points,
        constants: super::constants(&d.printed_constants()),
    };
    if args.json {
        return print_json(&report);
    }
    println!(
        "Dither by the optimal trapezoid (Sec. 4): y_d/y_m = {}, y_d/y0 = {:.6}\n",
        super::num(r),
        d.offset_over_amplitude(r)
    );
    let mut table = Table::new(&[
        "m Omega",
        "alpha (Fig. 8)",
        "beta (Fig. 10)",
        "zeta_A",
        "zeta_B",
        "zeta_C",
        "zeta (Fig. 7)",
        "zeta(-r)",
        "q_T",
        "alpha y_d/y0",
    ]);
    for p in &report.points {
        let values = [
            p.alpha,
            p.beta,
            p.zeta_a,
            p.zeta_b,
            p.zeta_c,
            p.zeta,
            p.zeta_negative_half,
            p.q_t,
            p.q_t_linear,
        ];
        let mut row = vec![sig(p.m_omega, 4)];
        row.extend(values.iter().map(|v| format!("{v:.6}")));
        table.row(row);
    }
    table.print();
    println!(
        "\nalpha = dq_T/d(y_d/y0) and beta = -dq_T/dlambda at y_d = 0, lambda = 0 \
         (symmetric differences, one Richardson step)."
    );
    println!("\nConstants of Eqs. 35-40 from theta_s and y_m/y0\n");
    super::print_constants(&report.constants);
    Ok(())
}
