//! One case of `hil-sim bench`, for an instruction count under callgrind
//! (deterministic, unlike the bench's wall-clock figures on a shared
//! machine): the plant alone (the bench's "plant alone" column) or, with
//! `node`, through the valve and sensor nodes as the bench's "node" column
//! runs it (SYNC + command each 1 ms cycle, `--clock sync`, codec, device
//! logic, plant):
//!
//! ```sh
//! cargo build --release -p hil-sim --example plant_cost
//! valgrind --tool=callgrind --callgrind-out-file=/dev/null \
//!     target/release/examples/plant_cost paper near 400 [node]
//! ```
//!
//! Arguments: `paper|compressible`, `sine|near` (the bench's two current
//! drives), the number of 1 ms cycles, and optionally `node`. The
//! difference between two counts divided by the difference in cycles is
//! the cost of one cycle.

use std::time::Duration;

use anyhow::{bail, Context, Result};
use firmware_model::plant::{Fidelity, Inputs, Plant};
use firmware_model::protocol::ControlWord;
use firmware_model::rig_file::RigFile;
use hil_sim::fault_config::FaultConfig;
use hil_sim::node::{Clock, NodeConfig};
use hil_sim::pair::Pair;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (fidelity, drive, cycles, node) = match args.as_slice() {
        [f, d, c] => (f, d, c, false),
        [f, d, c, n] if n == "node" => (f, d, c, true),
        _ => bail!("usage: plant_cost paper|compressible sine|near CYCLES [node] (got {args:?})"),
    };
    let mut file = RigFile::FIG11;
    file.plant.fidelity = match fidelity.as_str() {
        "paper" => Fidelity::Paper,
        "compressible" => Fidelity::Compressible,
        other => bail!("fidelity {other:?}: expected paper or compressible"),
    };
    let rated_a = file.pilot.rated_current_a;
    let stroke_m = file.hydraulics.spool_stroke_m;
    // The same drives as `hil-sim bench`.
    let current_a: fn(f64, f64, f64) -> f64 = match drive.as_str() {
        "sine" => |rated_a, _, t_s| 1.5 * rated_a * (std::f64::consts::TAU * 20.0 * t_s).sin(),
        "near" => |rated_a, stroke_m, t_s| {
            0.5e-6 / stroke_m * rated_a * (std::f64::consts::TAU * 5.0 * t_s).sin()
        },
        other => bail!("drive {other:?}: expected sine or near"),
    };
    let cycles: u64 = cycles
        .parse()
        .with_context(|| format!("cycles {cycles:?}: expected a whole number"))?;
    let period_s = 1e-3;
    let mut checksum = 0.0;
    if node {
        let config = NodeConfig {
            clock: Clock::Sync { period_s },
            ..NodeConfig::default()
        };
        let mut h =
            Pair::open_loop_rig(config, &file, FaultConfig::NONE).context("building the nodes")?;
        h.keep = false;
        let period = Duration::from_secs_f64(period_s);
        for k in 0..cycles {
            let i = current_a(rated_a, stroke_m, k as f64 * period_s);
            checksum += f64::from(
                h.open_loop_cycle(Some((ControlWord::ACTIVE, i)), period)
                    .get(),
            );
        }
        checksum += h.nodes.sim_time_s();
    } else {
        let mut plant = Plant::try_from(&file).context("building the plant")?;
        for k in 0..cycles {
            let i = current_a(rated_a, stroke_m, k as f64 * period_s);
            checksum += plant.step(period_s, &Inputs::current(i)).piston_position_m;
        }
    }
    println!(
        "{fidelity} {drive}{}: {cycles} cycles, checksum {checksum:e}",
        if node { " through the nodes" } else { "" }
    );
    Ok(())
}
