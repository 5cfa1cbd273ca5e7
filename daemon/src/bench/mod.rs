//! `servod bench loop`: the real-time cycle exactly as `servod run` runs
//! it (same thread setup, same code path, same codec), with the bus
//! replaced by an in-process loopback to hil-sim's real valve and sensor
//! node on another thread, so that it runs on machines without CAN.
//! Figures, not asserts.
//!
//! The simulated rig's thread stands for the valve and sensor nodes, which
//! on a real bus answer each SYNC in bounded time whatever the controller's
//! machine is doing; so when the loop runs under SCHED_FIFO at priority p,
//! the rig's thread (which reports its own thread id) is put at p − 1
//! (otherwise, on a loaded machine, the
//! normal scheduler delays its answers past the receive window and the
//! figures describe that, not the loop). The loop holds
//! `/dev/cpu_dma_latency` at `realtime.cpu_dma_latency_us` (default 0) as
//! `servod run` does. `--vs-cyclictest` runs cyclictest with the same
//! interval, policy, priority, affinity and memory locking, at its defaults
//! otherwise: it then holds the same latency request itself (0 µs, or
//! `--latency=N` for another configured value). `--laptop` is the
//! comparison without the request: servod holds none and cyclictest gets
//! `--laptop`.
//!
//! See docs/performance.md for the figures of one machine.

mod cyclictest;

use std::path::PathBuf;

use anyhow::{bail, Result};
use serde::Serialize;

use cyclictest::{
    finish_cyclictest, run_cyclictest, spawn_cyclictest, CyclictestArgs, CyclictestFigures,
};

use crate::output::print_json;
use crate::run::{self, loopback, rt::RtSettings, rt_sys, telemetry::Percentiles, LoopFigures};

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
    /// Pin the loop thread to this CPU (0 or more, a CPU of this machine).
    #[arg(long, value_parser = parse_cpu)]
    cpu: Option<usize>,
    /// Do not mlockall.
    #[arg(long)]
    no_mlock: bool,
    /// Also run cyclictest (Debian's rt-tests) at the same interval,
    /// priority and duration before and after (or during, `--alongside`),
    /// and compare.
    #[arg(long)]
    vs_cyclictest: bool,
    /// With --vs-cyclictest: run cyclictest during the loop instead of
    /// before and after it, so that both see the same stalls of the
    /// machine. Each then has the other beside it (a thread waking at the
    /// same rate, at the same priority: a few µs when both wake on one
    /// CPU).
    #[arg(long, requires = "vs_cyclictest")]
    alongside: bool,
    /// The laptop comparison: hold no /dev/cpu_dma_latency request (the
    /// CPUs may sleep in deep idle states), and run cyclictest with
    /// `--laptop`, which does the same.
    #[arg(long)]
    laptop: bool,
    /// Do not fault on missing feedback or overruns (raises
    /// control.feedback_timeout_cycles and overrun_fault_count), so that a
    /// stall of the machine does not end the active phase and every cycle
    /// measured is an active one. `servod run` would have faulted; the
    /// report still counts the overruns and the missing feedback.
    #[arg(long)]
    keep_active: bool,
    /// Run the loop (and cyclictest) at a period of 1/--hz rounded to a
    /// whole µs plus 3 µs, so that the deadlines pass through every phase
    /// of the machine's periodic work (a hypervisor's 1 kHz timer, say)
    /// every third of a second. At exactly 1/--hz a run's wake-ups keep one
    /// phase throughout, and its p99 can depend on which phase that is more
    /// than on the loop: see docs/performance.md. The dither's frequency is
    /// scaled with the rate (the same cycles per half period).
    #[arg(long)]
    sweep_phase: bool,
    /// servod.toml for the controller settings (default: built-in).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Report {
    /// The loop's rate, Hz (with `--sweep-phase`, a little below --hz).
    hz: f64,
    /// `--sweep-phase`: the period was 3 µs longer than 1/--hz.
    sweep_phase: bool,
    seconds: f64,
    /// Cycles run.
    cycles: u64,
    /// Actual minus scheduled wake time of each cycle.
    wakeup_latency_us: Percentiles,
    /// End of the receive window to the last frame sent (controller + sends).
    compute_us: Percentiles,
    /// SYNC sent to the last feedback frame received (the simulated rig's
    /// answer time; cycles whose feedback was incomplete are left out).
    receive_latency_us: Percentiles,
    /// Cycles that ended after the next cycle's deadline.
    overruns: u64,
    /// Deadlines at which no cycle started: the slots an overrun skipped
    /// (the loop does not burst to catch up).
    missed_deadlines: u64,
    /// Cycles whose position or valve status had not arrived by the
    /// receive deadline.
    missing_feedback: u64,
    /// The loop thread ran under SCHED_FIFO.
    sched_fifo: bool,
    /// mlockall was in effect.
    mlockall: bool,
    /// `--cpu`: the CPU the loop was pinned to.
    cpu: Option<usize>,
    /// With `--cpu`: servod's other threads (the simulated rig's among them)
    /// were kept off that CPU.
    others_off_cpu: bool,
    /// The /dev/cpu_dma_latency request the loop held, µs (none: not held,
    /// by `--laptop`, `realtime.cpu_dma_latency_us = -1`, or because the
    /// file could not be opened).
    cpu_dma_latency_us: Option<u32>,
    /// `floor` (cyclictest at its defaults, the latency request held by
    /// both) or `laptop` (`--laptop`: held by neither), with `, alongside`
    /// when cyclictest ran during the loop (`--alongside`).
    comparison: &'static str,
    /// The simulated rig's thread ran under SCHED_FIFO (at priority − 1).
    rig_sched_fifo: bool,
    /// `--keep-active`: faults on missing feedback and overruns were off.
    keep_active: bool,
    /// The controller's state at the end (`active` unless it faulted).
    final_state: String,
    /// Its fault code (0: none).
    fault_code: u16,
    cyclictest: Vec<CyclictestFigures>,
    ratio_to_cyclictest: Option<Ratios>,
}

