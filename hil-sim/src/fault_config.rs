//! The `[faults]` section of the rig file: what hil-sim's fault layer
//! ([`crate::faults`]) injects between the simulated nodes and the bus.
//!
//! The section lives in the same rig file as the plant's sections, which
//! `firmware_model::rig_file::RigFile` reads (it accepts `[faults]` unread,
//! so `servod` takes the same file); hil-sim's `rig_load` reads this
//! section from the same text with [`FaultsSection`]. The command line can
//! override each key (`hil-sim --help`).

use firmware_model::bus_health::error_frame::{
    CAN_ERROR_PASSIVE_THRESHOLD, CAN_ERROR_WARNING_THRESHOLD,
};
use firmware_model::bus_health::{BusEvent, ErrorFrame};
use firmware_model::protocol::bus_load::frame_bits;
use firmware_model::readable::Readable;
use firmware_model::rig_file::KeyError;

/// Which simulated nodes fall silent at [`FaultConfig::silent_after_s`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SilentNodes {
    /// Only the position sensor (`actuator_position`, its heartbeat).
    Sensor,
    /// Only the valve (`valve_status`, `valve_pressures`, its heartbeat and
    /// EMCYs).
    Valve,
    /// Both nodes: as if the simulator (or its cable) died. The default.
    #[default]
    All,
}

/// A CAN error class, as the kernel's CAN device layer reports it in an
/// error frame (`linux/can/error.h`); the frame itself is
/// [`ErrorFrame::reporting`]'s, so hil-sim writes what a real controller's
/// driver would.
///
/// Spelt in kebab case (`bus-off`), in the rig file as on the command line;
/// the snake-case spelling (`bus_off`) is accepted in both.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ErrorFrameKind {
    /// An error counter at the warning level (`CAN_ERR_CRTL_{RX,TX}_WARNING`
    /// by the counter at 96 or more; default counters tx 96, rx 0).
    Warning,
    /// Error passive (`CAN_ERR_CRTL_{RX,TX}_PASSIVE` by the counter at 128
    /// or more; default counters tx 128, rx 0). The default.
    #[default]
    #[serde(alias = "error_passive")]
    ErrorPassive,
    /// Back to error active (`CAN_ERR_CRTL_ACTIVE`).
    #[serde(alias = "error_active")]
    ErrorActive,
    /// Bus off (`CAN_ERR_BUSOFF`; default counters tx 255, rx 0).
    #[serde(alias = "bus_off")]
    BusOff,
    /// The controller restarted, bus-on again (`CAN_ERR_RESTARTED`).
    Restarted,
    /// Nobody acknowledged (`CAN_ERR_ACK`, protocol error in the ACK slot).
    #[serde(alias = "no_ack")]
    NoAck,
    /// A protocol violation with its type and location
    /// ([`ErrorInjection::protocol_type`], [`ErrorInjection::location`]).
    Protocol,
    /// Lost arbitration at [`ErrorInjection::bit`] (`CAN_ERR_LOSTARB`).
    #[serde(alias = "lost_arbitration")]
    LostArbitration,
    /// The driver's transmit timed out (`CAN_ERR_TX_TIMEOUT`).
    #[serde(alias = "tx_timeout")]
    TxTimeout,
    /// The controller's receive buffer overflowed (`CAN_ERR_CRTL_RX_OVERFLOW`).
    #[serde(alias = "rx_overflow")]
    RxOverflow,
    /// The controller's transmit buffer overflowed (`CAN_ERR_CRTL_TX_OVERFLOW`).
    #[serde(alias = "tx_overflow")]
    TxOverflow,
}

