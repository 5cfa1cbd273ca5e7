//! `servod record export --csv`: an MCAP record (`--record FILE.mcap`) as
//! the CSV that `--record FILE.csv` writes, for tools that read CSV.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};

use crate::run::mcap_record;

/// Arguments of `servod record`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: RecordCommand,
}

#[derive(Debug, clap::Subcommand)]
enum RecordCommand {
    /// Write an MCAP record's cycles as CSV (the columns of --record FILE.csv).
    Export {
        /// CSV: the only format there is to export to.
        #[arg(long, required = true)]
        csv: bool,
        /// The MCAP record written by `servod run --record FILE.mcap`.
        #[arg(long, value_name = "FILE.mcap")]
        record: PathBuf,
        /// Where to write the CSV; `-` (the default) is stdout.
        #[arg(long, value_name = "FILE.csv", default_value = "-")]
        out: PathBuf,
    },
}

/// `servod record`.
pub fn run(args: Args) -> Result<()> {
    let RecordCommand::Export {
        csv: _,
        record,
        out,
    } = args.command;
    if out != std::path::Path::new("-") && out == record {
        bail!(
            "--out {} is the record itself: choose another file",
            out.display()
        );
    }
    let text = mcap_record::to_csv(&record)?;
    if out == std::path::Path::new("-") {
        let mut stdout = std::io::stdout().lock();
        // A closed stdout (`| head`) ends the export, not an error.
        if let Err(e) = stdout
            .write_all(text.as_bytes())
            .and_then(|()| stdout.flush())
        {
            if e.kind() != std::io::ErrorKind::BrokenPipe {
                return Err(e).context("writing the CSV to stdout");
            }
        }
        return Ok(());
    }
    std::fs::write(&out, text).with_context(|| format!("writing {}", out.display()))
}