/// Ours over the mean of cyclictest's runs; `None` where cyclictest's
/// figure is 0 (its resolution is 1 µs).
#[derive(Serialize)]
struct Ratios {
    p50: Option<f64>,
    p99: Option<f64>,
    p999: Option<f64>,
    max: Option<f64>,
}

pub fn run(args: Args) -> Result<()> {
    match args.command {
        BenchCommand::Loop(a) => bench_loop(a),
    }
}

fn bench_loop(a: LoopArgs) -> Result<()> {
    check_args(&a)?;
    let hz = loop_hz(&a);
    let prepared = prepare(&a, hz)?;
    let period_s = 1.0 / hz;
    let max_cycles = ((a.seconds * hz).round() as u64).max(1);
    let latency_request_us = if a.laptop {
        None
    } else {
        prepared.loaded.config.realtime.cpu_dma_latency_request_us()
    };
    let cyclictest_args = CyclictestArgs {
        hz,
        priority: a.priority,
        cpu: a.cpu,
        mlockall: !a.no_mlock,
        seconds: a.seconds,
        latency_us: latency_request_us,
    };
    let mut cyclictest = Vec::new();
    if a.vs_cyclictest && !a.alongside {
        cyclictest.push(run_cyclictest("before", &cyclictest_args)?);
    }
    let (bus, rig_thread) = loopback::pair_in_mode(
        prepared.loaded.rig.clone(),
        prepared.loaded.config.nodes,
        period_s,
        prepared.loaded.config.can.fd,
    )?;
    let rig_sched_fifo = a.priority > 0 && rig_thread.raise_below(a.priority);
    let settings = RtSettings {
        priority: (a.priority > 0).then_some(a.priority),
        cpu: a.cpu,
        lock_memory: !a.no_mlock,
        receive_deadline_fraction: prepared.loaded.config.realtime.receive_deadline_fraction,
        max_cycles: Some(max_cycles),
    };
    // Held for the loop only (cyclictest holds its own), opened before the
    // real-time thread starts.
    let latency = rt_sys::hold_cpu_dma_latency(latency_request_us);
    let during = if a.alongside {
        Some(spawn_cyclictest(&cyclictest_args)?)
    } else {
        None
    };
    let summary = run::supervise(Default::default(), prepared, bus, settings, None, None);
    let held_us = latency.as_ref().map(rt_sys::LatencyRequest::us);
    drop(latency);
    let summary = summary?;
    drop(rig_thread);
    if let Some(child) = during {
        cyclictest.push(finish_cyclictest("during", child)?);
    } else if a.vs_cyclictest {
        cyclictest.push(run_cyclictest("after", &cyclictest_args)?);
    }
    let report = Report {
        hz,
        sweep_phase: a.sweep_phase,
        seconds: a.seconds,
        cycles: summary.loop_figures.cycles,
        wakeup_latency_us: summary.loop_figures.wakeup_latency_us,
        compute_us: summary.loop_figures.compute_us,
        receive_latency_us: summary.loop_figures.receive_latency_us,
        overruns: summary.loop_figures.overruns,
        // The loop ends at slot max_cycles (nothing here stops the
        // controller), so every slot without a cycle was skipped.
        missed_deadlines: max_cycles.saturating_sub(summary.loop_figures.cycles),
        missing_feedback: summary.counters.missing_feedback,
        sched_fifo: summary.loop_figures.sched_fifo,
        mlockall: summary.loop_figures.mlockall,
        cpu: a.cpu,
        others_off_cpu: summary.loop_figures.others_off_cpu,
        cpu_dma_latency_us: held_us,
        comparison: match (a.laptop, a.alongside) {
            (false, false) => "floor",
            (false, true) => "floor, alongside",
            (true, false) => "laptop",
            (true, true) => "laptop, alongside",
        },
        rig_sched_fifo,
        keep_active: a.keep_active,
        final_state: summary.final_state,
        fault_code: summary.fault_code,
        ratio_to_cyclictest: ratios(&summary.loop_figures, &cyclictest),
        cyclictest,
    };
    if a.json {
        return print_json(&report);
    }
    print_report(&report);
    Ok(())
}

