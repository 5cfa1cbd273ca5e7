//! cyclictest (Debian's rt-tests) run with the loop's own settings, and its
//! histogram read back as percentiles: the floor `servod bench loop
//! --vs-cyclictest` compares with.

use std::process::{Child, Command, Stdio};

use anyhow::{bail, Context, Result};
use serde::Serialize;

#[derive(Serialize)]
pub(super) struct CyclictestFigures {
    pub(super) when: &'static str,
    /// What cyclictest said it held /dev/cpu_dma_latency at, µs (none: it
    /// did not say, e.g. with `--laptop` or when it could not open it).
    pub(super) cpu_dma_latency_us: Option<u32>,
    pub(super) min_us: f64,
    pub(super) avg_us: f64,
    pub(super) max_us: f64,
    pub(super) p50_us: f64,
    pub(super) p99_us: f64,
    pub(super) p999_us: f64,
}

/// What cyclictest is run with: the loop's own settings.
pub(super) struct CyclictestArgs {
    pub(super) hz: f64,
    pub(super) priority: i32,
    pub(super) cpu: Option<usize>,
    pub(super) mlockall: bool,
    pub(super) seconds: f64,
    /// The latency request the loop holds (none: `--laptop`).
    pub(super) latency_us: Option<u32>,
}

/// cyclictest's arguments for `c`: one thread, the loop's interval, its
/// policy (SCHED_FIFO at its priority, or SCHED_OTHER: cyclictest then must
/// not be given `--priority`, which it would take as FIFO), its CPU and
/// memory locking, and a 1 µs histogram up to 100 ms; the loop's latency
/// request: none at 0 µs (cyclictest's default), `--latency=N` at N, and
/// `--laptop` (no request) when the loop holds none.
fn cyclictest_command_args(c: &CyclictestArgs) -> Vec<String> {
    let interval_us = ((1e6 / c.hz).round() as u64).max(1);
    let mut args = vec![
        "--quiet".to_string(),
        "--threads=1".to_string(),
        format!("--interval={interval_us}"),
        format!("--duration={}", (c.seconds.ceil() as u64).max(1)),
        "--histogram=100000".to_string(),
    ];
    match c.latency_us {
        None => args.push("--laptop".to_string()),
        Some(0) => {}
        Some(us) => args.push(format!("--latency={us}")),
    }
    if c.priority > 0 {
        args.push(format!("--priority={}", c.priority));
    } else {
        args.push("--policy=other".to_string());
    }
    if c.mlockall {
        args.push("--mlockall".to_string());
    }
    if let Some(cpu) = c.cpu {
        args.push(format!("--affinity={cpu}"));
    }
    args
}

/// Runs cyclictest with a histogram and reads its percentiles.
pub(super) fn run_cyclictest(when: &'static str, c: &CyclictestArgs) -> Result<CyclictestFigures> {
    finish_cyclictest(when, spawn_cyclictest(c)?)
}

/// Starts cyclictest with a histogram, its output captured.
pub(super) fn spawn_cyclictest(c: &CyclictestArgs) -> Result<Child> {
    Command::new("cyclictest")
        .args(cyclictest_command_args(c))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .context("running cyclictest (install Debian's rt-tests: apt-get install rt-tests)")
}

