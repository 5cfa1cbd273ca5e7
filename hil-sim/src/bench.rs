//! `hil-sim bench`: simulated seconds per wall-clock second with
//! `--clock sync`, through the whole node (codec, device logic, plant) and
//! for the plant alone.

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use firmware_model::plant::{Fidelity, Inputs, Plant};
use firmware_model::protocol::ControlWord;
use firmware_model::rig_file::{FaultConfig, RigFile};
use hil_sim::harness::Harness;
use hil_sim::node::{Clock, NodeConfig};

/// One fidelity's figures.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct BenchResult {
    /// `paper` or `compressible`.
    pub fidelity: &'static str,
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

/// The benchmark current: ±1.5 × rated at 20 Hz.
fn current_a(file: &RigFile, t_s: f64) -> f64 {
    1.5 * file.pilot.rated_current_a * (std::f64::consts::TAU * 20.0 * t_s).sin()
}

/// Runs both fidelities on `file` for `sim_s` simulated seconds each.
pub fn run(file: &RigFile, sim_s: f64, period_s: f64) -> Result<Vec<BenchResult>> {
    let cycles = (sim_s / period_s).round().max(1.0) as u64;
    let mut results = Vec::new();
    for fidelity in [Fidelity::Paper, Fidelity::Compressible] {
        let mut f = file.clone();
        f.plant.fidelity = fidelity;
        f.validate()
            .with_context(|| format!("the rig file with fidelity {fidelity:?}"))?;
        let config = NodeConfig {
            clock: Clock::Sync { period_s },
            ..NodeConfig::default()
        };
        let mut h =
            Harness::with_faults(config, &f, FaultConfig::NONE).context("building the nodes")?;
        h.keep = false;
        let period = Duration::from_secs_f64(period_s);
        let start = Instant::now();
        for k in 0..cycles {
            let t = k as f64 * period_s;
            h.cycle(Some((ControlWord::ACTIVE, current_a(&f, t))), period);
        }
        let node_wall_s = start.elapsed().as_secs_f64();
        let sim_done = h.node.sim_time_s();

        let mut plant = Plant::new(&f).context("building the plant")?;
        let start = Instant::now();
        for k in 0..cycles {
            let t = k as f64 * period_s;
            plant.step(period_s, &Inputs::current(current_a(&f, t)));
        }
        let plant_wall_s = start.elapsed().as_secs_f64();
        results.push(BenchResult {
            fidelity: hil_sim::experiment::fidelity_name(fidelity),
            sim_s: sim_done,
            cycles,
            node_sim_s_per_wall_s: sim_done / node_wall_s,
            plant_sim_s_per_wall_s: plant.time_s() / plant_wall_s,
            node_us_per_cycle: node_wall_s / cycles as f64 * 1e6,
        });
    }
    Ok(results)
}
