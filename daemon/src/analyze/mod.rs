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

/// A clap value parser for one element of a comma-separated list of
/// strictly positive, finite numbers (mΩ, mν …).
pub fn positive_number(text: &str) -> Result<f64, String> {
    let value: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("'{text}' is not a number"))?;
    if !value.is_finite() || value <= 0.0 {
        return Err(format!("{value} must be a finite number > 0"));
    }
    Ok(value)
}

/// A clap value parser for a finite number ≥ 0.
pub fn non_negative_number(text: &str) -> Result<f64, String> {
    let value: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("'{text}' is not a number"))?;
    if !value.is_finite() || value < 0.0 {
        return Err(format!("{value} must be a finite number >= 0"));
    }
    Ok(value)
}
