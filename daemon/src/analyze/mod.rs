//! `servod analyze …`: the paper's analysis, one subcommand per result.
//!
//! Every subcommand prints a table for people by default and JSON with
//! `--json`. Bad input gives one message naming the value and exit code 1
//! (2 for malformed arguments, from clap).

mod bus_load;
pub mod dither;
mod freq_response;
pub mod plot;
mod ramp;
mod response;
mod static_load;
mod step;
mod transfer_function;
mod trapezoid;

use anyhow::Result;
use clap::{Args, Subcommand};
use firmware_model::analysis::pulse::{m_omega_in_range, MAX_M_OMEGA, MIN_M_OMEGA};
use serde::Serialize;

use crate::output::Table;

/// Arguments of `servod analyze`.
#[derive(Debug, Args)]
pub struct AnalyzeArgs {
    #[command(subcommand)]
    command: AnalyzeCommand,
}

#[derive(Debug, Subcommand)]
enum AnalyzeCommand {
    /// The trapezoid that best approximates a sinusoid (Eqs. 20-23), with
    /// the constants of Eqs. 25-40 recomputed next to the printed ones.
    Trapezoid(trapezoid::Args),
    /// Step response of the valve from rest (Eqs. 13-15): the 63.2 % time.
    Step(step::Args),
    /// Ramp response from rest (Eqs. 16-18): q/(nu tau) against m nu.
    Ramp(ramp::Args),
    /// Frequency response by trapezoids (Eqs. 24-33, Fig. 5): gain q1 and
    /// phase phi1 against m Omega, and the computed -3 dB point.
    FreqResponse(freq_response::Args),
    /// Worst-case CAN bus load of one control cycle and the highest loop
    /// rate under a load limit.
    BusLoad(bus_load::Args),
    /// Piston velocity and displacement for a recorded spool motion (CSV),
    /// by the exact solutions on each straight piece (Sec. 3).
    Response(response::Args),
    /// Dither (Eqs. 34-42, Figs. 7, 8, 10): zeta, q_T, alpha and beta
    /// against m Omega, and the printed constants of Eqs. 35-40.
    Dither(dither::Args),
    /// Static load with dither (Eqs. 43-46, Fig. 9): q_T against lambda and
    /// y_d/y_m at one m Omega.
    StaticLoad(static_load::Args),
    /// Equivalent transfer function K_v/(1 + T_v s) of a rig, without
    /// dither (Eq. 33) or with one (Eq. 49).
    TransferFunction(transfer_function::Args),
    /// Draw one of the paper's figures (1, 2, 4, 5, 7, 8, 9, 10) as SVG.
    Plot(plot::Args),
}

/// Runs one analysis subcommand.
pub fn run(args: AnalyzeArgs) -> Result<()> {
    match args.command {
        AnalyzeCommand::Trapezoid(a) => trapezoid::run(a),
        AnalyzeCommand::Step(a) => step::run(a),
        AnalyzeCommand::Ramp(a) => ramp::run(a),
        AnalyzeCommand::FreqResponse(a) => freq_response::run(a),
        AnalyzeCommand::Response(a) => response::run(a),
        AnalyzeCommand::BusLoad(a) => bus_load::run(a),
        AnalyzeCommand::Dither(a) => dither::run(a),
        AnalyzeCommand::StaticLoad(a) => static_load::run(a),
        AnalyzeCommand::TransferFunction(a) => transfer_function::run(a),
        AnalyzeCommand::Plot(a) => plot::run(a),
    }
}

/// A printed constant of the paper beside its recomputed value (the
/// tables of `trapezoid` and `dither`).
#[derive(Serialize)]
struct Constant {
    what: &'static str,
    printed: f64,
    computed: f64,
    /// From the paper's own Eq. 23 (the dither's constants only).
    #[serde(skip_serializing_if = "Option::is_none")]
    from_printed_eq23: Option<f64>,
    relative_difference: f64,
}

impl From<&firmware_model::analysis::trapezoid::PrintedConstant> for Constant {
    fn from(c: &firmware_model::analysis::trapezoid::PrintedConstant) -> Self {
        Constant {
            what: c.what,
            printed: c.printed,
            computed: c.computed,
            from_printed_eq23: None,
            relative_difference: c.relative_difference(),
        }
    }
}

impl From<&firmware_model::analysis::dither::DitherConstant> for Constant {
    fn from(c: &firmware_model::analysis::dither::DitherConstant) -> Self {
        Constant {
            what: c.what,
            printed: c.printed,
            computed: c.computed,
            from_printed_eq23: Some(c.from_printed_eq23),
            relative_difference: c.relative_difference(),
        }
    }
}

/// The library's printed constants as the report's rows.
fn constants<'a, T>(printed: &'a [T]) -> Vec<Constant>
where
    &'a T: Into<Constant>,
{
    printed.iter().map(Into::into).collect()
}

