//! The fault layer: a sans-IO middleware between the [`crate::node::Node`]
//! and the socket (smoltcp-style), which drops, delays, falsifies, corrupts
//! or silences the frames the nodes send, and injects a CAN error frame.
//!
//! ```text
//! Node ── Output.frames ──► FaultLayer::handle(now, sim_time_s, …) ──► Vec<WireFrame> ──► socket
//!                                  ▲ poll_timeout(): next delayed frame
//! ```
//!
//! The configuration is the rig file's `[faults]` section
//! ([`FaultConfig`]); the command line can override each key. Every fault
//! is logged with `tracing::warn!` when it starts. Start times are plant
//! (simulated) seconds, so that with `--clock sync` a fault run is as
//! deterministic as a clean one; the delay is wall time, since it is what
//! the controller sees. The order applied to a feedback frame is: silence,
//! drop, stuck position, noise, corruption, delay.

mod corrupt;

use std::collections::VecDeque;
use std::time::Duration;

use crate::fault_config::{Babble, ErrorInjection, FaultConfig, NodeReset, RigChange, SilentNodes};
use firmware_model::bus_health::table::EMCY_BUS_OFF;
use firmware_model::bus_health::{BusEvent, ErrorFrame};
use firmware_model::plant::{GaussianNoise, Xoshiro256StarStar};
use firmware_model::protocol::layout::{self, MessageKind};
use firmware_model::protocol::{
    Codec, Emcy, EmcyCode, ErrorRegister, Frame, Message, NodeIds, NodeRole,
};

/// The valve EMCY that stands in for an error frame where the interface
/// refuses error frames: 0x8140 for a bus off or restart ("recovered",
/// since the node is still talking), 0x8120 for error passive, 0x8100
/// (communication, generic) for the rest.
pub fn fallback_emcy(frame: &ErrorFrame) -> Message {
    let code = if frame
        .events()
        .iter()
        .any(|e| matches!(e, BusEvent::BusOff | BusEvent::Restarted))
    {
        EmcyCode::BUS_OFF_RECOVERED
    } else if frame
        .events()
        .iter()
        .any(|e| matches!(e, BusEvent::ErrorPassive { .. }))
    {
        EmcyCode::CAN_ERROR_PASSIVE
    } else {
        EMCY_BUS_OFF
    };
    Message::Emcy(Emcy {
        node: NodeRole::Valve,
        error_code: code,
        error_register: ErrorRegister(ErrorRegister::GENERIC | ErrorRegister::COMMUNICATION),
        vendor_data: [0; 5],
    })
}

/// What goes to the socket.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WireFrame {
    /// A data frame (possibly a deliberately malformed one).
    Data(Frame),
    /// An error frame.
    Error(ErrorFrame),
}

/// What the fault layer has done.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FaultCounters {
    /// Feedback frames dropped by `drop_fraction`.
    pub dropped: u64,
    /// Frames not sent because their node is silent.
    pub silenced: u64,
    /// Feedback frames held back by `delay_s`.
    pub delayed: u64,
    /// Feedback frames replaced by malformed ones.
    pub corrupted: u64,
    /// `actuator_position` frames that carried the frozen position.
    pub frozen: u64,
    /// Frames that got extra noise.
    pub noised: u64,
    /// Error frames injected.
    pub error_frames: u64,
    /// Heartbeats not sent ([`FaultConfig::heartbeat_silence`]).
    pub heartbeats_silenced: u64,
    /// Frames the babbler sent.
    pub babbled: u64,
    /// Node resets due ([`FaultConfig::node_resets`]; `all` counts one).
    pub node_resets: u64,
    /// Rig changes due ([`FaultConfig::rig_changes`]).
    pub rig_changes: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct Started {
    continuous: bool,
    freeze: bool,
    silent: bool,
    heartbeat_silent: bool,
}

/// The babbler once it has started: its frames are due at `start + i ·
/// interval` (wall time), `sent` of `count` out.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Babbling {
    start: Duration,
    interval: Duration,
    sent: u64,
    count: u64,
}

