//! `servod tune …`: choosing settings for a rig from the paper's analysis,
//! one file per subcommand.

use anyhow::Result;

mod dither;

/// Arguments of `servod tune`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, clap::Subcommand)]
enum Command {
    /// Choose the dither amplitude and frequency for a rig and a loop
    /// rate: every frequency servod can play (loop_hz / 2n) times a list
    /// of amplitudes, each with its m Omega, alpha, beta (Eqs. 46, 49) and
    /// the piston's position ripple while holding; the smallest ripple
    /// that keeps m Omega >= 3 (the valve's corner), the loop slow against
    /// the dither (K/omega <= 0.25), the spool crossing null at the
    /// working offset, within the stroke and under --ripple-bound-m.
    /// Prints the candidates, the choice and its gain schedule;
    /// --write-config writes a servod.toml with [control.dither] set.
    Dither(dither::Args),
}

pub fn run(args: Args) -> Result<()> {
    match args.command {
        Command::Dither(a) => dither::run(a),
    }
}
