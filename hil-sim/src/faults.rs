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

use std::collections::VecDeque;
use std::time::Duration;

use crate::fault_config::{ErrorFrameKind, FaultConfig, SilentNodes};
use firmware_model::plant::{GaussianNoise, Xoshiro256StarStar};
use firmware_model::protocol::layout::{self, MessageKind};
use firmware_model::protocol::{
    Codec, Emcy, EmcyCode, ErrorRegister, Frame, Message, NodeIds, NodeRole,
};

/// `CAN_ERR_CRTL`: controller problems, details in data byte 1.
pub const CAN_ERR_CRTL: u32 = 0x0000_0004;
/// `CAN_ERR_BUSOFF`: bus off.
pub const CAN_ERR_BUSOFF: u32 = 0x0000_0040;
/// `CAN_ERR_CNT`: TX error counter in data byte 6, RX in byte 7.
pub const CAN_ERR_CNT: u32 = 0x0000_0200;
/// `CAN_ERR_CRTL_RX_PASSIVE` (data byte 1).
pub const CAN_ERR_CRTL_RX_PASSIVE: u8 = 0x10;
/// `CAN_ERR_CRTL_TX_PASSIVE` (data byte 1).
pub const CAN_ERR_CRTL_TX_PASSIVE: u8 = 0x20;

/// A SocketCAN error frame: the error class bits of the id word (without
/// `CAN_ERR_FLAG`) and the 8 data bytes of `linux/can/error.h`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ErrorFrame {
    /// Error class (`CAN_ERR_*` bits of the id).
    pub class_bits: u32,
    /// Details.
    pub data: [u8; 8],
}

impl ErrorFrame {
    /// The error frame reporting `kind`.
    pub fn of_kind(kind: ErrorFrameKind) -> Self {
        match kind {
            ErrorFrameKind::ErrorPassive => {
                let mut data = [0u8; 8];
                data[1] = CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE;
                data[6] = 128;
                data[7] = 128;
                ErrorFrame {
                    class_bits: CAN_ERR_CRTL | CAN_ERR_CNT,
                    data,
                }
            }
            ErrorFrameKind::BusOff => ErrorFrame {
                class_bits: CAN_ERR_BUSOFF,
                data: [0; 8],
            },
        }
    }

