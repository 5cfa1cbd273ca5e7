//! `hil-sim bench`: simulated seconds per wall-clock second with
//! `--clock sync`, through the whole node (codec, device logic, plant) and
//! for the plant alone.
//!
//! Each case runs `repeat` times from the same start, the repetitions of
//! all cases alternated (the first of every case, then the second, …), and
//! each case reports its least time. On a shared machine a burst of other
//! work then lands in one repetition of one case, not in the figure, and
//! the cases are judged against one another on what they cost, not on
//! which of them ran while the machine was busy.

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
    /// Simulated seconds run (in each repetition).
    pub sim_s: f64,
    /// SYNC cycles run (in each repetition).
    pub cycles: u64,
    /// Repetitions run; the figures are each column's least time.
    pub repeats: u32,
    /// Simulated seconds per wall second through the node.
    pub node_sim_s_per_wall_s: f64,
    /// Simulated seconds per wall second, plant alone.
    pub plant_sim_s_per_wall_s: f64,
    /// Wall time per SYNC cycle through the node, µs.
    pub node_us_per_cycle: f64,
    /// Wall time per SYNC cycle, plant alone, µs.
    pub plant_us_per_cycle: f64,
}

/// The slowest case's cost over the fastest's, per cycle: #16's goal is at
/// most 2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    /// Through the nodes.
    pub node: f64,
    /// The plant alone.
    pub plant: f64,
}

impl Spread {
    /// The spread of `results` (None for fewer than two cases).
    pub fn of(results: &[BenchResult]) -> Option<Spread> {
        if results.len() < 2 {
            return None;
        }
        let ratio = |cost: fn(&BenchResult) -> f64| {
            let costs = results.iter().map(cost);
            let max = costs.clone().fold(f64::NEG_INFINITY, f64::max);
            let min = costs.fold(f64::INFINITY, f64::min);
            max / min
        };
        Some(Spread {
            node: ratio(|r| r.node_us_per_cycle),
            plant: ratio(|r| r.plant_us_per_cycle),
        })
    }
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

/// One fidelity and one drive.
struct Case {
    fidelity: &'static str,
    scenario: &'static str,
    current_a: fn(&RigFile, f64) -> f64,
    file: RigFile,
}

/// A case's least times so far (every run simulates the same: only the
/// times differ).
#[derive(Clone, Copy)]
struct Best {
    node_wall_s: f64,
    node_sim_s: f64,
    plant_wall_s: f64,
    plant_sim_s: f64,
}

impl Best {
    /// Before the first run.
    const NONE: Best = Best {
        node_wall_s: f64::INFINITY,
        node_sim_s: 0.0,
        plant_wall_s: f64::INFINITY,
        plant_sim_s: 0.0,
    };
}

/// Runs both fidelities and both drives on `file` for `sim_s` simulated
/// seconds each, `repeat` (≥ 1) times alternated, with a progress bar on a
/// terminal's stderr.
pub fn run(file: &RigFile, sim_s: f64, period_s: f64, repeat: u32) -> Result<Vec<BenchResult>> {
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
    let repeat = repeat.max(1);
    let cases = cases(file);
    let bar = crate::progress::bar(false, "cycles");
    // Every case through the node and the plant alone, `repeat` times.
    bar.set_length(2 * cycles * cases.len() as u64 * u64::from(repeat));
    let tick = |k: u64| {
        if k % PROGRESS_EVERY == PROGRESS_EVERY - 1 {
            bar.inc(PROGRESS_EVERY);
        }
    };
    let mut best = vec![Best::NONE; cases.len()];
    for r in 0..repeat {
        for (case, best) in cases.iter().zip(best.iter_mut()) {
            bar.set_message(format!(
                "{} fidelity, {}, repetition {}/{repeat}",
                case.fidelity,
                case.scenario,
                r + 1
            ));
            let f = &case.file;
            let config = NodeConfig {
                clock: Clock::Sync { period_s },
                ..NodeConfig::default()
            };
            let mut h =
                Pair::open_loop_rig(config, f, FaultConfig::NONE).context("building the nodes")?;
            h.keep = false;
            let period = Duration::from_secs_f64(period_s);
            let start = Instant::now();
            for k in 0..cycles {
                let t = k as f64 * period_s;
                h.open_loop_cycle(Some((ControlWord::ACTIVE, (case.current_a)(f, t))), period);
                tick(k);
            }
            let node_wall_s = start.elapsed().as_secs_f64();
            let node_sim_s = h.nodes.sim_time_s();

            let mut plant = Plant::try_from(f).context("building the plant")?;
            let start = Instant::now();
            for k in 0..cycles {
                let t = k as f64 * period_s;
                plant.step(period_s, &Inputs::current((case.current_a)(f, t)));
                tick(k);
            }
            let plant_wall_s = start.elapsed().as_secs_f64();
            *best = Best {
                node_wall_s: best.node_wall_s.min(node_wall_s),
                node_sim_s,
                plant_wall_s: best.plant_wall_s.min(plant_wall_s),
                plant_sim_s: plant.time_s(),
            };
        }
    }
    bar.finish_and_clear();
    Ok(cases
        .iter()
        .zip(best)
        .map(|(case, b)| BenchResult {
            fidelity: case.fidelity,
            scenario: case.scenario,
            sim_s: b.node_sim_s,
            cycles,
            repeats: repeat,
            node_sim_s_per_wall_s: b.node_sim_s / b.node_wall_s,
            plant_sim_s_per_wall_s: b.plant_sim_s / b.plant_wall_s,
            node_us_per_cycle: b.node_wall_s / cycles as f64 * 1e6,
            plant_us_per_cycle: b.plant_wall_s / cycles as f64 * 1e6,
        })
        .collect())
}

/// Every fidelity that `file` allows (a skipped one is said on stderr),
/// each with both drives.
fn cases(file: &RigFile) -> Vec<Case> {
    let mut cases = Vec::new();
    for fidelity in [Fidelity::Paper, Fidelity::Compressible] {
        let name = hil_sim::experiment::fidelity_name(fidelity);
        let mut f = file.clone();
        f.plant.fidelity = fidelity;
        if let Err(e) = f.validate() {
            // E.g. an internal step too long for the compressible model.
            eprintln!("hil-sim bench: {name} fidelity skipped: {e}");
            continue;
        }
        for (scenario, current_a) in SCENARIOS {
            cases.push(Case {
                fidelity: name,
                scenario,
                current_a,
                file: f.clone(),
            });
        }
    }
    cases
}

#[cfg(test)]
mod tests {
    use super::*;

    fn result(node_us: f64, plant_us: f64) -> BenchResult {
        BenchResult {
            fidelity: "paper",
            scenario: "test",
            sim_s: 1.0,
            cycles: 1000,
            repeats: 1,
            node_sim_s_per_wall_s: 1e3 / node_us,
            plant_sim_s_per_wall_s: 1e3 / plant_us,
            node_us_per_cycle: node_us,
            plant_us_per_cycle: plant_us,
        }
    }

    #[test]
    fn the_spread_is_the_dearest_over_the_cheapest_in_each_column() {
        let results = [result(2.0, 4.0), result(3.0, 2.0), result(5.0, 3.0)];
        assert_eq!(
            Spread::of(&results),
            Some(Spread {
                node: 2.5,
                plant: 2.0
            })
        );
        assert_eq!(Spread::of(&results[..1]), None);
    }
}