impl ErrorFrameKind {
    /// Every class, in the order of the docs.
    pub const ALL: [ErrorFrameKind; 11] = [
        ErrorFrameKind::Warning,
        ErrorFrameKind::ErrorPassive,
        ErrorFrameKind::ErrorActive,
        ErrorFrameKind::BusOff,
        ErrorFrameKind::Restarted,
        ErrorFrameKind::NoAck,
        ErrorFrameKind::Protocol,
        ErrorFrameKind::LostArbitration,
        ErrorFrameKind::TxTimeout,
        ErrorFrameKind::RxOverflow,
        ErrorFrameKind::TxOverflow,
    ];

    /// The kebab-case name, as the rig file and the command line spell it.
    pub fn name(self) -> &'static str {
        match self {
            ErrorFrameKind::Warning => "warning",
            ErrorFrameKind::ErrorPassive => "error-passive",
            ErrorFrameKind::ErrorActive => "error-active",
            ErrorFrameKind::BusOff => "bus-off",
            ErrorFrameKind::Restarted => "restarted",
            ErrorFrameKind::NoAck => "no-ack",
            ErrorFrameKind::Protocol => "protocol",
            ErrorFrameKind::LostArbitration => "lost-arbitration",
            ErrorFrameKind::TxTimeout => "tx-timeout",
            ErrorFrameKind::RxOverflow => "rx-overflow",
            ErrorFrameKind::TxOverflow => "tx-overflow",
        }
    }

    /// The class named `text` (kebab or snake case).
    pub fn from_name(text: &str) -> Option<ErrorFrameKind> {
        let text = text.replace('_', "-");
        Self::ALL.into_iter().find(|k| k.name() == text)
    }

    /// The error counters (transmit, receive) a frame of this class reports
    /// when the injection gives none.
    pub fn default_counters(self) -> (u8, u8) {
        match self {
            ErrorFrameKind::Warning => (CAN_ERROR_WARNING_THRESHOLD, 0),
            ErrorFrameKind::ErrorPassive => (CAN_ERROR_PASSIVE_THRESHOLD, 0),
            ErrorFrameKind::BusOff => (u8::MAX, 0),
            _ => (0, 0),
        }
    }
}

/// One error frame to inject: `[[faults.error_frames]]` of the rig file,
/// `--error-frame KIND[:DETAIL]@S` on the command line.
///
/// ```toml
/// [[faults.error_frames]]
/// at_s = 1.0            # simulated time
/// kind = "protocol"     # see ErrorFrameKind
/// location = 0x0A       # protocol: CAN_ERR_PROT_LOC_* (data section)
/// protocol_type = 0x04  # protocol: CAN_ERR_PROT_* bits (bit stuffing)
/// tx_errors = 100       # counters reported (class defaults otherwise)
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorInjection {
    /// Simulated time of the frame, s.
    pub at_s: f64,
    /// The class reported.
    #[serde(default)]
    pub kind: ErrorFrameKind,
    /// Transmit error counter reported (data byte 6 where the class has
    /// the counters); default [`ErrorFrameKind::default_counters`]. For
    /// `warning` and `error-passive` the counter(s) at the level decide
    /// the direction (rx, tx), as in the kernel's `can_change_state`.
    #[serde(default)]
    pub tx_errors: Option<u8>,
    /// Receive error counter reported (data byte 7).
    #[serde(default)]
    pub rx_errors: Option<u8>,
    /// `protocol`: where in the frame (data byte 3, `CAN_ERR_PROT_LOC_*`).
    /// Default 0 (unspecified).
    #[serde(default)]
    pub location: u8,
    /// `protocol`: the error type bits (data byte 2, `CAN_ERR_PROT_*`).
    /// Default 0 (unspecified).
    #[serde(default)]
    pub protocol_type: u8,
    /// `lost-arbitration`: the bit where arbitration was lost (data byte
    /// 0). Default 0 (unspecified).
    #[serde(default)]
    pub bit: u8,
}

impl ErrorInjection {
    /// `kind` at `at_s` with the class's default details.
    pub fn new(at_s: f64, kind: ErrorFrameKind) -> Self {
        ErrorInjection {
            at_s,
            kind,
            tx_errors: None,
            rx_errors: None,
            location: 0,
            protocol_type: 0,
            bit: 0,
        }
    }