fn check_args(a: &LoopArgs) -> Result<()> {
    if !(a.hz.is_finite() && a.hz > 0.0 && a.seconds.is_finite() && a.seconds > 0.0) {
        bail!(
            "--hz and --seconds must be finite and > 0 (got {} and {})",
            a.hz,
            a.seconds
        );
    }
    if !(0..=99).contains(&a.priority) {
        bail!(
            "--priority = {} is out of range: 1..=99 for SCHED_FIFO, 0 for the normal scheduler",
            a.priority
        );
    }
    Ok(())
}

/// The µs added to the period by `--sweep-phase`: the phase of the
/// deadlines moves by this much a cycle, through a 1 ms period of the
/// machine's in 333 cycles.
const PHASE_SWEEP_US: f64 = 3.0;

/// The loop's rate: `--hz`, or with `--sweep-phase` one whose period is a
/// whole number of µs (as cyclictest's interval) [`PHASE_SWEEP_US`] longer.
fn loop_hz(a: &LoopArgs) -> f64 {
    if a.sweep_phase {
        1e6 / ((1e6 / a.hz).round() + PHASE_SWEEP_US)
    } else {
        a.hz
    }
}

/// servod run's preparation, with the bench's rate `hz` (with
/// `--sweep-phase`, the dither's frequency scaled by hz / --hz) and
/// `--keep-active`.
fn prepare(a: &LoopArgs, hz: f64) -> Result<run::Prepared> {
    let mut prepared = run::prepare(a.config.as_deref(), None, "sine:0.002:5@0.1")?;
    let control = &mut prepared.loaded.config.control;
    if a.sweep_phase && control.dither.is_on() {
        // --sweep-phase: the same number of cycles in each half period of
        // the dither as at --hz.
        control.dither.frequency_hz *= hz / a.hz;
    }
    control.loop_hz = hz;
    if a.keep_active {
        control.feedback_timeout_cycles = u32::MAX;
        control.overrun_fault_count = u32::MAX;
    }
    control.validate()?;
    if let Err(e) = run::check_bus_load(&prepared.loaded) {
        // The loopback bus has no bit rate; servod run would refuse.
        tracing::warn!("{e:#} (servod run would refuse this rate; the bench runs it anyway)");
    }
    prepared.schedule =
        run::schedule_for(&prepared.loaded.rig, &prepared.loaded.config.control, None)?;
    Ok(prepared)
}

