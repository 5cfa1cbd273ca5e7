//! `servod bench loop`: the real-time cycle exactly as `servod run` runs
//! it (same thread setup, same code path, same codec), with the bus
//! replaced by an in-process loopback to firmware-model's plant on another
//! thread, so that it runs on machines without CAN. Figures, not asserts.

use std::path::PathBuf;
use std::process::Command;

use anyhow::{bail, Context, Result};
use serde::Serialize;

use crate::output::print_json;
use crate::run::{self, loopback, rt::RtSettings, telemetry::Percentiles, LoopFigures};

/// Arguments of `servod bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: BenchCommand,
}

#[derive(Debug, clap::Subcommand)]
enum BenchCommand {
    /// Loop timing: wake-up latency, compute time, overruns.
    Loop(LoopArgs),
}

/// Arguments of `servod bench loop`.
#[derive(Debug, clap::Args)]
pub struct LoopArgs {
    /// Loop rate, Hz.
    #[arg(long, default_value_t = 1000.0)]
    hz: f64,
    /// Duration, s.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// SCHED_FIFO priority (0: normal scheduler).
    #[arg(long, default_value_t = 80)]
    priority: i32,
    /// Pin the loop thread to this CPU.
    #[arg(long)]
    cpu: Option<usize>,
    /// Do not mlockall.
    #[arg(long)]
    no_mlock: bool,
    /// Also run cyclictest (Debian's rt-tests) at the same interval,
    /// priority and duration before and after, and compare.
    #[arg(long)]
    vs_cyclictest: bool,
    /// servod.toml for the controller settings (default: built-in).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct CyclictestFigures {
    when: &'static str,
    min_us: f64,
    avg_us: f64,
    max_us: f64,
    p50_us: f64,
    p99_us: f64,
    p999_us: f64,
}

#[derive(Serialize)]
struct Report {
    hz: f64,
    seconds: f64,
    cycles: u64,
    wakeup_latency_us: Percentiles,
    compute_us: Percentiles,
    receive_latency_us: Percentiles,
    overruns: u64,
    missed_deadlines: u64,
    sched_fifo: bool,
    mlockall: bool,
    cyclictest: Vec<CyclictestFigures>,
    ratio_to_cyclictest: Option<Ratios>,
}

#[derive(Serialize)]
struct Ratios {
    p50: f64,
    p99: f64,
    p999: f64,
    max: f64,
}

pub fn run(args: Args) -> Result<()> {
    match args.command {
        BenchCommand::Loop(a) => bench_loop(a),
    }
}

fn bench_loop(a: LoopArgs) -> Result<()> {
    if !(a.hz > 0.0 && a.seconds > 0.0) {
        bail!(
            "--hz and --seconds must be > 0 (got {} and {})",
            a.hz,
            a.seconds
        );
    }
    let mut prepared = run::prepare(a.config.as_deref(), None, "sine:0.002:5@0.1")?;
    prepared.loaded.config.control.loop_hz = a.hz;
    prepared.loaded.config.control.validate()?;
    prepared.schedule =
        run::schedule_for(&prepared.loaded.rig, &prepared.loaded.config.control, None)?;
    let period_s = 1.0 / a.hz;
    let mut cyclictest = Vec::new();
    if a.vs_cyclictest {
        cyclictest.push(run_cyclictest("before", a.hz, a.priority, a.seconds)?);
    }
    let (bus, _rig) = loopback::pair(
        prepared.loaded.rig.clone(),
        prepared.loaded.config.nodes,
        period_s,
    )?;
    let settings = RtSettings {
        priority: (a.priority > 0).then_some(a.priority),
        cpu: a.cpu,
        lock_memory: !a.no_mlock,
        receive_deadline_fraction: prepared.loaded.config.realtime.receive_deadline_fraction,
        max_cycles: Some((a.seconds * a.hz).round() as u64),
    };
    let summary = run::supervise(prepared, bus, settings, None, None)?;
    if a.vs_cyclictest {
        cyclictest.push(run_cyclictest("after", a.hz, a.priority, a.seconds)?);
    }
    let l: LoopFigures = summary.loop_figures;
    let ratio_to_cyclictest = (!cyclictest.is_empty()).then(|| {
        let n = cyclictest.len() as f64;
        let mean = |f: fn(&CyclictestFigures) -> f64| cyclictest.iter().map(f).sum::<f64>() / n;
        Ratios {
            p50: l.wakeup_latency_us.p50 / mean(|c| c.p50_us),
            p99: l.wakeup_latency_us.p99 / mean(|c| c.p99_us),
            p999: l.wakeup_latency_us.p999 / mean(|c| c.p999_us),
            max: l.wakeup_latency_us.max / mean(|c| c.max_us),
        }
    });
    let report = Report {
        hz: a.hz,
        seconds: a.seconds,
        cycles: l.cycles,
        wakeup_latency_us: l.wakeup_latency_us,
        compute_us: l.compute_us,
        receive_latency_us: l.receive_latency_us,
        overruns: l.overruns,
        missed_deadlines: l.overruns,
        sched_fifo: l.sched_fifo,
        mlockall: l.mlockall,
        cyclictest,
        ratio_to_cyclictest,
    };
    if a.json {
        return print_json(&report);
    }
    let w = &report.wakeup_latency_us;
    println!(
        "servod bench loop: {} Hz for {} s ({} cycles), loopback bus to the simulated rig",
        a.hz, a.seconds, report.cycles
    );
    println!(
        "  SCHED_FIFO {}  mlockall {}",
        report.sched_fifo, report.mlockall
    );
    println!(
        "  wake-up latency, us   p50 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}",
        w.p50, w.p99, w.p999, w.max
    );
    let c = &report.compute_us;
    println!(
        "  compute, us           p50 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}",
        c.p50, c.p99, c.p999, c.max
    );
    println!("  overruns              {}", report.overruns);
    for ct in &report.cyclictest {
        println!(
            "  cyclictest ({:6})   p50 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}",
            ct.when, ct.p50_us, ct.p99_us, ct.p999_us, ct.max_us
        );
    }
    if let Some(r) = &report.ratio_to_cyclictest {
        println!(
            "  ours / cyclictest     p50 {:.2}  p99 {:.2}  p99.9 {:.2}  max {:.2}",
            r.p50, r.p99, r.p999, r.max
        );
    }
    Ok(())
}

