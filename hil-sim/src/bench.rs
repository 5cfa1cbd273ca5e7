//! `hil-sim bench`: simulated seconds per wall-clock second with
//! `--clock sync`, through the whole node (codec, device logic, plant) and
//! for the plant alone.

use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use firmware_model::plant::{Fidelity, Inputs, Plant};
use firmware_model::protocol::ControlWord;
use firmware_model::rig_file::RigFile;
use hil_sim::fault_config::FaultConfig;
use hil_sim::node::{Clock, NodeConfig};
use hil_sim::pair::Pair;

/// One fidelity's figures for one drive.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct BenchResult {
    /// `paper` or `compressible`.
    pub fidelity: &'static str,
    /// What the current does.
    pub scenario: &'static str,
    /// Simulated seconds run.
    pub sim_s: f64,
    /// SYNC cycles run.
    pub cycles: u64,
    /// Simulated seconds per wall second through the node.
    pub node_sim_s_per_wall_s: f64,
    /// Simulated seconds per wall second, plant alone.
    pub plant_sim_s_per_wall_s: f64,
    /// Wall time per SYNC cycle through the node, µs.
    pub node_us_per_cycle: f64,
}

/// The benchmark's current drives: name and current (A) at time t (s).
#[allow(clippy::type_complexity)]
const SCENARIOS: [(&str, fn(&RigFile, f64) -> f64); 2] = [
    // ±1.5 × rated at 20 Hz: the spool crosses centre and hits the stoppers.
    ("sine 1.5 x rated, 20 Hz", |file, t_s| {
        1.5 * file.pilot.rated_current_a * (std::f64::consts::TAU * 20.0 * t_s).sin()
    }),
    // The spool within ±0.5 µm of centre, as in a position loop at rest:
    // the `paper` model's stiffest regime (see docs/hil-sim.md).
    ("near null, +-0.5 um, 5 Hz", |file, t_s| {
        let amplitude_a = 0.5e-6 / file.hydraulics.spool_stroke_m * file.pilot.rated_current_a;
        amplitude_a * (std::f64::consts::TAU * 5.0 * t_s).sin()
    }),
];

/// The most SYNC cycles one run may take: 1e5 simulated s at 1 ms, some
/// ten seconds per run of a release build.
pub const MAX_CYCLES: f64 = 1e8;

/// Cycles between two updates of the progress bar (its cost stays out of
/// the figures).
const PROGRESS_EVERY: u64 = 4096;

/// Runs both fidelities and both drives on `file` for `sim_s` simulated
/// seconds each, with a progress bar on a terminal's stderr.
pub fn run(file: &RigFile, sim_s: f64, period_s: f64) -> Result<Vec<BenchResult>> {
    let cycles_f = (sim_s / period_s).round().max(1.0);
    if cycles_f.is_nan() || cycles_f > MAX_CYCLES {
        bail!(
            "--sim-seconds {} at a SYNC period of {} us is {cycles_f:.1e} SYNC cycles a run; \
             the limit is {MAX_CYCLES:.0e} ({} s at this period)",
            crate::cli::shown(sim_s),
            crate::cli::shown(period_s * 1e6),
            crate::cli::shown(MAX_CYCLES * period_s)
        );
    }
    // Below the limit: a whole number that a u64 holds.
    let cycles = cycles_f as u64;
    let bar = crate::progress::bar(false, "cycles");
    // Two fidelities, two drives, the node and the plant alone.
    bar.set_length(8 * cycles);
    let tick = |k: u64| {
        if k % PROGRESS_EVERY == PROGRESS_EVERY - 1 {
            bar.inc(PROGRESS_EVERY);
        }
    };
    let mut results = Vec::new();
    for fidelity in [Fidelity::Paper, Fidelity::Compressible] {
        let mut f = file.clone();
        f.plant.fidelity = fidelity;
        if let Err(e) = f.validate() {
            // E.g. an internal step too long for the compressible model.
            bar.inc(4 * cycles);
            bar.suspend(|| {
                eprintln!(
                    "hil-sim bench: {} fidelity skipped: {e}",
                    hil_sim::experiment::fidelity_name(fidelity)
                )
            });
            continue;
        }
        for (scenario, current_a) in SCENARIOS {
            let config = NodeConfig {
                clock: Clock::Sync { period_s },
                ..NodeConfig::default()
            };
            bar.set_message(format!(
                "{} fidelity, {scenario}",
                hil_sim::experiment::fidelity_name(fidelity)
            ));
            let mut h =
                Pair::open_loop_rig(config, &f, FaultConfig::NONE).context("building the nodes")?;
            h.keep = false;
            let period = Duration::from_secs_f64(period_s);
            let start = Instant::now();
            for k in 0..cycles {
                let t = k as f64 * period_s;
                h.open_loop_cycle(Some((ControlWord::ACTIVE, current_a(&f, t))), period);
                tick(k);
            }
            let node_wall_s = start.elapsed().as_secs_f64();
            let sim_done = h.nodes.sim_time_s();

            let mut plant = Plant::try_from(&f).context("building the plant")?;
            let start = Instant::now();
            for k in 0..cycles {
                let t = k as f64 * period_s;
                plant.step(period_s, &Inputs::current(current_a(&f, t)));
                tick(k);
            }
            let plant_wall_s = start.elapsed().as_secs_f64();
            results.push(BenchResult {
                fidelity: hil_sim::experiment::fidelity_name(fidelity),
                scenario,
                sim_s: sim_done,
                cycles,
                node_sim_s_per_wall_s: sim_done / node_wall_s,
                plant_sim_s_per_wall_s: plant.time_s() / plant_wall_s,
                node_us_per_cycle: node_wall_s / cycles as f64 * 1e6,
            });
        }
    }
    bar.finish_and_clear();
    Ok(results)
}
