//! The soak run, in process (`tools/soak`, docs/reliability.md): servod's
//! controller with servod's bus-health shell (`run::bus_watch`: the
//! real-time thread's reporter and the supervisor's watch) against
//! hil-sim's real nodes behind its real fault layer, in lockstep on
//! simulated time (`hil_sim::pair::Pair`, 1 Mbit/s bus with arbitration).
//! Faults of every error-frame class and a babbling node at random times
//! from a seed; after each the reaction is checked against the policy:
//!
//! * bus off: the disabled command with zero current within 5 cycles of
//!   the frame reaching the controller, fault 0x8100, held through the
//!   restart (EMCY 0x8140 within 5 cycles of it) until the operator reset
//!   (a random 50-500 ms later, through `BusWatch::operator_reset`), then
//!   active again within `ready_cycles` + 10 cycles;
//! * every other class: no fault, the loop stays active;
//! * the babble (50 % load for 0.2-1 s, id 0x001, on top of the loop's own
//!   traffic): either the loop keeps running, or the feedback timeout
//!   (0x8130) with every command disabled until the feedback is complete
//!   again after the babble (within 1 s), then a reset and active again;
//! * every cycle's record follows the one before (none lost);
//! * the resident set does not grow (after a warm-up of 10 s simulated).
//!
//! ```sh
//! cargo run --release -p servod --example soak -- [--minutes N] [--seed S]
//! ```
//!
//! Prints the figures; exit status 1 when a check failed (each one named),
//! 101 on a panic.

use std::collections::BTreeMap;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use firmware_model::bus_health::PolicyConfig;
use firmware_model::control::cycle::{Controller, ReferenceSource};
use firmware_model::control::reference::{Basic, Reference};
use firmware_model::control::supervisor::State;
use firmware_model::protocol::{ControlWord, Message};
use hil_sim::fault_config::{Babble, ErrorFrameKind, ErrorInjection, FaultConfig};
use hil_sim::faults::{FaultLayer, WireFrame};
use hil_sim::node::{Node, NodeConfig};
use hil_sim::pair::{Event, Pair, PairConfig};
use servod::run::bus::RawErrorFrame;
use servod::run::bus_watch::{self, BusReporter, BusWatch};
use servod::run::rt::Shared;

/// Cycles within which the safe command must follow a bus off, and the
/// EMCY 0x8140 a restart.
const BOUND_CYCLES: u64 = 5;

/// splitmix64: the seed's stream of draws.
struct Draws(u64);