impl Babbling {
    fn next_due(&self) -> Option<Duration> {
        (self.sent < self.count).then(|| self.start + self.interval.mul_f64(self.sent as f64))
    }
}

/// The fault middleware. See the module docs.
#[derive(Debug, Clone)]
pub struct FaultLayer {
    config: FaultConfig,
    codec: Codec,
    draws: Xoshiro256StarStar,
    noise: GaussianNoise,
    delayed: VecDeque<(Duration, Frame)>,
    last_position_m: Option<f64>,
    frozen_position_m: Option<f64>,
    started: Started,
    /// The error frames in order of time, and how many are out.
    injections: Vec<ErrorInjection>,
    injected: usize,
    /// The node resets in order of time, and how many are done.
    resets: Vec<NodeReset>,
    reset_done: usize,
    /// The rig changes in order of time, and how many are done.
    rig_changes: Vec<RigChange>,
    rig_changes_done: usize,
    babbling: Option<Babbling>,
    nodes: NodeIds,
    counters: FaultCounters,
}

/// Capacity reserved for delayed frames: 1 s of feedback at 1 kHz, so the
/// queue does not reallocate in the receive loop for delays up to 1 s.
const DELAY_QUEUE_CAPACITY: usize = 3000;

impl FaultLayer {
    /// A layer for `config` (which must be valid,
    /// [`FaultConfig::validate`]) in front of the nodes of `nodes`.
    pub fn new(config: FaultConfig, nodes: NodeIds) -> Self {
        let capacity = if config.delay_s > 0.0 {
            DELAY_QUEUE_CAPACITY
        } else {
            0
        };
        FaultLayer {
            injections: config.injections(),
            injected: 0,
            resets: {
                let mut r = config.node_resets.clone();
                r.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
                r
            },
            reset_done: 0,
            rig_changes: {
                let mut c = config.rig_changes.clone();
                c.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
                c
            },
            rig_changes_done: 0,
            babbling: None,
            nodes,
            codec: Codec::new(nodes),
            draws: Xoshiro256StarStar::from_seed(config.seed),
            noise: GaussianNoise::from_seed(config.seed ^ 0x6E6F_6973_6500_0000),
            config,
            delayed: VecDeque::with_capacity(capacity),
            last_position_m: None,
            frozen_position_m: None,
            started: Started::default(),
            counters: FaultCounters::default(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &FaultConfig {
        &self.config
    }

    /// What the layer has done so far.
    pub fn counters(&self) -> &FaultCounters {
        &self.counters
    }

    /// When the next delayed or babbled frame is due, if any (wall time).
    /// The error frames and the start of the babbler are due at plant
    /// times, which the node's own timers and SYNCs reach.
    #[must_use = "the delayed frames are released by a call at that time"]
    pub fn poll_timeout(&self) -> Option<Duration> {
        let delayed = self.delayed.front().map(|(at, _)| *at);
        let babble = self.babbling.and_then(|b| b.next_due());
        match (delayed, babble) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// The next node reset due at plant time `sim_time_s`, if any; each is
    /// returned once. The shell calls it after [`FaultLayer::handle`] and
    /// has the node carry it out (`Node::power_reset`), whose frames then
    /// go through [`FaultLayer::handle`] too.
    pub fn node_reset_due(&mut self, sim_time_s: f64) -> Option<NodeReset> {
        let reset = *self.resets.get(self.reset_done)?;
        if sim_time_s < reset.at_s {
            return None;
        }
        self.reset_done += 1;
        self.counters.node_resets += 1;
        tracing::warn!(
            time_s = sim_time_s,
            node = ?reset.node,
            "fault: node reset (supply dip)"
        );
        Some(reset)
    }

    /// The next rig change due at plant time `sim_time_s`, if any; each is
    /// returned once. The shell has the node carry it out
    /// (`Node::change_rig`).
    pub fn rig_change_due(&mut self, sim_time_s: f64) -> Option<RigChange> {
        let change = *self.rig_changes.get(self.rig_changes_done)?;
        if sim_time_s < change.at_s {
            return None;
        }
        self.rig_changes_done += 1;
        self.counters.rig_changes += 1;
        tracing::warn!(
            time_s = sim_time_s,
            key = change.key.name(),
            value = change.value,
            "fault: the rig changes"
        );
        Some(change)
    }

    /// Whether any drop, delay, noise or corruption is configured.
    fn has_continuous(&self) -> bool {
        let c = &self.config;
        c.drop_fraction > 0.0
            || c.delay_s > 0.0
            || c.position_noise_std_m > 0.0
            || c.spool_noise_std_m > 0.0
            || c.pressure_noise_std_pa > 0.0
            || c.corrupt_fraction > 0.0
    }

    /// Passes the nodes' `frames` (sent at wall time `now`, plant time
    /// `sim_time_s`) through the faults, and appends what goes to the
    /// socket now to `out`: error frames due first, then due babbled and
    /// delayed frames, then the rest in order. Call it after every node
    /// call, even with no frames, and at [`FaultLayer::poll_timeout`].
    pub fn handle(
        &mut self,
        now: Duration,
        sim_time_s: f64,
        frames: impl IntoIterator<Item = Frame>,
        out: &mut Vec<WireFrame>,
    ) {
        self.start_faults(now, sim_time_s, out);
        self.babble(now, out);
        while let Some((at, frame)) = self.delayed.front().copied() {
            if at > now {
                break;
            }
            self.delayed.pop_front();
            out.push(WireFrame::Data(frame));
        }
        for frame in frames {
            self.one(now, frame, out);
        }
    }

    fn start_faults(&mut self, now: Duration, sim_time_s: f64, out: &mut Vec<WireFrame>) {
        let c = &self.config;
        if !self.started.continuous && self.has_continuous() && sim_time_s >= c.after_s {
            self.started.continuous = true;
            tracing::warn!(
                time_s = sim_time_s,
                drop_fraction = c.drop_fraction,
                delay_s = c.delay_s,
                position_noise_std_m = c.position_noise_std_m,
                spool_noise_std_m = c.spool_noise_std_m,
                pressure_noise_std_pa = c.pressure_noise_std_pa,
                corrupt_fraction = c.corrupt_fraction,
                seed = c.seed,
                "fault: feedback drop/delay/noise/corruption starts"
            );
        }
        if let Some(at) = c.freeze_position_after_s {
            if !self.started.freeze && sim_time_s >= at {
                self.started.freeze = true;
                self.frozen_position_m = self.last_position_m;
                tracing::warn!(
                    time_s = sim_time_s,
                    frozen_position_m = self.last_position_m,
                    "fault: position sensor frozen"
                );
            }
        }
        if let Some(at) = c.silent_after_s {
            if !self.started.silent && sim_time_s >= at {
                self.started.silent = true;
                tracing::warn!(
                    time_s = sim_time_s,
                    nodes = ?c.silent_nodes,
                    "fault: nodes fall silent"
                );
            }
        }
        if let Some(h) = c.heartbeat_silence {
            if !self.started.heartbeat_silent && sim_time_s >= h.at_s {
                self.started.heartbeat_silent = true;
                tracing::warn!(time_s = sim_time_s, node = ?h.node, "fault: heartbeats stop");
            }
        }
        if let (Some(b), None) = (c.babble, self.babbling) {
            if sim_time_s >= b.at_s {
                self.babbling = Some(start_babbling(&b, now, sim_time_s));
            }
        }
        while let Some(injection) = self.injections.get(self.injected) {
            if sim_time_s < injection.at_s {
                break;
            }
            self.injected += 1;
            let frame = injection.frame();
            self.counters.error_frames += 1;
            tracing::warn!(
                time_s = sim_time_s,
                kind = injection.kind.name(),
                id_word = format_args!("{:#010x}", frame.id_word()),
                data = ?frame.data,
                "fault: CAN error frame injected"
            );
            out.push(WireFrame::Error(frame));
        }
    }

    /// The babbled frames due by `now`.
    fn babble(&mut self, now: Duration, out: &mut Vec<WireFrame>) {
        let Some(b) = self.babbling.as_mut() else {
            return;
        };
        let id = self.config.babble.map_or(0, |c| c.id);
        while let Some(due) = b.next_due() {
            if due > now {
                break;
            }
            let n = b.sent;
            b.sent += 1;
            self.counters.babbled += 1;
            // The sequence number in the data, so that frames differ.
            // id ≤ 0x7FF (validated) and 8 bytes: the frame exists.
            if let Some(frame) = Frame::new(id, &n.to_le_bytes()) {
                out.push(WireFrame::Data(frame));
            }
            if b.sent == b.count {
                tracing::warn!(frames = b.count, "fault: the babbling node is quiet again");
            }
        }
    }

    fn silenced(&self, role: NodeRole) -> bool {
        self.started.silent
            && match self.config.silent_nodes {
                SilentNodes::All => true,
                SilentNodes::Valve => role == NodeRole::Valve,
                SilentNodes::Sensor => role == NodeRole::Sensor,
            }
    }

    /// A uniform draw in (0, 1].
    fn draw(&mut self) -> f64 {
        self.draws.next_unit()
    }

    fn heartbeat_silenced(&self, id: u16) -> bool {
        let Some(h) = self
            .config
            .heartbeat_silence
            .filter(|_| self.started.heartbeat_silent)
        else {
            return false;
        };
        let heartbeat = |node: u8| id == 0x700 + u16::from(node);
        match h.node {
            SilentNodes::All => heartbeat(self.nodes.valve()) || heartbeat(self.nodes.sensor()),
            SilentNodes::Valve => heartbeat(self.nodes.valve()),
            SilentNodes::Sensor => heartbeat(self.nodes.sensor()),
        }
    }

    fn one(&mut self, now: Duration, frame: Frame, out: &mut Vec<WireFrame>) {
        if self.heartbeat_silenced(frame.id()) {
            self.counters.heartbeats_silenced += 1;
            return;
        }
        let Some((message_layout, role)) = self.codec.lookup(frame.id()) else {
            out.push(WireFrame::Data(frame));
            return;
        };
        if self.silenced(role) {
            self.counters.silenced += 1;
            return;
        }
        let kind = message_layout.kind;
        let feedback = matches!(
            kind,
            MessageKind::ValveStatus
                | MessageKind::ActuatorPosition
                | MessageKind::ValvePressures
                | MessageKind::ValveFeedbackFd
        );
        if !feedback {
            out.push(WireFrame::Data(frame));
            return;
        }
        let continuous = self.started.continuous;
        // Draw for every feedback frame (active or not) so that the decision
        // for a frame does not depend on the other faults' settings.
        let drop_draw = self.draw();
        let corrupt_draw = self.draw();
        let c = &self.config;
        let (drop_fraction, corrupt_fraction, delay_s) =
            (c.drop_fraction, c.corrupt_fraction, c.delay_s);
        if continuous && drop_draw <= drop_fraction {
            self.counters.dropped += 1;
            return;
        }
        let mut frame = self.falsify(frame, continuous);
        if continuous && corrupt_draw <= corrupt_fraction {
            frame = self.corrupt(frame, kind);
            self.counters.corrupted += 1;
        }
        if continuous && delay_s > 0.0 {
            self.counters.delayed += 1;
            self.delayed
                .push_back((now + Duration::from_secs_f64(delay_s), frame));
        } else {
            out.push(WireFrame::Data(frame));
        }
    }

    /// The stuck position sensor and the extra noise: decoded, changed,
    /// encoded again.
    fn falsify(&mut self, frame: Frame, continuous: bool) -> Frame {
        let Ok(message) = self.codec.parse(frame.id(), frame.data()) else {
            return frame;
        };
        let c = &self.config;
        let (position_noise_std_m, spool_noise_std_m, pressure_noise_std_pa) = (
            c.position_noise_std_m,
            c.spool_noise_std_m,
            c.pressure_noise_std_pa,
        );
        let changed = match message {
            Message::ActuatorPosition(mut p) => {
                if self.started.freeze {
                    let frozen = *self.frozen_position_m.get_or_insert(p.position_m);
                    p.position_m = frozen;
                    self.counters.frozen += 1;
                } else {
                    self.last_position_m = Some(p.position_m);
                }
                if continuous && position_noise_std_m > 0.0 {
                    p.position_m += position_noise_std_m * self.noise.next_standard();
                    p.position_m = clamp(p.position_m, &layout::actuator_position::POSITION);
                    self.counters.noised += 1;
                }
                Message::ActuatorPosition(p)
            }
            Message::ValveStatus(mut s) if continuous && spool_noise_std_m > 0.0 => {
                s.spool_position_m += spool_noise_std_m * self.noise.next_standard();
                s.spool_position_m =
                    clamp(s.spool_position_m, &layout::valve_status::SPOOL_POSITION);
                self.counters.noised += 1;
                Message::ValveStatus(s)
            }
            Message::ValveFeedbackFd(mut f)
                if continuous && (spool_noise_std_m > 0.0 || pressure_noise_std_pa > 0.0) =>
            {
                use layout::valve_feedback_fd as fd;
                let s = &mut f.status;
                s.spool_position_m = clamp(
                    s.spool_position_m + spool_noise_std_m * self.noise.next_standard(),
                    &fd::SPOOL_POSITION,
                );
                let (p, sd) = (&mut f.pressures, pressure_noise_std_pa);
                p.supply_pressure_pa = clamp(
                    p.supply_pressure_pa + sd * self.noise.next_standard(),
                    &fd::SUPPLY_PRESSURE,
                );
                p.pressure_a_pa = clamp(
                    p.pressure_a_pa + sd * self.noise.next_standard(),
                    &fd::PRESSURE_A,
                );
                p.pressure_b_pa = clamp(
                    p.pressure_b_pa + sd * self.noise.next_standard(),
                    &fd::PRESSURE_B,
                );
                self.counters.noised += 1;
                Message::ValveFeedbackFd(f)
            }
            Message::ValvePressures(mut p) if continuous && pressure_noise_std_pa > 0.0 => {
                use layout::valve_pressures as vp;
                let sd = pressure_noise_std_pa;
                p.supply_pressure_pa = clamp(
                    p.supply_pressure_pa + sd * self.noise.next_standard(),
                    &vp::SUPPLY_PRESSURE,
                );
                p.pressure_a_pa = clamp(
                    p.pressure_a_pa + sd * self.noise.next_standard(),
                    &vp::PRESSURE_A,
                );
                p.pressure_b_pa = clamp(
                    p.pressure_b_pa + sd * self.noise.next_standard(),
                    &vp::PRESSURE_B,
                );
                self.counters.noised += 1;
                Message::ValvePressures(p)
            }
            _ => return frame,
        };
        self.codec.emit(&changed).unwrap_or(frame)
    }
}

/// The babbler's schedule from `now`, logged.
fn start_babbling(b: &Babble, now: Duration, sim_time_s: f64) -> Babbling {
    let count = b.frame_count();
    tracing::warn!(
        time_s = sim_time_s,
        id = format_args!("{:#05x}", b.id),
        bus_load = b.bus_load,
        bitrate_bps = b.bitrate_bps,
        frames = count,
        interval_us = b.interval_s() * 1e6,
        "fault: a node babbles"
    );
    Babbling {
        start: now,
        interval: Duration::from_secs_f64(b.interval_s()),
        sent: 0,
        count,
    }
}

fn clamp(value: f64, signal: &layout::SignalLayout) -> f64 {
    value.clamp(signal.min(), signal.max())
}