/// Ours over the mean of cyclictest's runs, when there were any.
fn ratios(l: &LoopFigures, cyclictest: &[CyclictestFigures]) -> Option<Ratios> {
    if cyclictest.is_empty() {
        return None;
    }
    let n = cyclictest.len() as f64;
    let mean = |f: fn(&CyclictestFigures) -> f64| cyclictest.iter().map(f).sum::<f64>() / n;
    let ratio = |ours: f64, theirs: f64| (theirs > 0.0).then(|| ours / theirs);
    Some(Ratios {
        p50: ratio(l.wakeup_latency_us.p50, mean(|c| c.p50_us)),
        p99: ratio(l.wakeup_latency_us.p99, mean(|c| c.p99_us)),
        p999: ratio(l.wakeup_latency_us.p999, mean(|c| c.p999_us)),
        max: ratio(l.wakeup_latency_us.max, mean(|c| c.max_us)),
    })
}

fn print_report(report: &Report) {
    let w = &report.wakeup_latency_us;
    println!(
        "servod bench loop: {} Hz for {} s ({} cycles), loopback bus to the simulated rig",
        (report.hz * 1e3).round() / 1e3,
        report.seconds,
        report.cycles
    );
    if report.sweep_phase {
        println!(
            "  --sweep-phase: period {:.0} us, the deadlines' phase moving {PHASE_SWEEP_US} us a cycle",
            1e6 / report.hz
        );
    }
    let held = |us: Option<u32>| us.map_or("not held".to_string(), |us| format!("{us} us"));
    println!(
        "  SCHED_FIFO {}  mlockall {}  rig thread SCHED_FIFO {}  /dev/cpu_dma_latency {}",
        report.sched_fifo,
        report.mlockall,
        report.rig_sched_fifo,
        held(report.cpu_dma_latency_us)
    );
    if let Some(cpu) = report.cpu {
        println!(
            "  pinned to CPU {cpu}, servod's other threads (the rig's too) kept off it: {}",
            report.others_off_cpu
        );
    }
    println!(
        "  wake-up latency, us   p50 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}",
        w.p50, w.p99, w.p999, w.max
    );
    let c = &report.compute_us;
    println!(
        "  compute, us           p50 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}",
        c.p50, c.p99, c.p999, c.max
    );
    let r = &report.receive_latency_us;
    println!(
        "  receive, us           p50 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}",
        r.p50, r.p99, r.p999, r.max
    );
    println!(
        "  overruns {}  missed deadlines {}  missing feedback {}",
        report.overruns, report.missed_deadlines, report.missing_feedback
    );
    println!(
        "  final state           {} (fault code {:#06x}){}",
        report.final_state,
        report.fault_code,
        if report.keep_active {
            ", --keep-active"
        } else {
            ""
        }
    );
    for ct in &report.cyclictest {
        println!(
            "  cyclictest ({:6})   p50 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}  /dev/cpu_dma_latency {}",
            ct.when,
            ct.p50_us,
            ct.p99_us,
            ct.p999_us,
            ct.max_us,
            held(ct.cpu_dma_latency_us)
        );
    }
    if let Some(r) = &report.ratio_to_cyclictest {
        let f = |x: Option<f64>| x.map_or("-".to_string(), |x| format!("{x:.2}"));
        println!(
            "  ours / cyclictest ({}) p50 {}  p99 {}  p99.9 {}  max {}",
            report.comparison,
            f(r.p50),
            f(r.p99),
            f(r.p999),
            f(r.max)
        );
    }
}

/// `--cpu`: a CPU number of this machine, with the range named.
fn parse_cpu(text: &str) -> std::result::Result<usize, String> {
    let cpu: i64 = text
        .parse()
        .map_err(|_| format!("`{text}` is not a CPU number (0, 1, ...)"))?;
    let cpu = usize::try_from(cpu)
        .map_err(|_| format!("{cpu} is not a CPU number: CPUs are 0 or more"))?;
    run::config::check_cpu("--cpu", cpu).map_err(|e| e.to_string())?;
    Ok(cpu)
}