impl Draws {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The kinds drawn for an episode: every class but those that only follow
/// another (error active after a warning or error passive, restarted after
/// a bus off), in the docs' order.
fn episode_kinds() -> Vec<ErrorFrameKind> {
    ErrorFrameKind::ALL
        .into_iter()
        .filter(|k| !matches!(k, ErrorFrameKind::ErrorActive | ErrorFrameKind::Restarted))
        .collect()
}

/// The fault schedule of `seconds` of simulated time: an episode every
/// 2-4 s, every kind once in a shuffled order first, then drawn (bus off
/// twice as often); a bus off is followed by its restart 0.1-1 s later, a
/// warning or error passive by error active; one babble somewhere in the
/// middle.
fn schedule(draws: &mut Draws, seconds: f64) -> (FaultConfig, BTreeMap<&'static str, u64>) {
    let mut frames = Vec::new();
    let mut injected = BTreeMap::new();
    let mut t = 2.0;
    let babble_at = draws.uniform(0.3, 0.7) * seconds;
    let babble_s = draws.uniform(0.2, 1.0);
    // The first episodes: each kind once; then drawn with bus off twice
    // as likely as the others.
    let mut first = episode_kinds();
    let mut drawn = first.clone();
    drawn.push(ErrorFrameKind::BusOff);
    for i in (1..first.len()).rev() {
        first.swap(i, (draws.next() % (i as u64 + 1)) as usize);
    }
    first.reverse();
    while t < seconds - 3.0 {
        if (t..t + 3.0).contains(&babble_at) {
            t = babble_at + babble_s + 1.0;
            continue;
        }
        let kind = first
            .pop()
            .unwrap_or_else(|| drawn[(draws.next() % drawn.len() as u64) as usize]);
        frames.push(ErrorInjection::new(t, kind));
        *injected.entry(kind.name()).or_insert(0) += 1;
        let follow = match kind {
            ErrorFrameKind::BusOff => Some(ErrorFrameKind::Restarted),
            ErrorFrameKind::ErrorPassive | ErrorFrameKind::Warning => {
                Some(ErrorFrameKind::ErrorActive)
            }
            _ => None,
        };
        if let Some(f) = follow {
            frames.push(ErrorInjection::new(t + draws.uniform(0.1, 1.0), f));
            *injected.entry(f.name()).or_insert(0) += 1;
        }
        t += draws.uniform(2.0, 4.0);
    }
    *injected.entry("babble").or_insert(0) += 1;
    let faults = FaultConfig {
        error_frames: frames,
        babble: Some(Babble {
            at_s: babble_at,
            duration_s: babble_s,
            bus_load: 0.5,
            bitrate_bps: 1_000_000,
            id: 0x001,
            max_frames: Babble::MAX_FRAMES,
        }),
        ..FaultConfig::NONE
    };
    (faults, injected)
}

/// The resident set, KiB (VmRSS of /proc/self/status).
fn rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|n| n.parse().ok())
        })
        .unwrap_or(0)
}

/// What the soak measured and what failed.
#[derive(Default)]
struct Figures {
    cycles: u64,
    bus_offs: u64,
    worst_cycles_to_safe: u64,
    restarts_announced: u64,
    recoveries: u64,
    worst_cycles_to_active: u64,
    records_lost: u64,
    babble_faults: u64,
    babble_drain: Duration,
    failures: Vec<String>,
}

/// The bus-off episode in progress.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Episode {
    None,
    /// The bus-off frame reached the controller at this cycle.
    Off {
        at: u64,
        safe: bool,
    },
    /// The restart reached it at this cycle; the reset is due at `reset_at`.
    Restarted {
        at: u64,
        announced: bool,
        reset_at: Duration,
    },
    /// Reset at this cycle; waiting for active.
    Reset {
        at: u64,
    },
    /// The babble's traffic made the feedback late: faulted at this cycle
    /// (the feedback timeout); reset once the babble is over.
    BabbleFault {
        at: u64,
        missing: u64,
        quiet: u64,
    },
}

struct Soak {
    pair: Pair,
    reporter: BusReporter,
    watch: BusWatch,
    shared: Shared,
    episode: Episode,
    draws: Draws,
    figures: Figures,
    last_record: Option<u64>,
    ready_cycles: u64,
    /// When the babble starts and ends.
    babble: (Duration, Duration),
}

impl Soak {
    /// One step of the pair, the bus-health shell around it.
    fn step(&mut self) {
        if let Event::Delivered(t) = self.pair.step() {
            if let WireFrame::Error(e) = t.frame {
                let raw = RawErrorFrame {
                    id_word: e.id_word(),
                    data: e.data,
                };
                let controller = self.pair.controller_mut();
                let _ = self.reporter.error_frame(raw, controller);
                let k = self.figures.cycles;
                if e.id_word() & firmware_model::bus_health::error_frame::CAN_ERR_BUSOFF != 0 {
                    self.episode = Episode::Off { at: k, safe: false };
                    self.figures.bus_offs += 1;
                } else if e.id_word() & firmware_model::bus_health::error_frame::CAN_ERR_RESTARTED
                    != 0
                {
                    let reset_at =
                        self.pair.now + Duration::from_secs_f64(self.draws.uniform(0.05, 0.5));
                    self.episode = Episode::Restarted {
                        at: k,
                        announced: false,
                        reset_at,
                    };
                }
            }
        }
    }

