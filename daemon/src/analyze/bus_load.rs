//! `servod analyze bus-load`.

use anyhow::Result;
use firmware_model::protocol::bus_load::{bus_load, BusLoadParams};
use serde::Serialize;

use crate::output::{print_json, Table};

/// Arguments of `servod analyze bus-load`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Loop (SYNC) rate, Hz.
    #[arg(long, value_name = "HZ", default_value_t = 1000.0, value_parser = super::positive_number)]
    loop_hz: f64,
    /// CAN bit rate, bit/s.
    #[arg(long, value_name = "BPS", default_value_t = 1_000_000.0, value_parser = super::positive_number)]
    bitrate: f64,
    /// Highest acceptable worst-case load, fraction (0, 1].
    #[arg(long, value_name = "FRACTION", default_value_t = 0.7, value_parser = super::positive_number)]
    limit: f64,
    /// controller_status every this many cycles (0: never).
    #[arg(long, value_name = "N", default_value_t = 10)]
    status_every: u32,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct FrameRow {
    name: &'static str,
    data_bytes: u8,
    worst_case_bits: u32,
    per_cycle: f64,
}

#[derive(Serialize)]
struct Report {
    loop_hz: f64,
    bitrate_bps: f64,
    frames: Vec<FrameRow>,
    bits_per_cycle: u32,
    mean_bits_per_cycle: f64,
    load_fraction: f64,
    mean_load_fraction: f64,
    load_limit: f64,
    max_loop_hz: f64,
    within_limit: bool,
}

pub fn run(args: Args) -> Result<()> {
    let mut p = BusLoadParams::new(args.loop_hz, args.bitrate);
    p.load_limit = args.limit;
    p.controller_status_every = args.status_every;
    let l = bus_load(&p)?;
    let report = Report {
        loop_hz: args.loop_hz,
        bitrate_bps: args.bitrate,
        frames: l
            .frames
            .iter()
            .map(|f| FrameRow {
                name: f.name,
                data_bytes: f.data_len,
                worst_case_bits: f.bits,
                per_cycle: f.per_cycle,
            })
            .collect(),
        bits_per_cycle: l.bits_per_cycle,
        mean_bits_per_cycle: l.mean_bits_per_cycle,
        load_fraction: l.load_fraction,
        mean_load_fraction: l.mean_load_fraction,
        load_limit: args.limit,
        max_loop_hz: l.max_loop_hz,
        within_limit: l.within_limit,
    };
    if args.json {
        return print_json(&report);
    }
    println!(
        "Worst-case CAN bus load of one control cycle at {} Hz, {} bit/s (11-bit ids, worst-case bit stuffing)\n",
        number(args.loop_hz, 0),
        number(args.bitrate, 0)
    );
    let mut t = Table::new(&["frame", "bytes", "bits", "per cycle"]);
    for f in &report.frames {
        t.row(vec![
            f.name.into(),
            f.data_bytes.to_string(),
            f.worst_case_bits.to_string(),
            format!("{:.2}", f.per_cycle),
        ]);
    }
    t.print();
    println!(
        "\nworst cycle {} bits = {} % of the bus (mean {} %); limit {} % -> at most {} Hz{}",
        report.bits_per_cycle,
        number(report.load_fraction * 100.0, 1),
        number(report.mean_load_fraction * 100.0, 1),
        number(args.limit * 100.0, 0),
        number(report.max_loop_hz, 0),
        if report.within_limit {
            ""
        } else {
            "  (OVER THE LIMIT)"
        }
    );
    Ok(())
}

/// `value` as typed for people: as given (or with `decimals` decimals when
/// that is > 0) up to 1e9, in shortest scientific notation above (`1e300`,
/// not 301 digits).
fn number(value: f64, decimals: usize) -> String {
    if value.abs() >= 1e9 {
        format!("{value:e}")
    } else if decimals > 0 {
        format!("{value:.decimals$}")
    } else {
        format!("{value}")
    }
}
