//! Argument parsing and dispatch.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::{analyze, design};

/// Electro-hydraulic servo control over CAN, after Sawamura & Hanafusa (1961).
#[derive(Debug, Parser)]
#[command(name = "servod", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Analysis of the valve by the paper's exact solutions: trapezoid,
    /// step, ramp, frequency response, response to a recorded input.
    Analyze(analyze::AnalyzeArgs),
    /// Valve dimensions from the performance (Sec. 5, Eqs. 50-56): A_a or
    /// p_s, K_q and the orifice width b, without or with dither.
    Design(design::Args),
}

/// Parses the command line, runs the command, and maps errors to a message
/// on stderr and exit code 1 (2 for usage errors, from clap).
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Analyze(args) => analyze::run(args),
        Command::Design(args) => design::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // A closed pipe (`servod … | head`) is the reader's choice, not an error.
        Err(error)
            if error.chain().any(|e| {
                e.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) =>
        {
            ExitCode::SUCCESS
        }
        Err(error) => {
            eprintln!("servod: error: {error:#}");
            ExitCode::FAILURE
        }
    }
}