    /// Runs one controller cycle and checks it.
    fn cycle(&mut self) -> Option<()> {
        let before = self.pair.counters.cycles;
        while self.pair.counters.cycles == before {
            self.step();
        }
        let out = *self.pair.last_cycle()?;
        if matches!(out.state, State::Ready | State::Active) {
            self.reporter.running();
        }
        self.watch.drain(&self.shared);
        let k = self.figures.cycles;
        self.figures.cycles += 1;
        if let Some(prev) = self.last_record {
            if out.record.cycle != prev + 1 {
                self.figures.records_lost += out.record.cycle.saturating_sub(prev + 1);
            }
        }
        self.last_record = Some(out.record.cycle);
        let codec = self.pair.codec;
        let msgs: Vec<Message> = out
            .frames
            .iter()
            .flatten()
            .filter_map(|f| codec.parse(f.id(), f.data()).ok())
            .collect();
        let disabled = msgs.iter().any(|m| {
            matches!(m, Message::ValveCommand(c)
                if c.control_word == ControlWord::DISABLED && c.current_setpoint_a == 0.0)
        });
        let emcy_8140 = msgs
            .iter()
            .any(|m| matches!(m, Message::Emcy(e) if e.error_code.0 == 0x8140));
        let fault = self.pair.controller().fault().0;
        match self.episode {
            Episode::None => {
                let (b0, b1) = self.babble;
                let babbling = (b0..b1 + Duration::from_millis(10)).contains(&self.pair.now);
                if out.state == State::Fault && babbling && fault == 0x8130 {
                    // The policy: a babbler that takes the bus from the
                    // feedback faults the loop by the feedback timeout.
                    self.figures.babble_faults += 1;
                    self.episode = Episode::BabbleFault {
                        at: k,
                        missing: 0,
                        quiet: 0,
                    };
                } else if out.state == State::Fault {
                    self.fail(format!("cycle {k}: fault {fault:#06x} without a bus off"));
                    self.reset(k);
                }
            }
            Episode::BabbleFault { at, missing, quiet } => {
                if !disabled {
                    self.fail(format!(
                        "cycle {k}: in the babble's fault (from {at}), a command not disabled"
                    ));
                }
                // After the babble, the frames queued behind it drain; the
                // reset once the feedback has been complete for 10 cycles.
                let now_missing = self.pair.controller().counters().missing_feedback;
                let quiet = if now_missing == missing { quiet + 1 } else { 0 };
                self.episode = Episode::BabbleFault {
                    at,
                    missing: now_missing,
                    quiet,
                };
                let after = self.pair.now.saturating_sub(self.babble.1);
                if self.pair.now > self.babble.1 && quiet >= 10 {
                    self.figures.babble_drain = self.figures.babble_drain.max(after);
                    self.reset(k);
                } else if after > Duration::from_secs(1) {
                    self.fail(format!("the feedback was not back 1 s after the babble ended (fault from cycle {at})"));
                    self.reset(k);
                }
            }
            Episode::Off { at, safe } => {
                if !safe && disabled {
                    self.figures.worst_cycles_to_safe =
                        self.figures.worst_cycles_to_safe.max(k - at);
                    self.episode = Episode::Off { at, safe: true };
                } else if !safe && k - at > BOUND_CYCLES {
                    self.fail(format!(
                        "bus off at cycle {at}: no safe command within {BOUND_CYCLES} cycles"
                    ));
                    self.episode = Episode::Off { at, safe: true };
                }
                if safe && fault != 0x8100 {
                    self.fail(format!(
                        "cycle {k}: after the bus off, fault {fault:#06x}, not 0x8100"
                    ));
                }
            }
            Episode::Restarted {
                at,
                announced,
                reset_at,
            } => {
                if out.state != State::Fault {
                    self.fail(format!(
                        "cycle {k}: {} after the restart, before the reset",
                        out.state.name()
                    ));
                }
                if !announced && emcy_8140 {
                    self.figures.restarts_announced += 1;
                    self.episode = Episode::Restarted {
                        at,
                        announced: true,
                        reset_at,
                    };
                } else if !announced && k - at > BOUND_CYCLES {
                    self.fail(format!(
                        "restart at cycle {at}: no EMCY 0x8140 within {BOUND_CYCLES} cycles"
                    ));
                    self.episode = Episode::Restarted {
                        at,
                        announced: true,
                        reset_at,
                    };
                }
                if self.pair.now >= reset_at {
                    self.reset(k);
                }
            }
            Episode::Reset { at } => {
                if out.state == State::Active {
                    self.figures.recoveries += 1;
                    self.figures.worst_cycles_to_active =
                        self.figures.worst_cycles_to_active.max(k - at);
                    self.episode = Episode::None;
                } else if k - at > self.ready_cycles + 10 {
                    self.fail(format!(
                        "reset at cycle {at}: not active {} cycles later",
                        k - at
                    ));
                    self.episode = Episode::None;
                }
            }
        }
        Some(())
    }