    /// The error counters reported (transmit, receive).
    pub fn counters(&self) -> (u8, u8) {
        let (tx, rx) = self.kind.default_counters();
        (self.tx_errors.unwrap_or(tx), self.rx_errors.unwrap_or(rx))
    }

    /// The event the frame reports.
    pub fn event(&self) -> BusEvent {
        let (tx, rx) = self.counters();
        match self.kind {
            ErrorFrameKind::Warning => BusEvent::Warning {
                rx: rx >= CAN_ERROR_WARNING_THRESHOLD,
                tx: tx >= CAN_ERROR_WARNING_THRESHOLD,
            },
            ErrorFrameKind::ErrorPassive => BusEvent::ErrorPassive {
                rx: rx >= CAN_ERROR_PASSIVE_THRESHOLD,
                tx: tx >= CAN_ERROR_PASSIVE_THRESHOLD,
            },
            ErrorFrameKind::ErrorActive => BusEvent::ErrorActive,
            ErrorFrameKind::BusOff => BusEvent::BusOff,
            ErrorFrameKind::Restarted => BusEvent::Restarted,
            ErrorFrameKind::NoAck => BusEvent::NoAck,
            ErrorFrameKind::Protocol => BusEvent::Protocol {
                kind: self.protocol_type,
                location: self.location,
            },
            ErrorFrameKind::LostArbitration => BusEvent::LostArbitration { bit: self.bit },
            ErrorFrameKind::TxTimeout => BusEvent::TxTimeout,
            ErrorFrameKind::RxOverflow => BusEvent::ControllerRxOverflow,
            ErrorFrameKind::TxOverflow => BusEvent::ControllerTxOverflow,
        }
    }

    /// The error frame, exactly as the kernel writes it
    /// ([`ErrorFrame::reporting`]).
    pub fn frame(&self) -> ErrorFrame {
        let (tx, rx) = self.counters();
        ErrorFrame::reporting(self.event(), tx, rx)
    }

    /// Checks the time and that a warning or error-passive frame has a
    /// counter at its level (else the kernel would not send it).
    pub fn validate(&self) -> Result<(), FaultConfigError> {
        KeyError::non_negative("faults.error_frames.at_s", self.at_s)?;
        let (tx, rx) = self.counters();
        let level = match self.kind {
            ErrorFrameKind::Warning => CAN_ERROR_WARNING_THRESHOLD,
            ErrorFrameKind::ErrorPassive => CAN_ERROR_PASSIVE_THRESHOLD,
            _ => return Ok(()),
        };
        if tx.max(rx) < level {
            return Err(FaultConfigError::CountersBelowLevel {
                kind: self.kind.name(),
                tx,
                rx,
                level,
            });
        }
        Ok(())
    }
}

impl std::str::FromStr for ErrorInjection {
    type Err = String;