/// Prints the constants as a table (with a column "from printed Eq. 23"
/// when they carry it).
fn print_constants(constants: &[Constant]) {
    let eq23 = constants.iter().any(|c| c.from_printed_eq23.is_some());
    let mut header = vec!["constant", "printed", "computed", "relative difference"];
    if eq23 {
        header.push("from printed Eq. 23");
    }
    let mut table = Table::new(&header);
    for c in constants {
        let mut row = vec![
            c.what.into(),
            format!("{}", c.printed),
            format!("{:.6}", c.computed),
            format!("{:+.2e}", c.relative_difference),
        ];
        if let Some(v) = c.from_printed_eq23.filter(|_| eq23) {
            row.push(format!("{v:.6}"));
        }
        table.row(row);
    }
    table.print();
}

/// A number as a person reads it: the shortest text that reads back as the
/// same number, in scientific notation when it is very large or very small
/// (`1e300`, not 301 digits).
pub fn num(value: f64) -> String {
    let magnitude = value.abs();
    if magnitude == 0.0 || !value.is_finite() || (1e-4..1e6).contains(&magnitude) {
        format!("{value}")
    } else {
        format!("{value:e}")
    }
}

/// `text` as a number (NaN and ±inf included); the messages of the
/// parsers below quote what the user typed.
fn number(text: &str) -> Result<f64, String> {
    let text = text.trim();
    text.parse()
        .map_err(|_| format!("'{text}' is not a number"))
}

/// A clap value parser for a finite number (of either sign).
pub fn finite_number(text: &str) -> Result<f64, String> {
    let value = number(text)?;
    if !value.is_finite() {
        return Err(format!("{} is not a finite number", text.trim()));
    }
    Ok(value)
}

/// A clap value parser for one element of a comma-separated list of
/// strictly positive, finite numbers (mν, frequencies …).
pub fn positive_number(text: &str) -> Result<f64, String> {
    let value = number(text)?;
    if !(value.is_finite() && value > 0.0) {
        return Err(format!("{} must be a finite number > 0", text.trim()));
    }
    Ok(value)
}

/// A clap value parser for a finite number ≥ 0.
pub fn non_negative_number(text: &str) -> Result<f64, String> {
    let value = number(text)?;
    if !(value.is_finite() && value >= 0.0) {
        return Err(format!("{} must be a finite number >= 0", text.trim()));
    }
    Ok(value)
}

/// Refuses results that are not finite (`(name, value)` pairs), for inputs
/// that are valid one by one but whose products leave double precision;
/// `inputs` names the flags.
pub fn check_finite(results: &[(&str, f64)], inputs: &str) -> Result<()> {
    if let Some((name, value)) = results.iter().find(|(_, v)| !v.is_finite()) {
        anyhow::bail!(
            "{name} = {} is not a finite number: {inputs} lie beyond double precision",
            num(*value)
        );
    }
    Ok(())
}

/// Refuses a spool displacement `value_m` (given by `flag`) beyond the
/// stoppers at ±`stroke_m`, as `analyze response` refuses a sample there.
pub fn check_within_stroke(flag: &str, value_m: f64, stroke_m: f64) -> Result<()> {
    if value_m.abs() > stroke_m * (1.0 + 1e-12) {
        anyhow::bail!(
            "{flag} {} lies beyond the stoppers at ±{} m (spool_stroke_m of the rig)",
            num(value_m),
            num(stroke_m)
        );
    }
    Ok(())
}

/// Why an mΩ is refused, for messages: the range of the half-wave analyses.
pub fn m_omega_range() -> String {
    format!(
        "m Omega must lie in [{}, {}], where the frequency response and the dither are computed \
         (beyond it they equal their closed-form limits; docs/analysis-dither.md)",
        num(MIN_M_OMEGA),
        num(MAX_M_OMEGA)
    )
}

/// A clap value parser for mΩ (Eq. 26) of the frequency response and the
/// dither: [`MIN_M_OMEGA`] ≤ mΩ ≤ [`MAX_M_OMEGA`].
pub fn m_omega(text: &str) -> Result<f64, String> {
    let value = number(text)?;
    if !m_omega_in_range(value) {
        return Err(format!("{}: {}", text.trim(), m_omega_range()));
    }
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::num;

    #[test]
    fn numbers_read_back_and_stay_short() {
        for (value, text) in [
            (0.0, "0"),
            (0.01, "0.01"),
            (1e300, "1e300"),
            (-2.5e-300, "-2.5e-300"),
            (123456.0, "123456"),
            (1e12, "1e12"),
            (0.0003, "0.0003"),
            (1e-5, "1e-5"),
            (f64::NAN, "NaN"),
        ] {
            assert_eq!(num(value), text);
        }
    }
}
