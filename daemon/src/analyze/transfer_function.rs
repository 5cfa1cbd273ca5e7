//! `servod analyze transfer-function`: the equivalent first-order G_v(s) of
//! a rig, without dither (Eq. 33, the full stroke as y0) or with a dither
//! (Eq. 49 at the dither's m Omega).

use std::f64::consts::PI;
use std::path::PathBuf;

use anyhow::{bail, Result};
use firmware_model::analysis::dither::Dither;
use firmware_model::analysis::normalize::Normalization;
use firmware_model::analysis::pulse::m_omega_in_range;
use firmware_model::analysis::transfer_function::{self, TransferFunctionError};
use serde::Serialize;

use super::{m_omega_range, num};
use crate::output::{print_json, sig, Table};
use crate::rig_load;

/// Arguments of `servod analyze transfer-function`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig file (TOML); default: the paper's Fig. 11 rig.
    #[arg(long, value_name = "FILE")]
    rig: Option<PathBuf>,
    /// Dither amplitude y0, m (with --dither-frequency-hz): Eq. 49.
    #[arg(long, value_name = "M", requires = "dither_frequency_hz", allow_hyphen_values = true, value_parser = super::positive_number)]
    dither_amplitude_m: Option<f64>,
    /// Dither frequency, Hz (with --dither-amplitude-m).
    #[arg(long, value_name = "HZ", requires = "dither_amplitude_m", allow_hyphen_values = true, value_parser = super::positive_number)]
    dither_frequency_hz: Option<f64>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Report {
    equation: u32,
    /// Reference spool displacement y0 of the transfer function, m.
    y0_m: f64,
    gain_per_s: f64,
    time_constant_s: f64,
    corner_rad_s: f64,
    /// m of Eq. 2 for y0.
    m: f64,
    /// m Omega of the dither (null without dither).
    m_omega: Option<f64>,
    /// m Omega of the -3 dB point that Eq. 33 assumes (null with dither).
    corner_m_omega: Option<f64>,
    dither_frequency_hz: Option<f64>,
    alpha: Option<f64>,
    beta: Option<f64>,
    /// Where alpha and beta come from: the run-time table, or the exact
    /// computation outside the table's range.
    coefficients: Option<&'static str>,
}

pub fn run(args: Args) -> Result<()> {
    let rig = rig_load::load(args.rig.as_deref())?.hydraulics;
    let report = match (args.dither_amplitude_m, args.dither_frequency_hz) {
        (Some(amplitude_m), Some(frequency_hz)) => {
            if amplitude_m * Dither::new().trapezoid().height_ratio > rig.spool_stroke_m {
                bail!(
                    "--dither-amplitude-m {}: its trapezoid (0.9626 y0) runs past the stoppers at ±{} m (spool_stroke_m)",
                    num(amplitude_m),
                    num(rig.spool_stroke_m)
                );
            }
            let omega = 2.0 * PI * frequency_hz;
            let n = Normalization::new(&rig, amplitude_m);
            let m_omega = n.m_omega_from_rad_s(omega);
            if !m_omega_in_range(m_omega) {
                bail!(
                    "--dither-amplitude-m {} with --dither-frequency-hz {} gives m Omega = {} (Eq. 26) on this rig; {}",
                    num(amplitude_m),
                    num(frequency_hz),
                    sig(m_omega, 5),
                    m_omega_range()
                );
            }
            let (m_omega, coefficients, source) =
                match transfer_function::dither_scheduled(&rig, amplitude_m, omega) {
                    Ok(s) => (s.m_omega, s.coefficients, "table"),
                    Err(TransferFunctionError::OutsideDitherTable { m_omega }) => (
                        m_omega,
                        transfer_function::exact_dither_coefficients(&Dither::new(), m_omega)?,
                        "exact",
                    ),
                    Err(e) => return Err(e.into()),
                };
            let g = transfer_function::dither(&rig, amplitude_m, coefficients);
            Report {
                equation: 49,
                y0_m: amplitude_m,
                gain_per_s: g.gain_per_s,
                time_constant_s: g.time_constant_s,
                corner_rad_s: g.corner_rad_s(),
                m: n.m(),
                m_omega: Some(m_omega),
                corner_m_omega: None,
                dither_frequency_hz: Some(frequency_hz),
                alpha: Some(coefficients.alpha),
                beta: Some(coefficients.beta),
                coefficients: Some(source),
            }
        }
        _ => {
            let y0 = rig.spool_stroke_m;
            let g = transfer_function::sinusoid(&rig, y0);
            Report {
                equation: 33,
                y0_m: y0,
                gain_per_s: g.gain_per_s,
                time_constant_s: g.time_constant_s,
                corner_rad_s: g.corner_rad_s(),
                m: Normalization::new(&rig, y0).m(),
                m_omega: None,
                corner_m_omega: Some(3.0),
                dither_frequency_hz: None,
                alpha: None,
                beta: None,
                coefficients: None,
            }
        }
    };
    super::check_finite(
        &[
            ("K_v, 1/s", report.gain_per_s),
            ("T_v, s", report.time_constant_s),
            ("1/T_v, rad/s", report.corner_rad_s),
        ],
        "--dither-amplitude-m and --dither-frequency-hz with this rig",
    )?;
    if args.json {
        return print_json(&report);
    }
    if report.equation == 33 {
        println!(
            "Equivalent transfer function without dither (Eq. 33, y0 = full stroke): G_v = K_v/(1 + T_v s)\n"
        );
    } else {
        println!(
            "Equivalent transfer function with dither (Eq. 49): G_v = K_v/(1 + T_v s), input y_d\n"
        );
    }
    let mut t = Table::new(&["quantity", "value"]);
    t.row(vec!["y0, m".into(), sig(report.y0_m, 5)]);
    t.row(vec!["m (Eq. 2)".into(), sig(report.m, 5)]);
    if let (Some(m_omega), Some(f), Some(a), Some(b)) = (
        report.m_omega,
        report.dither_frequency_hz,
        report.alpha,
        report.beta,
    ) {
        t.row(vec!["dither frequency, Hz".into(), sig(f, 5)]);
        t.row(vec!["m Omega (Eq. 26)".into(), sig(m_omega, 5)]);
        t.row(vec![
            format!("alpha ({})", report.coefficients.unwrap_or("-")),
            format!("{a:.6}"),
        ]);
        t.row(vec![
            format!("beta ({})", report.coefficients.unwrap_or("-")),
            format!("{b:.6}"),
        ]);
    }
    t.row(vec!["K_v, 1/s".into(), sig(report.gain_per_s, 6)]);
    t.row(vec!["T_v, s".into(), sig(report.time_constant_s, 6)]);
    t.row(vec!["1/T_v, rad/s".into(), sig(report.corner_rad_s, 6)]);
    t.print();
    Ok(())
}
