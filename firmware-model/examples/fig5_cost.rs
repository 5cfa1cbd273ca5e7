//! Fig. 5 as `servod analyze freq-response` computes it: 200 points
//! log-spaced over mΩ = 0.1 … 20 and the −3 dB point, printed to full
//! precision. Run under callgrind for an instruction count that does not
//! move with the machine's load (docs/performance.md, section 4):
//!
//! ```sh
//! cargo build --release -p firmware-model --example fig5_cost
//! valgrind --tool=callgrind target/release/examples/fig5_cost
//! ```

use firmware_model::analysis::frequency_response::FrequencyResponse;

fn main() {
    let fr = FrequencyResponse::new();
    let n = 200;
    for k in 0..n {
        let m_omega = 0.1 * 200f64.powf(k as f64 / (n - 1) as f64);
        match fr.point(m_omega) {
            Ok(p) => println!("{m_omega:e} {:e} {:e}", p.gain, p.phase_rad),
            Err(e) => println!("{m_omega:e} error: {e}"),
        }
    }
    match fr.minus_3db_m_omega() {
        Ok(m) => println!("-3 dB at {m:e}"),
        Err(e) => println!("-3 dB: {e}"),
    }
}
