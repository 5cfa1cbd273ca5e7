//! `servod analyze trapezoid`.

use anyhow::Result;
use firmware_model::analysis::trapezoid::{
    Trapezoid, PRINTED_HEIGHT_RATIO, PRINTED_RAMP_ANGLE_DEG,
};
use serde::Serialize;

use crate::output::{print_json, sig, Table};

/// Arguments of `servod analyze trapezoid`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Report {
    theta_s_deg: f64,
    theta_s_rad: f64,
    y_m_over_y0: f64,
    printed_theta_s_deg: f64,
    printed_y_m_over_y0: f64,
    squared_error_ratio: f64,
    constants: Vec<super::Constant>,
}

/// Degrees as d°m′s″ with tenths of a second.
fn dms(deg: f64) -> String {
    let d = deg.floor();
    let minutes = (deg - d) * 60.0;
    let m = minutes.floor();
    let s = (minutes - m) * 60.0;
    format!("{d:.0}°{m:.0}'{s:.1}\"")
}

pub fn run(args: Args) -> Result<()> {
    let t = Trapezoid::optimal();
    let report = Report {
        theta_s_deg: t.ramp_angle_deg(),
        theta_s_rad: t.ramp_angle_rad,
        y_m_over_y0: t.height_ratio,
        printed_theta_s_deg: PRINTED_RAMP_ANGLE_DEG,
        printed_y_m_over_y0: PRINTED_HEIGHT_RATIO,
        squared_error_ratio: firmware_model::analysis::trapezoid::squared_error_ratio(
            t.ramp_angle_rad,
        ),
        constants: super::constants(&t.printed_constants()),
    };
    if args.json {
        return print_json(&report);
    }
    println!("Optimal trapezoid for a sinusoid (Eq. 22 solved numerically)\n");
    let mut table = Table::new(&["quantity", "computed", "printed (Eq. 23)"]);
    table.row(vec![
        "theta_s".into(),
        format!(
            "{} = {:.6} deg",
            dms(report.theta_s_deg),
            report.theta_s_deg
        ),
        format!(
            "{} = {:.6} deg",
            dms(PRINTED_RAMP_ANGLE_DEG),
            PRINTED_RAMP_ANGLE_DEG
        ),
    ]);
    table.row(vec![
        "y_m / y0".into(),
        format!("{:.6}", report.y_m_over_y0),
        format!("{PRINTED_HEIGHT_RATIO:.5}"),
    ]);
    table.row(vec![
        "I(theta_s) / (pi y0^2)".into(),
        sig(report.squared_error_ratio, 5),
        "-".into(),
    ]);
    table.print();
    println!("\nConstants of Eqs. 25-40 recomputed from theta_s and y_m/y0\n");
    super::print_constants(&report.constants);
    Ok(())
}
