//! The `[faults]` section of the rig file: what hil-sim's fault layer
//! ([`crate::faults`]) injects between the simulated nodes and the bus.
//!
//! The section lives in the same rig file as the plant's sections, which
//! `firmware_model::rig_file::RigFile` reads (it accepts `[faults]` unread,
//! so `servod` takes the same file); hil-sim's `rig_load` reads this
//! section from the same text with [`FaultsSection`]. The command line can
//! override each key (`hil-sim --help`).

use firmware_model::protocol::bus_load::frame_bits;
use firmware_model::readable::Readable;
use firmware_model::rig_file::KeyError;

mod error_injection;
mod node_reset;
mod rig_change;

pub use error_injection::{ErrorFrameKind, ErrorInjection};
pub use node_reset::NodeReset;
pub use rig_change::{RigChange, RigKey};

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

impl SilentNodes {
    /// `NODE@S` as the command line writes a per-node fault
    /// (`sensor@2.5`): the node, and the text after `@` for the caller to
    /// read as a time; `example` is shown when the `@` is missing.
    pub fn split_at_time<'a>(
        text: &'a str,
        example: &str,
    ) -> Result<(SilentNodes, &'a str), String> {
        let (node, at) = text
            .split_once('@')
            .ok_or_else(|| format!("`{text}`: expected NODE@S, e.g. {example}"))?;
        let node = match node {
            "sensor" => SilentNodes::Sensor,
            "valve" => SilentNodes::Valve,
            "all" => SilentNodes::All,
            _ => {
                return Err(format!(
                    "`{text}`: the node `{node}` is none of sensor, valve, all"
                ))
            }
        };
        Ok((node, at))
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
    /// A rig change that leaves no valid rig.
    #[error("rig change `{key}` = {}: the changed rig is not valid: {why}", Readable(*value))]
    RigChange {
        /// The rig key.
        key: &'static str,
        /// The new value.
        value: f64,
        /// The rig's complaint.
        why: String,
    },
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
///
/// [[faults.node_resets]]           # a node resets (supply dip)
/// node = "valve"
/// at_s = 3.0
///
/// [[faults.rig_changes]]           # the rig itself changes
/// key = "load_mass_kg"             # or "supply_pressure_pa"
/// value = 40.0
/// at_s = 3.0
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
    /// Node resets, each at its time (a device whose supply dipped).
    pub node_resets: Vec<NodeReset>,
    /// Changes of the rig itself (load mass, supply pressure), each at its
    /// time.
    pub rig_changes: Vec<RigChange>,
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
        node_resets: Vec::new(),
        rig_changes: Vec::new(),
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
        for r in &self.node_resets {
            r.validate()?;
        }
        for c in &self.rig_changes {
            KeyError::non_negative("faults.rig_changes.at_s", c.at_s)?;
        }
        Ok(())
    }

    /// What only the rig can tell: every rig change leaves a valid rig.
    pub fn validate_for(&self, rig: &firmware_model::rig::Rig) -> Result<(), FaultConfigError> {
        for c in &self.rig_changes {
            c.validate(rig)?;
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
