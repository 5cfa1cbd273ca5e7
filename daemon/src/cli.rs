//! Argument parsing and dispatch.

use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

use crate::{
    analyze, bench, canopen, check_config, control, design, identify, plot_record, record_cmd, run,
    top, tune,
};

/// Electro-hydraulic servo control over CAN, after Sawamura & Hanafusa (1961).
#[derive(Debug, Parser)]
#[command(name = "servod", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Analysis of the valve by the paper's exact solutions, one
    /// subcommand per result: trapezoid, step, ramp, freq-response,
    /// response (to a recorded spool motion), dither, static-load,
    /// transfer-function, bus-load, and plot (the paper's figures).
    Analyze(analyze::AnalyzeArgs),
    /// Close the position loop over SocketCAN: SYNC-driven, fixed rate,
    /// with dither and gain scheduling. SIGTERM ramps the current down;
    /// SIGHUP reloads the config; SIGUSR1 logs the counters; SIGUSR2 resets
    /// a fault.
    Run(run::RunArgs),
    /// Talk to a running `servod run` over its control socket: status,
    /// reset a fault, hold, a new reference, start or stop a record.
    Ctl(control::client::Args),
    /// A live view of a running `servod run` over its control socket:
    /// state, traces, latencies, counters, schedule (keys: r reset, h
    /// hold, q quit).
    Top(top::Args),
    /// Records: `servod record export --csv --record FILE.mcap` writes an
    /// MCAP record as the CSV of `--record FILE.csv`.
    Record(record_cmd::Args),
    /// Validate a configuration and print what servod derives from it
    /// (K_q, K_v, T_v, m Omega, gains, bus load).
    CheckConfig(check_config::Args),
    /// Benchmarks that print figures: `servod bench loop` runs the real
    /// cycle against an in-process simulated rig.
    Bench(bench::Args),
    /// Plot reference, position and current of a `servod run --record` CSV
    /// as SVG.
    PlotRecord(plot_record::Args),
    /// CANopen bench tools: `scan` the bus, `sdo read|write` an object,
    /// send an `nmt` command (CiA 301).
    Canopen(canopen::Args),
    /// Valve dimensions from the performance (Sec. 5, Eqs. 50-56): A_a or
    /// p_s, K_q and the orifice width b, without or with dither.
    Design(design::Args),
    /// Choose settings for a rig from the analysis: `servod tune dither`
    /// picks the dither amplitude and frequency for a loop rate.
    Tune(tune::Args),
    /// Identify the rig: the paper's Fig. 12 experiment (a current pulse
    /// train through the pilot at a list of m Omega) and step tests
    /// (Eq. 15) through the bus, between closed-loop holds at mid-stroke;
    /// the exact model fitted to the measured positions (the two
    /// combinations of Eq. 2 that position determines); writes the fitted
    /// rig file, prints the fit with one-sigma uncertainties.
    Identify(identify::Args),
}

/// Parses the command line, runs the command, and maps errors to a message
/// on stderr and exit code 1 (2 for usage errors, from clap).
pub fn main() -> ExitCode {
    let cli = parse();
    if !matches!(cli.command, Command::Run(_)) {
        stdout_closed_ends_quietly();
    }
    let result = match cli.command {
        Command::Analyze(args) => analyze::run(args),
        Command::Run(args) => run::run(args),
        Command::Ctl(args) => control::client::run(args),
        Command::Top(args) => top::run(args),
        Command::Record(args) => record_cmd::run(args),
        Command::CheckConfig(args) => check_config::run(args),
        Command::Bench(args) => {
            crate::logging::init(false);
            bench::run(args)
        }
        Command::Canopen(args) => canopen::run(args),
        Command::Design(args) => design::run(args),
        Command::Tune(args) => tune::run(args),
        Command::Identify(args) => identify::run(args),
        Command::PlotRecord(args) => plot_record::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // A closed pipe (`servod … | head`) is the reader's choice, not an error.
        Err(error)
            if error.chain().any(|e| {
                let pipe = std::io::ErrorKind::BrokenPipe;
                e.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == pipe)
                    || e.downcast_ref::<serde_json::Error>()
                        .is_some_and(|j| j.io_error_kind() == Some(pipe))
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

/// `Cli::parse()`, except that every option taking a value accepts one
/// that starts with `-` and looks like a number (`--hz -5`), so that its
/// own parser or validation can say what range is allowed, instead of
/// clap's "unexpected argument '-5' found".
fn parse() -> Cli {
    let matches = hil_sim::negative_numbers::allow_negative_numbers(Cli::command()).get_matches();
    Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit())
}

/// Lets a write to a closed pipe end the process as it ends `cat`: killed
/// by SIGPIPE, without a message (`servod analyze trapezoid | head -1`).
/// Rust ignores SIGPIPE, and then every `println!` after the reader has
/// gone panics. One setting for every command that prints, not a check at
/// each print. Not for `servod run`, which must ramp its current down
/// whatever happens to its stdout.
fn stdout_closed_ends_quietly() {
    // SAFETY: signal(2) with SIG_DFL installs no handler code; called once,
    // before any thread is started.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