    /// `KIND[:DETAIL]@S`: `bus-off@1.5`, `protocol:0x0a@2` (the location),
    /// `lost-arbitration:12@2` (the bit), `error-passive:200@1` (the
    /// transmit error counter; `warning` and `bus-off` alike).
    fn from_str(text: &str) -> Result<Self, String> {
        let names = || {
            ErrorFrameKind::ALL
                .iter()
                .map(|k| k.name())
                .collect::<Vec<_>>()
                .join(", ")
        };
        let (head, at) = text
            .rsplit_once('@')
            .ok_or_else(|| format!("`{text}`: expected KIND[:DETAIL]@S, e.g. bus-off@1.5"))?;
        let at_s: f64 = at
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite() && *t >= 0.0)
            .ok_or_else(|| format!("`{text}`: the time `{at}` is not a number of seconds >= 0"))?;
        let (name, detail) = match head.split_once(':') {
            Some((n, d)) => (n, Some(d)),
            None => (head, None),
        };
        let kind = ErrorFrameKind::from_name(name).ok_or_else(|| {
            format!(
                "`{text}`: unknown error class `{name}` (one of {})",
                names()
            )
        })?;
        let mut injection = ErrorInjection::new(at_s, kind);
        if let Some(d) = detail {
            let value = parse_byte(d).ok_or_else(|| {
                format!("`{text}`: the detail `{d}` is not a byte (0..=255, decimal or 0x hex)")
            })?;
            match kind {
                ErrorFrameKind::Protocol => injection.location = value,
                ErrorFrameKind::LostArbitration => injection.bit = value,
                ErrorFrameKind::Warning | ErrorFrameKind::ErrorPassive | ErrorFrameKind::BusOff => {
                    injection.tx_errors = Some(value)
                }
                _ => {
                    return Err(format!(
                        "`{text}`: {name} takes no detail (protocol: the location, \
                         lost-arbitration: the bit, warning/error-passive/bus-off: the transmit error counter)"
                    ))
                }
            }
        }
        injection.validate().map_err(|e| format!("`{text}`: {e}"))?;
        Ok(injection)
    }
}

fn parse_byte(text: &str) -> Option<u8> {
    match text.strip_prefix("0x").or_else(|| text.strip_prefix("0X")) {
        Some(hex) => u8::from_str_radix(hex, 16).ok(),
        None => text.parse().ok(),
    }
}

/// The heartbeat of one node falls silent: `[faults.heartbeat_silence]`.
/// Its other frames keep coming (a node whose heartbeat producer died, or
/// a consumer that misses them).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeartbeatSilence {
    /// Simulated time from which the heartbeats stop, s.
    pub at_s: f64,
    /// Whose: `sensor` or `valve` (`all`: both).
    pub node: SilentNodes,
}

/// A babbling node: a flood of high-priority data frames at a configured
/// bus load, bounded in count and time: `[faults.babble]`, `--babble`.
///
/// ```toml
/// [faults.babble]
/// at_s = 1.0            # simulated time it starts
/// duration_s = 0.5      # wall time it lasts
/// bus_load = 0.5        # fraction of the bus's bit time, (0, 1]
/// bitrate_bps = 1000000 # the bus's bit rate
/// id = 0x001            # 11-bit id (low: wins arbitration)
/// max_frames = 100000   # never more than this
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Babble {
    /// Simulated time it starts, s.
    pub at_s: f64,
    /// How long it lasts, wall time, s (at most [`Babble::MAX_DURATION_S`]).
    pub duration_s: f64,
    /// The bus load it makes: the fraction of the bus's bit time its
    /// frames take (worst-case stuffed length, interframe space
    /// included), (0, 1].
    pub bus_load: f64,
    /// The bus's bit rate, bit/s.
    pub bitrate_bps: u32,
    /// The 11-bit id of its frames; 8 data bytes each.
    pub id: u16,
    /// The most frames it sends (at most [`Babble::MAX_FRAMES`]).
    pub max_frames: u64,
}

impl Babble {
    /// The longest flood, s.
    pub const MAX_DURATION_S: f64 = 600.0;
    /// The most frames of one flood.
    pub const MAX_FRAMES: u64 = 10_000_000;
    /// Data bytes of each frame.
    pub const DATA_LEN: u8 = 8;

    /// The wire time of one of its frames, s (`frame_bits` of 8 bytes).
    pub fn frame_time_s(&self) -> f64 {
        f64::from(frame_bits(Self::DATA_LEN)) / f64::from(self.bitrate_bps)
    }

    /// The time from one frame's start to the next, s: the frame time
    /// divided by the load.
    pub fn interval_s(&self) -> f64 {
        self.frame_time_s() / self.bus_load
    }

    /// How many frames it sends: those that fit its duration, at most
    /// `max_frames`.
    pub fn frame_count(&self) -> u64 {
        let fit = (self.duration_s / self.interval_s()).floor() as u64;
        fit.min(self.max_frames)
    }