    /// The valve EMCY that stands in for this error frame where the
    /// interface refuses error frames: 0x8120 (error passive) or 0x8140
    /// (bus off, "recovered" since the node is still talking).
    pub fn fallback_emcy(&self) -> Message {
        let code = if self.class_bits & CAN_ERR_BUSOFF != 0 {
            EmcyCode::BUS_OFF_RECOVERED
        } else {
            EmcyCode::CAN_ERROR_PASSIVE
        };
        Message::Emcy(Emcy {
            node: NodeRole::Valve,
            error_code: code,
            error_register: ErrorRegister(ErrorRegister::GENERIC | ErrorRegister::COMMUNICATION),
            vendor_data: [0; 5],
        })
    }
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
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct Started {
    continuous: bool,
    freeze: bool,
    silent: bool,
    error_frame: bool,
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
            config,
            codec: Codec::new(nodes),
            draws: Xoshiro256StarStar::from_seed(config.seed),
            noise: GaussianNoise::from_seed(config.seed ^ 0x6E6F_6973_6500_0000),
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

    /// When the next delayed frame is due, if any.
    #[must_use = "the delayed frames are released by a call at that time"]
    pub fn poll_timeout(&self) -> Option<Duration> {
        self.delayed.front().map(|(at, _)| *at)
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
    /// socket now to `out`: due delayed frames first, then error frames,
    /// then the rest in order. Call it after every node call, even with no
    /// frames, and at [`FaultLayer::poll_timeout`].
    pub fn handle(
        &mut self,
        now: Duration,
        sim_time_s: f64,
        frames: impl IntoIterator<Item = Frame>,
        out: &mut Vec<WireFrame>,
    ) {
        self.start_faults(sim_time_s, out);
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

    fn start_faults(&mut self, sim_time_s: f64, out: &mut Vec<WireFrame>) {
        let c = self.config;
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
        if let Some(at) = c.error_frame_at_s {
            if !self.started.error_frame && sim_time_s >= at {
                self.started.error_frame = true;
                let frame = ErrorFrame::of_kind(c.error_frame_kind);
                self.counters.error_frames += 1;
                tracing::warn!(
                    time_s = sim_time_s,
                    kind = ?c.error_frame_kind,
                    class_bits = format_args!("{:#x}", frame.class_bits),
                    "fault: CAN error frame injected"
                );
                out.push(WireFrame::Error(frame));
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

    fn one(&mut self, now: Duration, frame: Frame, out: &mut Vec<WireFrame>) {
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
            MessageKind::ValveStatus | MessageKind::ActuatorPosition | MessageKind::ValvePressures
        );
        if !feedback {
            out.push(WireFrame::Data(frame));
            return;
        }
        let continuous = self.started.continuous;
        let c = self.config;
        // Draw for every feedback frame (active or not) so that the decision
        // for a frame does not depend on the other faults' settings.
        let drop_draw = self.draw();
        let corrupt_draw = self.draw();
        if continuous && drop_draw <= c.drop_fraction {
            self.counters.dropped += 1;
            return;
        }
        let mut frame = self.falsify(frame, continuous);
        if continuous && corrupt_draw <= c.corrupt_fraction {
            frame = self.corrupt(frame, kind);
            self.counters.corrupted += 1;
        }
        if continuous && c.delay_s > 0.0 {
            self.counters.delayed += 1;
            self.delayed
                .push_back((now + Duration::from_secs_f64(c.delay_s), frame));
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
        let c = self.config;
        let changed = match message {
            Message::ActuatorPosition(mut p) => {
                if self.started.freeze {
                    let frozen = *self.frozen_position_m.get_or_insert(p.position_m);
                    p.position_m = frozen;
                    self.counters.frozen += 1;
                } else {
                    self.last_position_m = Some(p.position_m);
                }
                if continuous && c.position_noise_std_m > 0.0 {
                    p.position_m += c.position_noise_std_m * self.noise.next_standard();
                    p.position_m = clamp(p.position_m, &layout::actuator_position::POSITION);
                    self.counters.noised += 1;
                }
                Message::ActuatorPosition(p)
            }
            Message::ValveStatus(mut s) if continuous && c.spool_noise_std_m > 0.0 => {
                s.spool_position_m += c.spool_noise_std_m * self.noise.next_standard();
                s.spool_position_m =
                    clamp(s.spool_position_m, &layout::valve_status::SPOOL_POSITION);
                self.counters.noised += 1;
                Message::ValveStatus(s)
            }
            Message::ValvePressures(mut p) if continuous && c.pressure_noise_std_pa > 0.0 => {
                use layout::valve_pressures as vp;
                let sd = c.pressure_noise_std_pa;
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

    /// A malformed stand-in for `frame`: one byte short or one too many,
    /// or (for the frames that have a value the codec rejects) a sync
    /// counter of 0, a reserved status bit or a position beyond ±10 m.
    fn corrupt(&mut self, frame: Frame, kind: MessageKind) -> Frame {
        let pick = self.draws.next_u64();
        let mut data = [0u8; 8];
        data[..frame.data().len()].copy_from_slice(frame.data());
        let len = frame.data().len();
        let wrong_length = |pick: u64| -> Frame {
            let new_len = if pick & 2 == 0 || len >= 8 {
                len.saturating_sub(1)
            } else {
                len + 1
            };
            // id ≤ 0x7FF and new_len ≤ 8, so the frame always exists.
            Frame::new(frame.id(), &data[..new_len]).unwrap_or(frame)
        };
        if pick & 1 == 0 || kind == MessageKind::ValvePressures {
            return wrong_length(pick);
        }
        match (kind, pick & 4 == 0) {
            (MessageKind::ValveStatus, true) => {
                layout::valve_status::SYNC_COUNTER.insert_raw(0, &mut data)
            }
            (MessageKind::ValveStatus, false) => {
                let word = layout::valve_status::STATUS_WORD.extract_raw(&data);
                layout::valve_status::STATUS_WORD.insert_raw(word | 0x8000, &mut data)
            }
            (MessageKind::ActuatorPosition, true) => {
                layout::actuator_position::SYNC_COUNTER.insert_raw(0, &mut data)
            }
            _ => layout::actuator_position::POSITION.insert_raw(i64::from(i32::MAX), &mut data),
        }
        Frame::new(frame.id(), &data[..len]).unwrap_or(frame)
    }
}

fn clamp(value: f64, signal: &layout::SignalLayout) -> f64 {
    value.clamp(signal.min(), signal.max())
}
