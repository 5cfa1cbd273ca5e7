//! `servod analyze step`.

use std::path::PathBuf;

use anyhow::Result;
use firmware_model::analysis::step_ramp::step_t63_over_m;
use firmware_model::analysis::transfer_function;
use serde::Serialize;

use crate::output::{print_json, sig, Table};
use crate::rig_load;

/// Arguments of `servod analyze step`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig file (TOML) for the physical time constant; default: the
    /// paper's Fig. 11 rig.
    #[arg(long, value_name = "FILE")]
    rig: Option<PathBuf>,
    /// Step height of the spool, m, > 0 and within the rig's stroke
    /// (default: the full stroke).
    #[arg(long, value_name = "M", allow_hyphen_values = true, value_parser = super::positive_number)]
    spool_step_m: Option<f64>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Report {
    t63_over_m: f64,
    printed_t63_over_m: f64,
    spool_step_m: f64,
    gain_per_s: f64,
    time_constant_s: f64,
}

pub fn run(args: Args) -> Result<()> {
    let rig = rig_load::load(args.rig.as_deref())?.hydraulics;
    let y0 = args.spool_step_m.unwrap_or(rig.spool_stroke_m);
    super::check_within_stroke("--spool-step-m", y0, rig.spool_stroke_m)?;
    let g = transfer_function::step(&rig, y0);
    let report = Report {
        t63_over_m: step_t63_over_m(),
        printed_t63_over_m: 0.527,
        spool_step_m: y0,
        gain_per_s: g.gain_per_s,
        time_constant_s: g.time_constant_s,
    };
    if args.json {
        return print_json(&report);
    }
    println!("Step of the spool from rest: q = tanh(sqrt2 tau/m)/sqrt2 (Eq. 13)\n");
    let mut t = Table::new(&["quantity", "value", "paper"]);
    t.row(vec![
        "tau_63 / m".into(),
        format!("{:.6}", report.t63_over_m),
        "0.527".into(),
    ]);
    t.row(vec!["spool step, m".into(), sig(y0, 4), "-".into()]);
    t.row(vec![
        "K_v (Eq. 15), 1/s".into(),
        sig(g.gain_per_s, 5),
        "-".into(),
    ]);
    t.row(vec![
        "T_v (Eq. 15), s".into(),
        sig(g.time_constant_s, 5),
        "-".into(),
    ]);
    t.print();
    Ok(())
}