    fn validate(&self) -> Result<(), FaultConfigError> {
        KeyError::non_negative("faults.babble.at_s", self.at_s)?;
        KeyError::positive("faults.babble.duration_s", self.duration_s)?;
        KeyError::positive("faults.babble.bus_load", self.bus_load)?;
        KeyError::positive("faults.babble.bitrate_bps", f64::from(self.bitrate_bps))?;
        let range = |key, value: f64, min: f64, max: f64| {
            if (min..=max).contains(&value) {
                Ok(())
            } else {
                Err(FaultConfigError::OutOfRange {
                    key,
                    value,
                    min,
                    max,
                })
            }
        };
        range(
            "faults.babble.duration_s",
            self.duration_s,
            0.0,
            Self::MAX_DURATION_S,
        )?;
        range("faults.babble.bus_load", self.bus_load, 0.0, 1.0)?;
        range("faults.babble.id", f64::from(self.id), 0.0, 2047.0)?;
        range(
            "faults.babble.max_frames",
            self.max_frames as f64,
            1.0,
            Self::MAX_FRAMES as f64,
        )?;
        Ok(())
    }
}

impl Default for Babble {
    fn default() -> Self {
        Babble {
            at_s: 0.0,
            duration_s: 1.0,
            bus_load: 0.5,
            bitrate_bps: 1_000_000,
            id: 0x001,
            max_frames: 100_000,
        }
    }
}

/// Why a `[faults]` section (or the fault options) cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FaultConfigError {
    /// A number out of its kind's range (negative, not a fraction …).
    #[error(transparent)]
    Key(#[from] KeyError),
    /// A number outside its own range.
    #[error("rig file key `{key}` must be in [{min}, {max}], got {}", Readable(*value))]
    OutOfRange {
        /// The key, `faults.…`.
        key: &'static str,
        /// As given.
        value: f64,
        /// Smallest allowed.
        min: f64,
        /// Largest allowed.
        max: f64,
    },
    /// A warning or error-passive frame whose counters are below its level.
    #[error(
        "a `{kind}` error frame needs an error counter at {level} or more \
         (tx_errors {tx}, rx_errors {rx}): the kernel reports it only then"
    )]
    CountersBelowLevel {
        /// The class.
        kind: &'static str,
        /// Transmit counter.
        tx: u8,
        /// Receive counter.
        rx: u8,
        /// The level (96 or 128).
        level: u8,
    },
}