    /// The operator reset, as SIGUSR2 or the control socket give it.
    fn reset(&mut self, k: u64) {
        if self.watch.operator_reset() {
            self.pair.controller_mut().request_reset();
            self.episode = Episode::Reset { at: k };
        } else {
            self.fail(format!("cycle {k}: the reset was refused"));
        }
    }

    fn fail(&mut self, why: String) {
        if self.figures.failures.len() < 20 {
            eprintln!("soak: FAIL {why}");
        }
        self.figures.failures.push(why);
    }
}

fn main() -> ExitCode {
    let mut minutes = 1.0;
    let mut seed = 1u64;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let value = args.next();
        match (a.as_str(), value.as_deref().map(str::parse::<f64>)) {
            ("--minutes", Some(Ok(m))) if m > 0.0 && m <= 24.0 * 60.0 => minutes = m,
            ("--seed", Some(Ok(s))) if s >= 0.0 => seed = s as u64,
            _ => {
                eprintln!("usage: soak [--minutes N (0 < N <= 1440, simulated)] [--seed S]");
                return ExitCode::from(2);
            }
        }
    }
    let seconds = minutes * 60.0;
    let prepared = match servod::run::prepare(None, None, "hold") {
        Ok(p) => p,
        Err(e) => {
            eprintln!("soak: {e:#}");
            return ExitCode::FAILURE;
        }
    };
    let c = prepared.loaded.config.clone();
    let mut draws = Draws(seed);
    let (faults, injected) = schedule(&mut draws, seconds);
    let babble = faults.babble.map_or((Duration::ZERO, Duration::ZERO), |b| {
        let at = Duration::from_secs_f64(b.at_s);
        (at, at + Duration::from_secs_f64(b.duration_s))
    });
    if let Err(e) = faults.validate() {
        eprintln!("soak: the fault schedule: {e}");
        return ExitCode::FAILURE;
    }
    let reference = Reference::single(Basic::Sine {
        amplitude_m: 0.002,
        frequency_hz: 2.0,
        at_s: 0.1,
    });
    let controller = Controller::new(
        c.nodes,
        c.control,
        prepared.schedule,
        ReferenceSource::Program(reference),
    );
    let node_config = NodeConfig {
        nodes: c.nodes,
        ..NodeConfig::default()
    };
    let node = match Node::new(node_config, &prepared.loaded.rig, Duration::ZERO) {
        Ok(n) => n,
        Err(e) => {
            eprintln!("soak: the nodes: {e}");
            return ExitCode::FAILURE;
        }
    };
    let mut pair = Pair::new(
        controller,
        node,
        FaultLayer::new(faults, c.nodes),
        PairConfig::default(),
    );
    pair.keep = false;
    let (reporter, watch) =
        bus_watch::channel(PolicyConfig::DEFAULT, &[c.nodes.valve(), c.nodes.sensor()]);
    let mut soak = Soak {
        pair,
        reporter,
        watch: watch.on("the soak's bus", false),
        shared: Shared::default(),
        episode: Episode::None,
        draws,
        figures: Figures::default(),
        last_record: None,
        ready_cycles: u64::from(c.control.ready_cycles),
        babble,
    };
    let wall = Instant::now();
    let end = Duration::from_secs_f64(seconds);
    let warm = Duration::from_secs_f64(10.0_f64.min(seconds / 2.0));
    let mut rss_after_warmup = None;
    while soak.pair.now < end {
        if soak.cycle().is_none() {
            soak.fail("the controller stopped".into());
            break;
        }
        if rss_after_warmup.is_none() && soak.pair.now >= warm {
            rss_after_warmup = Some(rss_kib());
        }
    }
    let rss_end = rss_kib();
    let rss_start = rss_after_warmup.unwrap_or(rss_end);
    let f = &soak.figures;
    let seen = soak.watch.summary().counts;
    println!(
        "soak: seed {seed}, {minutes} min simulated ({} cycles at {} Hz) in {:.1} s wall",
        f.cycles,
        c.control.loop_hz,
        wall.elapsed().as_secs_f64()
    );
    let injected_text: Vec<String> = injected.iter().map(|(k, n)| format!("{k} {n}")).collect();
    let seen_text: Vec<String> = seen
        .iter()
        .filter(|(_, n)| **n > 0)
        .map(|(k, n)| format!("{k} {n}"))
        .collect();
    println!("  injected               {}", injected_text.join(", "));
    println!("  classified by servod   {}", seen_text.join(", "));
    println!(
        "  bus off                {} episodes, safe command within {} cycles (bound {BOUND_CYCLES}); EMCY 0x8140 after {} restarts",
        f.bus_offs, f.worst_cycles_to_safe, f.restarts_announced
    );
    println!(
        "  recovered after reset  {} times, active within {} cycles",
        f.recoveries, f.worst_cycles_to_active
    );
    println!(
        "  babble at 50 % load    {}",
        if f.babble_faults == 0 {
            "the loop kept running".to_string()
        } else {
            format!(
                "feedback timeout (0x8130) {} time(s), disabled throughout; feedback complete again {:.0} ms after the babble ended, then reset",
                f.babble_faults,
                f.babble_drain.as_secs_f64() * 1e3
            )
        }
    );
    println!("  records lost           {}", f.records_lost);
    println!(
        "  resident set           {rss_start} KiB after the warm-up, {rss_end} KiB at the end ({:+} KiB)",
        rss_end as i64 - rss_start as i64
    );
    let mut failures = f.failures.len();
    if f.records_lost != 0 {
        eprintln!("soak: FAIL {} records lost", f.records_lost);
        failures += 1;
    }
    // A few pages for the allocator's own bookkeeping; growth with the
    // run's length is what this catches.
    if rss_end > rss_start + 512 {
        eprintln!(
            "soak: FAIL the resident set grew by {} KiB",
            rss_end - rss_start
        );
        failures += 1;
    }
    for (class, n) in &injected {
        let key = class.replace('-', "_");
        let got = match key.as_str() {
            "babble" => continue,
            "rx_overflow" | "tx_overflow" => seen.get("controller_overflow").copied(),
            k => seen.get(k).copied(),
        };
        // A no-ack frame is also a protocol error (in the ACK slot); the
        // two controller overflows are one class.
        let also = |name: &str| injected.get(name).copied().unwrap_or(0);
        let want = match key.as_str() {
            "rx_overflow" => n + also("tx-overflow"),
            "tx_overflow" => n + also("rx-overflow"),
            "protocol" => n + also("no-ack"),
            _ => *n,
        };
        if got != Some(want) {
            eprintln!("soak: FAIL {class}: {n} injected, servod classified {got:?}");
            failures += 1;
        }
    }
    if failures > 0 {
        eprintln!("soak: {failures} check(s) failed");
        return ExitCode::FAILURE;
    }
    println!("soak: every check passed");
    ExitCode::SUCCESS
}