/// Runs cyclictest with a histogram and reads its percentiles.
fn run_cyclictest(
    when: &'static str,
    hz: f64,
    priority: i32,
    seconds: f64,
) -> Result<CyclictestFigures> {
    let interval_us = (1e6 / hz).round() as u64;
    let out = Command::new("cyclictest")
        .args([
            "--quiet",
            "--mlockall",
            "--threads=1",
            &format!("--priority={}", priority.max(1)),
            &format!("--interval={interval_us}"),
            &format!("--duration={}", seconds.ceil() as u64),
            "--histogram=100000",
        ])
        .output()
        .context("running cyclictest (install Debian's rt-tests: apt-get install rt-tests)")?;
    if !out.status.success() {
        bail!(
            "cyclictest failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    parse_cyclictest(when, &String::from_utf8_lossy(&out.stdout))
}

/// Parses cyclictest's `--histogram` output (one "latency count" line per
/// µs bucket, then "# Min/Avg/Max Latencies").
fn parse_cyclictest(when: &'static str, text: &str) -> Result<CyclictestFigures> {
    let mut buckets: Vec<(f64, u64)> = Vec::new();
    let (mut min, mut avg, mut max) = (f64::NAN, f64::NAN, f64::NAN);
    for line in text.lines() {
        let mut fields = line.split_whitespace();
        if line.starts_with('#') {
            let rest: Vec<&str> = line.split(':').collect();
            let value = rest
                .get(1)
                .and_then(|v| v.split_whitespace().next())
                .and_then(|v| v.parse::<f64>().ok());
            if line.starts_with("# Min Latencies") {
                min = value.unwrap_or(f64::NAN);
            } else if line.starts_with("# Avg Latencies") {
                avg = value.unwrap_or(f64::NAN);
            } else if line.starts_with("# Max Latencies") {
                max = value.unwrap_or(f64::NAN);
            }
            continue;
        }
        if let (Some(l), Some(c)) = (fields.next(), fields.next()) {
            if let (Ok(l), Ok(c)) = (l.parse::<f64>(), c.parse::<u64>()) {
                buckets.push((l, c));
            }
        }
    }
    let total: u64 = buckets.iter().map(|b| b.1).sum();
    if total == 0 {
        bail!("cyclictest printed no histogram");
    }
    let quantile = |q: f64| {
        let target = (q * total as f64).ceil() as u64;
        let mut acc = 0;
        for (l, c) in &buckets {
            acc += c;
            if acc >= target {
                return *l;
            }
        }
        buckets.last().map_or(f64::NAN, |b| b.0)
    };
    Ok(CyclictestFigures {
        when,
        min_us: min,
        avg_us: avg,
        max_us: max,
        p50_us: quantile(0.5),
        p99_us: quantile(0.99),
        p999_us: quantile(0.999),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_cyclictest_histogram() {
        let text = "000000 000000\n000001 000010\n000002 000080\n000003 000009\n000010 000001\n# Total: 000000100\n# Min Latencies: 00001\n# Avg Latencies: 00002\n# Max Latencies: 00010\n";
        let f = parse_cyclictest("before", text).unwrap();
        assert_eq!((f.min_us, f.avg_us, f.max_us), (1.0, 2.0, 10.0));
        assert_eq!((f.p50_us, f.p99_us, f.p999_us), (2.0, 3.0, 10.0));
    }
}
