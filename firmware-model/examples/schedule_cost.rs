//! One gain schedule (`control::schedule::compute`, default configuration,
//! the Fig. 11 rig) as servod computes it at start, on reload and on a
//! supply drift, printed to full precision. Run under callgrind for an
//! instruction count (docs/performance.md, section 4):
//!
//! ```sh
//! cargo build --release -p firmware-model --example schedule_cost
//! valgrind --tool=callgrind target/release/examples/schedule_cost
//! ```

use firmware_model::analysis::transfer_function;
use firmware_model::control::config::ControlConfig;
use firmware_model::control::schedule;
use firmware_model::rig_file::RigFile;

fn main() {
    let rig = RigFile::FIG11;
    let s = schedule::compute(
        &rig.hydraulics,
        &rig.pilot,
        &ControlConfig::DEFAULT,
        None,
        &transfer_function::alpha_beta,
    );
    println!("kv_per_s {:e}", s.kv_per_s);
    println!("tv_s {:e}", s.tv_s);
    for (k, v) in s.steady_velocity_m_s.iter().enumerate() {
        println!("steady_velocity_m_s[{k}] {v:e}");
    }
}
