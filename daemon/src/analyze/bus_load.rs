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
    /// CAN bit rate, bit/s (with --fd: the nominal, arbitration-phase rate).
    #[arg(long, value_name = "BPS", default_value_t = 1_000_000.0, value_parser = super::positive_number)]
    bitrate: f64,
    /// CAN FD: every frame in the FD format with bit-rate switching, the
    /// cycle of FD mode (valve_command_fd, valve_feedback_fd).
    #[arg(long)]
    fd: bool,
    /// CAN FD data-phase bit rate, bit/s (needs --fd).
    #[arg(long, value_name = "BPS", default_value_t = 5_000_000.0, value_parser = super::positive_number, requires = "fd")]
    data_bitrate: f64,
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
    /// Bits at the nominal rate (the whole frame in classic CAN).
    worst_case_bits: u32,
    /// Bits at the data rate (0 in classic CAN).
    worst_case_data_bits: u32,
    /// Wire time, µs.
    wire_time_us: f64,
    per_cycle: f64,
}

#[derive(Serialize)]
struct Report {
    loop_hz: f64,
    bitrate_bps: f64,
    fd: bool,
    data_bitrate_bps: Option<f64>,
    frames: Vec<FrameRow>,
    bits_per_cycle: u32,
    data_bits_per_cycle: u32,
    /// The worst cycle's wire time, µs.
    wire_time_per_cycle_us: f64,
    mean_bits_per_cycle: f64,
    load_fraction: f64,
    mean_load_fraction: f64,
    load_limit: f64,
    max_loop_hz: f64,
    within_limit: bool,
}

pub fn run(args: Args) -> Result<()> {
    let mut p = if args.fd {
        BusLoadParams::fd(args.loop_hz, args.bitrate, args.data_bitrate)
    } else {
        BusLoadParams::new(args.loop_hz, args.bitrate)
    };
    p.load_limit = args.limit;
    p.controller_status_every = args.status_every;
    let l = bus_load(&p)?;
    // Wire time of `bits` nominal bit times, µs.
    let us = |bits: f64| bits / args.bitrate * 1e6;
    let report = Report {
        loop_hz: args.loop_hz,
        bitrate_bps: args.bitrate,
        fd: args.fd,
        data_bitrate_bps: p.data_bitrate_bps,
        frames: l
            .frames()
            .map(|f| FrameRow {
                name: f.name,
                data_bytes: f.data_len,
                worst_case_bits: f.bits,
                worst_case_data_bits: f.data_bits,
                wire_time_us: us(f.equivalent_bits),
                per_cycle: f.per_cycle,
            })
            .collect(),
        bits_per_cycle: l.bits_per_cycle,
        data_bits_per_cycle: l.data_bits_per_cycle,
        wire_time_per_cycle_us: us(l.equivalent_bits_per_cycle),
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
    if args.fd {
        println!(
            "Worst-case CAN FD bus load of one control cycle at {} Hz, {} bit/s arbitration, {} bit/s data \
             (11-bit ids, bit-rate switching, worst-case dynamic and fixed stuff bits)\n",
            number(args.loop_hz, 0),
            number(args.bitrate, 0),
            number(args.data_bitrate, 0)
        );
        let mut t = Table::new(&[
            "frame",
            "bytes",
            "arbitration bits",
            "data bits",
            "µs",
            "per cycle",
        ]);
        for f in &report.frames {
            t.row(vec![
                f.name.into(),
                f.data_bytes.to_string(),
                f.worst_case_bits.to_string(),
                f.worst_case_data_bits.to_string(),
                number(f.wire_time_us, 1),
                format!("{:.2}", f.per_cycle),
            ]);
        }
        t.print();
    } else {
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
    }
    let cycle = if args.fd {
        format!(
            "{} + {} data bits = {} µs",
            report.bits_per_cycle,
            report.data_bits_per_cycle,
            number(report.wire_time_per_cycle_us, 1)
        )
    } else {
        format!("{} bits", report.bits_per_cycle)
    };
    println!(
        "\nworst cycle {} = {} % of the bus (mean {} %); limit {} % -> at most {} Hz{}",
        cycle,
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
