//! How fast the analysis is: criterion benchmarks of what `servod analyze`
//! and the gain scheduler compute. Figures, not assertions; see
//! docs/performance.md for one machine's and how to reproduce them.
//!
//! ```sh
//! cargo bench -p firmware-model --bench analysis            # full
//! cargo bench -p firmware-model --bench analysis -- --quick # seconds
//! ```
//!
//! - `frequency_response/point`: one q₁, φ₁ of Fig. 5 at mΩ = 3;
//! - `frequency_response/fig5_200_points`: the Fig. 5 curve, 200 points
//!   log-spaced over mΩ = 0.01 … 100;
//! - `dither/alpha_beta_table_50_points`: the exact α (Eq. 42) and β
//!   (Eq. 46) at 50 points over the run-time table's range, what a
//!   non-optimal dither trapezoid costs the scheduler;
//! - `transfer_function/dither_coefficients`: one lookup in the run-time
//!   α/β table (what the schedule reads for the optimal trapezoid);
//! - `schedule/compute`: a whole gain schedule for the default
//!   configuration and the Fig. 11 rig, as the daemon computes it off the
//!   real-time path (start, reload, supply-pressure drift).

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use firmware_model::analysis::dither::Dither;
use firmware_model::analysis::frequency_response::FrequencyResponse;
use firmware_model::analysis::transfer_function::{
    self, DITHER_TABLE_MAX_M_OMEGA, DITHER_TABLE_MIN_M_OMEGA,
};
use firmware_model::control::config::ControlConfig;
use firmware_model::control::schedule;
use firmware_model::rig_file::RigFile;

/// `n` points log-spaced over [lo, hi].
fn log_points(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let decades = (hi / lo).log10();
    (0..n)
        .map(|k| lo * 10f64.powf(decades * k as f64 / (n - 1) as f64))
        .collect()
}

fn frequency_response(c: &mut Criterion) {
    let fr = FrequencyResponse::new();
    let mut g = c.benchmark_group("frequency_response");
    g.bench_function("point", |b| {
        b.iter(|| fr.point(black_box(3.0)).map(|p| p.gain))
    });
    let curve = log_points(0.01, 100.0, 200);
    g.throughput(Throughput::Elements(curve.len() as u64));
    g.bench_function("fig5_200_points", |b| {
        b.iter(|| {
            let mut sum = 0.0;
            for &m in black_box(&curve) {
                if let Ok(p) = fr.point(m) {
                    sum += p.gain + p.phase_rad;
                }
            }
            sum
        })
    });
    g.finish();
}

fn dither_table(c: &mut Criterion) {
    let dither = Dither::new();
    let points = log_points(DITHER_TABLE_MIN_M_OMEGA, DITHER_TABLE_MAX_M_OMEGA, 50);
    let mut g = c.benchmark_group("dither");
    g.throughput(Throughput::Elements(points.len() as u64));
    g.bench_function("alpha_beta_table_50_points", |b| {
        b.iter(|| {
            let mut sum = 0.0;
            for &m in black_box(&points) {
                if let Ok(c) = transfer_function::exact_dither_coefficients(&dither, m) {
                    sum += c.alpha + c.beta;
                }
            }
            sum
        })
    });
    g.finish();
}

fn run_time_lookup(c: &mut Criterion) {
    let mut g = c.benchmark_group("transfer_function");
    g.bench_function("dither_coefficients", |b| {
        b.iter(|| transfer_function::dither_coefficients(black_box(2.7)).map(|c| c.alpha + c.beta))
    });
    g.finish();
}

fn gain_schedule(c: &mut Criterion) {
    let rig = RigFile::FIG11;
    let config = ControlConfig::DEFAULT;
    let mut g = c.benchmark_group("schedule");
    g.bench_function("compute", |b| {
        b.iter(|| {
            schedule::compute(
                black_box(&rig.hydraulics),
                &rig.pilot,
                black_box(&config),
                None,
                &transfer_function::alpha_beta,
            )
            .gain_a_per_m
        })
    });
    g.finish();
}

criterion_group!(
    analysis,
    frequency_response,
    dither_table,
    run_time_lookup,
    gain_schedule
);
criterion_main!(analysis);
