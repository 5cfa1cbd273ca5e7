//! `servod check-config`: validates a configuration and prints what servod
//! would derive from it, without touching the bus.

use std::path::PathBuf;

use anyhow::Result;
use firmware_model::control::model::predict_step;
use firmware_model::control::schedule::GainLimit;
use serde::Serialize;

use crate::output::{print_json, sig, Table};
use crate::run;

/// Arguments of `servod check-config`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// servod.toml to check (default: the built-in configuration).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Rig file, overriding the config's `rig`.
    #[arg(long, value_name = "FILE")]
    rig: Option<PathBuf>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Derived {
    orifice_coefficient: f64,
    effective_pressure_pa: f64,
    kv_per_s: f64,
    tv_s: f64,
    dither_m_omega: f64,
    dither_equivalent_amplitude_m: f64,
    dither_ramp_angle_deg: f64,
    kp_m_per_m: f64,
    gain_a_per_m: f64,
    gain_limited_by: &'static str,
    damping_ratio: f64,
    closed_loop_time_constant_s: f64,
    predicted_1mm_step_t63_s: Option<f64>,
    spool_limit_m: f64,
    bus_load_fraction: f64,
    bus_max_loop_hz: f64,
    /// `[canopen] manage`: servod is the NMT master.
    canopen_manage: bool,
    /// SDO writes of each node's boot sequence (valve, sensor).
    canopen_boot_writes: [usize; 2],
}

pub fn run(args: Args) -> Result<()> {
    let prepared = run::prepare(args.config.as_deref(), args.rig.as_deref(), "hold")?;
    let loaded = &prepared.loaded;
    let s = &prepared.schedule;
    let load = run::check_bus_load(loaded)?;
    let rig = &loaded.rig.hydraulics;
    let nodes = &loaded.config.nodes;
    let plans = loaded.config.canopen.plans(nodes.valve(), nodes.sensor())?;
    let d = Derived {
        orifice_coefficient: rig.orifice_coefficient(),
        effective_pressure_pa: rig.effective_pressure_pa(),
        kv_per_s: s.kv_per_s,
        tv_s: s.tv_s,
        dither_m_omega: s.m_omega,
        dither_equivalent_amplitude_m: s.dither.equivalent_amplitude_m,
        dither_ramp_angle_deg: s.dither.ramp_angle_rad.to_degrees(),
        kp_m_per_m: s.kp,
        gain_a_per_m: s.gain_a_per_m,
        gain_limited_by: match s.limited_by {
            GainLimit::Damping => "damping",
            GainLimit::Delay => "delay",
        },
        damping_ratio: s.damping_ratio,
        closed_loop_time_constant_s: s.closed_loop_time_constant_s,
        predicted_1mm_step_t63_s: predict_step(
            s,
            1e-3,
            loaded.config.control.loop_hz,
            loaded.config.control.delay_cycles,
            1.0,
        )
        .t63_s(),
        spool_limit_m: s.spool_limit_m,
        bus_load_fraction: load.load_fraction,
        // Floored, as the refusal of servod run says it: the rate shown is
        // one that is accepted.
        bus_max_loop_hz: load.max_loop_hz.floor(),
        canopen_manage: loaded.config.canopen.manage,
        canopen_boot_writes: [plans[0].writes.len(), plans[1].writes.len()],
    };
    if args.json {
        return print_json(&d);
    }
    println!(
        "{}: valid\n",
        args.config
            .as_ref()
            .map_or("built-in configuration".to_string(), |p| p
                .display()
                .to_string())
    );
    let mut t = Table::new(&["derived value", "value"]);
    let canopen = if d.canopen_manage {
        format!(
            "on: valve {:#04x} {} writes, sensor {:#04x} {} writes",
            nodes.valve(),
            d.canopen_boot_writes[0],
            nodes.sensor(),
            d.canopen_boot_writes[1]
        )
    } else {
        "off (PDOs only)".to_string()
    };
    let rows: [(&str, String); 17] = [
        (
            "K_q (Eq. 54), m^2/(s sqrt Pa)",
            sig(d.orifice_coefficient, 5),
        ),
        ("p_s - F_l/A_a, Pa", sig(d.effective_pressure_pa, 6)),
        ("K_v, 1/s", sig(d.kv_per_s, 5)),
        ("T_v, s", sig(d.tv_s, 5)),
        ("dither m Omega", sig(d.dither_m_omega, 4)),
        (
            "dither y0 (equivalent sinusoid), m",
            sig(d.dither_equivalent_amplitude_m, 4),
        ),
        (
            "dither trapezoid side theta_s, deg",
            format!("{:.1}", d.dither_ramp_angle_deg),
        ),
        ("K_p, m spool per m error", sig(d.kp_m_per_m, 4)),
        ("scheduled gain, A/m", sig(d.gain_a_per_m, 4)),
        ("gain limited by", d.gain_limited_by.into()),
        (
            "closed-loop damping ratio",
            format!("{:.3}", d.damping_ratio),
        ),
        (
            "closed-loop time constant, s",
            sig(d.closed_loop_time_constant_s, 4),
        ),
        (
            "predicted 63.2 % time of a 1 mm step, s",
            d.predicted_1mm_step_t63_s.map_or("-".into(), |t| sig(t, 4)),
        ),
        ("spool limit for y_d, m", sig(d.spool_limit_m, 4)),
        (
            "worst-cycle bus load",
            format!("{:.1} %", d.bus_load_fraction * 100.0),
        ),
        (
            "highest loop rate under the load limit, Hz",
            format!("{:.0}", d.bus_max_loop_hz),
        ),
        ("CANopen NMT master ([canopen] manage)", canopen),
    ];
    for (k, v) in rows {
        t.row(vec![k.into(), v]);
    }
    t.print();
    Ok(())
}