/// The `[faults]` section: faults injected between the simulated nodes and
/// the bus (`hil-sim`'s fault layer). Every key is optional; the defaults
/// inject nothing.
///
/// Times are simulated seconds since the simulator started (equal to wall
/// time with `hil-sim --clock wall`; SYNC count × SYNC period with `--clock
/// sync`), except [`FaultConfig::delay_s`], which is the wall time a frame
/// is held back. "Feedback frames" are the SYNC answers `valve_status`,
/// `actuator_position` and `valve_pressures`.
///
/// ```toml
/// [faults]
/// seed = 1961                      # drop, corruption and noise draws
/// after_s = 0.0                    # start of drop, delay, noise, corruption
/// drop_fraction = 0.0              # of feedback frames, 0..=1
/// delay_s = 0.0                    # feedback frames held back this long
/// position_noise_std_m = 0.0       # extra noise on actuator_position
/// spool_noise_std_m = 0.0          # extra noise on valve_status.spool_position
/// pressure_noise_std_pa = 0.0      # extra noise on valve_pressures
/// corrupt_fraction = 0.0           # feedback frames replaced by malformed ones
/// freeze_position_after_s = 2.0    # position sensor stuck from then on
/// silent_after_s = 5.0             # nodes stop sending anything
/// silent_nodes = "sensor"          # "sensor", "valve" or "all"
/// error_frame_at_s = 1.0           # one CAN error frame (shorthand of
/// error_frame_kind = "bus-off"     #   one [[faults.error_frames]] entry)
///
/// [[faults.error_frames]]          # any number, each at its time
/// at_s = 2.0
/// kind = "restarted"
///
/// [faults.heartbeat_silence]       # one node's heartbeats stop
/// at_s = 3.0
/// node = "sensor"
///
/// [faults.babble]                  # a flood of high-priority frames
/// at_s = 4.0
/// bus_load = 0.5
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultConfig {
    /// Seed of the fault layer's random draws (drop, corruption, noise);
    /// the same seed and traffic give the same faults. Default 1961.
    pub seed: u64,
    /// When the continuous faults (drop, delay, noise, corruption) start,
    /// simulated s. Default 0 (from the start).
    pub after_s: f64,
    /// Fraction of feedback frames dropped, 0..=1, drawn independently per
    /// frame. Default 0.
    pub drop_fraction: f64,
    /// Wall time each feedback frame is held back before it is sent, s.
    /// Default 0.
    pub delay_s: f64,
    /// Standard deviation of Gaussian noise added to the reported actuator
    /// position (on top of the `[sensors]` noise), m. Default 0.
    pub position_noise_std_m: f64,
    /// Standard deviation of Gaussian noise added to the reported spool
    /// position, m. Default 0.
    pub spool_noise_std_m: f64,
    /// Standard deviation of Gaussian noise added to each reported
    /// pressure, Pa. Default 0.
    pub pressure_noise_std_pa: f64,
    /// Fraction of feedback frames replaced by a malformed one (wrong
    /// length, or a value the codec rejects), 0..=1. Default 0.
    pub corrupt_fraction: f64,
    /// From this simulated time on the position sensor reports the
    /// position it read last before it (a stuck sensor; the frames still
    /// come, with fresh counters). Default: never.
    pub freeze_position_after_s: Option<f64>,
    /// From this simulated time on the [`FaultConfig::silent_nodes`] send
    /// nothing at all, heartbeats included. Default: never.
    pub silent_after_s: Option<f64>,
    /// Which nodes fall silent. Default [`SilentNodes::All`].
    pub silent_nodes: SilentNodes,
    /// Simulated time at which one CAN error frame is sent. Default: never.
    pub error_frame_at_s: Option<f64>,
    /// What the error frame reports. Default [`ErrorFrameKind::ErrorPassive`].
    pub error_frame_kind: ErrorFrameKind,
    /// Error frames, each at its time (with `error_frame_at_s`, one more).
    pub error_frames: Vec<ErrorInjection>,
    /// One node's heartbeats stop. Default: never.
    pub heartbeat_silence: Option<HeartbeatSilence>,
    /// A babbling node. Default: none.
    pub babble: Option<Babble>,
}

impl FaultConfig {
    /// The longest feedback delay, s (one hour, as `--delay-ms` allows):
    /// a frame held back longer is a lost frame, and a larger figure would
    /// overflow the simulator's clock.
    pub const MAX_DELAY_S: f64 = 3600.0;

    /// No faults.
    pub const NONE: FaultConfig = FaultConfig {
        seed: 1961,
        after_s: 0.0,
        drop_fraction: 0.0,
        delay_s: 0.0,
        position_noise_std_m: 0.0,
        spool_noise_std_m: 0.0,
        pressure_noise_std_pa: 0.0,
        corrupt_fraction: 0.0,
        freeze_position_after_s: None,
        silent_after_s: None,
        silent_nodes: SilentNodes::All,
        error_frame_at_s: None,
        error_frame_kind: ErrorFrameKind::ErrorPassive,
        error_frames: Vec::new(),
        heartbeat_silence: None,
        babble: None,
    };

