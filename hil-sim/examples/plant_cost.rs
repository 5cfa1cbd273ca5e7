//! One case of `hil-sim bench`, the plant alone, for an instruction count
//! under callgrind (deterministic, unlike the bench's wall-clock figures on
//! a shared machine):
//!
//! ```sh
//! cargo build --release -p hil-sim --example plant_cost
//! valgrind --tool=callgrind --callgrind-out-file=/dev/null \
//!     target/release/examples/plant_cost paper near 400
//! ```
//!
//! Arguments: `paper|compressible`, `sine|near` (the bench's two current
//! drives), the number of 1 ms cycles. The difference between two counts
//! divided by the difference in cycles is the cost of one cycle.

use anyhow::{bail, Context, Result};
use firmware_model::plant::{Fidelity, Inputs, Plant};
use firmware_model::rig_file::RigFile;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [fidelity, drive, cycles] = args.as_slice() else {
        bail!("usage: plant_cost paper|compressible sine|near CYCLES (got {args:?})");
    };
    let mut file = RigFile::FIG11;
    file.plant.fidelity = match fidelity.as_str() {
        "paper" => Fidelity::Paper,
        "compressible" => Fidelity::Compressible,
        other => bail!("fidelity {other:?}: expected paper or compressible"),
    };
    let rated_a = file.pilot.rated_current_a;
    // The same drives as `hil-sim bench`.
    let current_a = match drive.as_str() {
        "sine" => |rated_a: f64, _: f64, t_s: f64| {
            1.5 * rated_a * (std::f64::consts::TAU * 20.0 * t_s).sin()
        },
        "near" => |rated_a: f64, stroke_m: f64, t_s: f64| {
            0.5e-6 / stroke_m * rated_a * (std::f64::consts::TAU * 5.0 * t_s).sin()
        },
        other => bail!("drive {other:?}: expected sine or near"),
    };
    let cycles: u64 = cycles
        .parse()
        .with_context(|| format!("cycles {cycles:?}: expected a whole number"))?;
    let mut plant = Plant::try_from(&file).context("building the plant")?;
    let mut checksum = 0.0;
    for k in 0..cycles {
        let t_s = k as f64 * 1e-3;
        let i = current_a(rated_a, file.hydraulics.spool_stroke_m, t_s);
        checksum += plant.step(1e-3, &Inputs::current(i)).piston_position_m;
    }
    println!("{fidelity} {drive}: {cycles} cycles, sum of positions {checksum:e} m");
    Ok(())
}
