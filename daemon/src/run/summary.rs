//! What `servod run` (and `servod bench loop`) report when the loop ends:
//! the closing summary, printed and as `--summary-json`.

use std::sync::atomic::Ordering;

use firmware_model::control::schedule::Schedule;
use serde::{Deserialize, Serialize};

use crate::run::bus_watch::BusHealthSummary;
use crate::run::counters::CounterSnapshot;
use crate::run::rt::Shared;
use crate::run::supervise::state_name;
use crate::run::telemetry::{Percentiles, Telemetry, Tracking};

/// Loop figures of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopFigures {
    /// Cycles run.
    pub cycles: u64,
    /// Actual minus scheduled wake time.
    pub wakeup_latency_us: Percentiles,
    /// SYNC sent → last feedback frame received.
    pub receive_latency_us: Percentiles,
    /// Controller step + sends.
    pub compute_us: Percentiles,
    /// Cycles that ended after the next deadline.
    pub overruns: u64,
    /// Records the supervisor could not keep up with.
    pub records_lost: u64,
    /// SCHED_FIFO was in effect.
    pub sched_fifo: bool,
    /// mlockall was in effect.
    pub mlockall: bool,
    /// The loop was pinned to a CPU that servod's other threads were kept
    /// off (`realtime.cpu`).
    pub others_off_cpu: bool,
}

impl LoopFigures {
    /// The figures so far (`counters`: a snapshot of `shared`'s).
    pub fn collect(shared: &Shared, telemetry: &Telemetry, counters: &CounterSnapshot) -> Self {
        LoopFigures {
            cycles: counters.cycles,
            wakeup_latency_us: telemetry.wakeup(),
            receive_latency_us: telemetry.receive(),
            compute_us: telemetry.compute(),
            overruns: counters.overruns,
            records_lost: shared.records_lost.load(Ordering::Relaxed),
            sched_fifo: shared.fifo.load(Ordering::Relaxed) == 1,
            mlockall: shared.mlock.load(Ordering::Relaxed) == 1,
            others_off_cpu: shared.pinned.load(Ordering::Relaxed) == 1
                && shared.others_off_cpu.load(Ordering::Relaxed) == 1,
        }
    }
}

/// What `servod run` prints when it ends.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Final state.
    pub final_state: String,
    /// Fault code (0: none).
    pub fault_code: u16,
    /// Loop figures.
    pub loop_figures: LoopFigures,
    /// Tracking error while active.
    pub tracking: Tracking,
    /// Scheduled gain, A/m.
    pub scheduled_gain_a_per_m: f64,
    /// K_v, 1/s.
    pub kv_per_s: f64,
    /// T_v, s.
    pub tv_s: f64,
    /// Dither mΩ (0: none).
    pub dither_m_omega: f64,
    /// Predicted closed-loop time constant, s.
    pub closed_loop_time_constant_s: f64,
    /// Every counter, by name.
    pub counters: CounterSnapshot,
    /// The bus's health: state, the policy's fault, a count per class of
    /// the policy table (docs/reliability.md).
    pub bus_health: BusHealthSummary,
    /// The online model estimate at the end (`[model_tracking]`).
    #[serde(default)]
    pub model: Option<crate::run::telemetry::ModelFigures>,
}

impl Summary {
    /// The summary of a stopped loop with its last `schedule` and the
    /// model estimate at the end.
    pub fn collect(
        shared: &Shared,
        telemetry: &Telemetry,
        schedule: &Schedule,
        bus_health: BusHealthSummary,
        model: Option<crate::run::telemetry::ModelFigures>,
    ) -> Summary {
        let counters = shared.counters.snapshot();
        Summary {
            final_state: state_name(shared.state.load(Ordering::Relaxed)).into(),
            fault_code: shared.fault.load(Ordering::Relaxed) as u16,
            loop_figures: LoopFigures::collect(shared, telemetry, &counters),
            tracking: telemetry.tracking(),
            scheduled_gain_a_per_m: schedule.gain_a_per_m,
            kv_per_s: schedule.kv_per_s,
            tv_s: schedule.tv_s,
            dither_m_omega: schedule.m_omega,
            closed_loop_time_constant_s: schedule.closed_loop_time_constant_s,
            counters,
            bus_health,
            model,
        }
    }

    /// Prints the closing summary. A closed stdout (`servod run | head`)
    /// loses the summary, never the run: the loop has already ramped down.
    pub fn print(&self) {
        use std::fmt::Write as _;
        use std::io::Write as _;
        let l = &self.loop_figures;
        let mut text = String::new();
        // Invariant: writing to a String cannot fail, so `let _` loses nothing.
        macro_rules! line {
            ($($arg:tt)*) => { let _ = writeln!(text, $($arg)*); };
        }
        line!("servod summary");
        line!(
            "  final state            {} (fault code {:#06x})",
            self.final_state,
            self.fault_code
        );
        line!(
            "  cycles                 {} ({} overruns)",
            l.cycles,
            l.overruns
        );
        line!(
            "  wake-up latency, us    p50 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1}",
            l.wakeup_latency_us.p50,
            l.wakeup_latency_us.p99,
            l.wakeup_latency_us.p999,
            l.wakeup_latency_us.max
        );
        line!(
            "  receive latency, us    p50 {:.1}  p99 {:.1}  max {:.1}",
            l.receive_latency_us.p50,
            l.receive_latency_us.p99,
            l.receive_latency_us.max
        );
        line!("  SCHED_FIFO / mlockall  {} / {}", l.sched_fifo, l.mlockall);
        let b = &self.bus_health;
        let seen: Vec<String> = b
            .counts
            .iter()
            .filter(|(_, n)| **n > 0)
            .map(|(class, n)| format!("{class} {n}"))
            .collect();
        line!(
            "  CAN bus                {}{}; {}",
            b.state,
            b.fault
                .as_ref()
                .map_or(String::new(), |f| format!(" (fault: {f})")),
            if seen.is_empty() {
                "no error frames, no drops".to_string()
            } else {
                seen.join(", ")
            }
        );
        line!(
            "  tracking error         rms {:.3} mm, max {:.3} mm over {} active cycles",
            self.tracking.rms_m * 1e3,
            self.tracking.max_abs_m * 1e3,
            self.tracking.samples
        );
        line!(
            "  schedule               gain {:.3} A/m, K_v {:.1} 1/s, T_v {:.3} ms, dither mOmega {:.3}, closed-loop tau {:.2} ms",
            self.scheduled_gain_a_per_m,
            self.kv_per_s,
            self.tv_s * 1e3,
            self.dither_m_omega,
            self.closed_loop_time_constant_s * 1e3
        );
        match &self.model {
            Some(m) => {
                line!(
                    "  model estimate         K_v {:.1} ± {:.1} 1/s, T_v {}, {}{}",
                    m.kv_per_s,
                    m.kv_std_per_s,
                    m.tv_s
                        .map_or("unresolved".to_string(), |t| format!("{:.3} ms", t * 1e3)),
                    m.samples_label(),
                    if m.drifted {
                        ", drifted from the schedule"
                    } else {
                        ""
                    }
                );
            }
            None => {
                line!("  model estimate         none (the piston did not move while active)");
            }
        }
        if let Err(e) = std::io::stdout().lock().write_all(text.as_bytes()) {
            if e.kind() != std::io::ErrorKind::BrokenPipe {
                tracing::warn!("printing the summary: {e}");
            }
        }
    }
}