    /// Whether any fault is configured.
    pub fn any(&self) -> bool {
        let none = FaultConfig {
            seed: self.seed,
            silent_nodes: self.silent_nodes,
            error_frame_kind: self.error_frame_kind,
            after_s: self.after_s,
            ..FaultConfig::NONE
        };
        *self != none
    }

    /// Every error frame to inject (`error_frame_at_s` and
    /// `error_frames`), in order of time.
    pub fn injections(&self) -> Vec<ErrorInjection> {
        let mut all: Vec<ErrorInjection> = self
            .error_frame_at_s
            .map(|at| ErrorInjection::new(at, self.error_frame_kind))
            .into_iter()
            .chain(self.error_frames.iter().copied())
            .collect();
        all.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        all
    }

    /// Checks every field; errors name the key as `faults.<key>`.
    pub fn validate(&self) -> Result<(), FaultConfigError> {
        KeyError::non_negative("faults.after_s", self.after_s)?;
        KeyError::fraction("faults.drop_fraction", self.drop_fraction)?;
        KeyError::non_negative("faults.delay_s", self.delay_s)?;
        if self.delay_s > Self::MAX_DELAY_S {
            return Err(FaultConfigError::OutOfRange {
                key: "faults.delay_s",
                value: self.delay_s,
                min: 0.0,
                max: Self::MAX_DELAY_S,
            });
        }
        KeyError::non_negative("faults.position_noise_std_m", self.position_noise_std_m)?;
        KeyError::non_negative("faults.spool_noise_std_m", self.spool_noise_std_m)?;
        KeyError::non_negative("faults.pressure_noise_std_pa", self.pressure_noise_std_pa)?;
        KeyError::fraction("faults.corrupt_fraction", self.corrupt_fraction)?;
        for (key, value) in [
            (
                "faults.freeze_position_after_s",
                self.freeze_position_after_s,
            ),
            ("faults.silent_after_s", self.silent_after_s),
            ("faults.error_frame_at_s", self.error_frame_at_s),
        ] {
            if let Some(value) = value {
                KeyError::non_negative(key, value)?;
            }
        }
        for e in &self.error_frames {
            e.validate()?;
        }
        if let Some(h) = &self.heartbeat_silence {
            KeyError::non_negative("faults.heartbeat_silence.at_s", h.at_s)?;
        }
        if let Some(b) = &self.babble {
            b.validate()?;
        }
        Ok(())
    }
}

impl Default for FaultConfig {
    fn default() -> Self {
        FaultConfig::NONE
    }
}

/// The part of the rig-file document that hil-sim reads beside
/// `RigFile`: the `[faults]` table (optional, default
/// [`FaultConfig::NONE`]). The other sections are `RigFile`'s, which
/// checks them, so they are passed over here.
#[derive(Debug, Clone, PartialEq, Default, serde::Deserialize)]
pub struct FaultsSection {
    /// `[faults]`.
    #[serde(default)]
    pub faults: FaultConfig,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_the_key() {
        let faults = FaultConfig {
            drop_fraction: 1.5,
            ..FaultConfig::NONE
        };
        assert_eq!(
            faults.validate(),
            Err(FaultConfigError::Key(KeyError::NotAFraction {
                key: "faults.drop_fraction",
                value: 1.5
            }))
        );
        let faults = FaultConfig {
            silent_after_s: Some(-1.0),
            ..FaultConfig::NONE
        };
        assert!(matches!(
            faults.validate(),
            Err(FaultConfigError::Key(KeyError::Negative {
                key: "faults.silent_after_s",
                ..
            }))
        ));
        FaultConfig::NONE.validate().unwrap();
    }

    #[test]
    fn no_faults_by_default() {
        assert!(!FaultConfig::NONE.any());
        let mut faults = FaultConfig::NONE;
        faults.seed = 7;
        faults.after_s = 3.0;
        assert!(!faults.any(), "seed and start time alone inject nothing");
        faults.error_frame_at_s = Some(1.0);
        assert!(faults.any());
    }
}