/// Waits for a cyclictest of [`spawn_cyclictest`] and reads its percentiles.
pub(super) fn finish_cyclictest(when: &'static str, child: Child) -> Result<CyclictestFigures> {
    let out = child.wait_with_output().context("waiting for cyclictest")?;
    if !out.status.success() {
        bail!(
            "cyclictest failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    parse_cyclictest(when, &String::from_utf8_lossy(&out.stdout))
}

/// Parses cyclictest's `--histogram` output (one "latency count" line per
/// µs bucket, then "# Min/Avg/Max Latencies" and "# Histogram Overflows",
/// the samples beyond the last bucket: a quantile that falls among them is
/// the maximum).
fn parse_cyclictest(when: &'static str, text: &str) -> Result<CyclictestFigures> {
    let mut buckets: Vec<(f64, u64)> = Vec::new();
    let (mut min, mut avg, mut max) = (f64::NAN, f64::NAN, f64::NAN);
    let mut overflows = 0u64;
    let mut latency_us = None;
    for line in text.lines() {
        if let Some(comment) = line.strip_prefix('#') {
            // "# /dev/cpu_dma_latency set to 0us"
            if let Some(rest) = comment.trim().strip_prefix("/dev/cpu_dma_latency set to ") {
                latency_us = rest.trim().trim_end_matches("us").parse().ok();
                continue;
            }
            let Some((key, value)) = comment.split_once(':') else {
                continue;
            };
            let value = value.split_whitespace().next().unwrap_or_default();
            let number = value.parse::<f64>().unwrap_or(f64::NAN);
            match key.trim() {
                "Min Latencies" => min = number,
                "Avg Latencies" => avg = number,
                "Max Latencies" => max = number,
                "Histogram Overflows" => overflows = value.parse().unwrap_or(0),
                _ => {}
            }
            continue;
        }
        let mut fields = line.split_whitespace();
        if let (Some(l), Some(c)) = (fields.next(), fields.next()) {
            if let (Ok(l), Ok(c)) = (l.parse::<f64>(), c.parse::<u64>()) {
                buckets.push((l, c));
            }
        }
    }
    let in_buckets: u64 = buckets.iter().map(|b| b.1).sum();
    let total = in_buckets + overflows;
    if total == 0 {
        bail!("cyclictest printed no histogram");
    }
    let beyond = if max.is_finite() {
        max
    } else {
        buckets.last().map_or(f64::NAN, |b| b.0 + 1.0)
    };
    let quantile = |q: f64| {
        let target = ((q * total as f64).ceil() as u64).max(1);
        let mut acc = 0;
        for (l, c) in &buckets {
            acc += c;
            if acc >= target {
                return *l;
            }
        }
        beyond
    };
    Ok(CyclictestFigures {
        when,
        cpu_dma_latency_us: latency_us,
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
        assert_eq!(f.cpu_dma_latency_us, None);
    }

    #[test]
    fn overflows_count_towards_the_quantiles() {
        // 990 samples at 5 us, 10 beyond the histogram: p99.9 is the max.
        let text = "# /dev/cpu_dma_latency set to 0us\n000005 000990\n# Total: 000001000\n# Min Latencies: 00005\n# Avg Latencies: 00150\n# Max Latencies: 123456\n# Histogram Overflows: 00010\n# Histogram Overflow at cycle number:\n# Thread 0: 00001 00002\n";
        let f = parse_cyclictest("after", text).unwrap();
        assert_eq!((f.p50_us, f.p99_us), (5.0, 5.0));
        assert_eq!((f.p999_us, f.max_us), (123456.0, 123456.0));
        assert_eq!(f.cpu_dma_latency_us, Some(0));
    }

    #[test]
    fn no_histogram_is_an_error() {
        assert!(parse_cyclictest("before", "# Total: 0\n").is_err());
    }

    #[test]
    fn cyclictest_follows_the_loop_settings() {
        let mut c = CyclictestArgs {
            hz: 1000.0,
            priority: 80,
            cpu: Some(1),
            mlockall: true,
            seconds: 2.5,
            latency_us: Some(0),
        };
        let args = cyclictest_command_args(&c);
        for a in [
            "--interval=1000",
            "--duration=3",
            "--priority=80",
            "--mlockall",
            "--affinity=1",
        ] {
            assert!(args.iter().any(|x| x == a), "{a} missing from {args:?}");
        }
        // At 0 µs cyclictest's defaults hold the same request as the loop.
        assert!(!args
            .iter()
            .any(|x| x == "--laptop" || x.starts_with("--latency")));
        c.latency_us = Some(50);
        assert!(cyclictest_command_args(&c).contains(&"--latency=50".to_string()));
        c.latency_us = None;
        assert!(cyclictest_command_args(&c).contains(&"--laptop".to_string()));
        // Under the normal scheduler, no --priority (cyclictest would take
        // it as SCHED_FIFO) and no mlockall when the loop does not lock.
        c.priority = 0;
        c.mlockall = false;
        c.cpu = None;
        let args = cyclictest_command_args(&c);
        assert!(args.iter().any(|x| x == "--policy=other"));
        assert!(!args.iter().any(|x| x.starts_with("--priority")
            || x == "--mlockall"
            || x.starts_with("--affinity")));
    }
}
