//! The `[faults]` section of the rig file: what hil-sim's fault layer
//! ([`crate::faults`]) injects between the simulated nodes and the bus.
//!
//! The section lives in the same rig file as the plant's sections, which
//! `firmware_model::rig_file::RigFile` reads (it accepts `[faults]` unread,
//! so `servod` takes the same file); hil-sim's `rig_load` reads this
//! section from the same text with [`FaultsSection`]. The command line can
//! override each key (`hil-sim --help`).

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

/// What the injected CAN error frame reports (the Linux SocketCAN error
/// classes of `linux/can/error.h`).
///
/// Spelt `error-passive` and `bus-off`, in the rig file as on the command
/// line (`--error-frame-kind`); `error_passive` and `bus_off` are accepted
/// in both.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ErrorFrameKind {
    /// Controller problem: receive and transmit error counters at the
    /// error-passive level (`CAN_ERR_CRTL` + `CAN_ERR_CNT`, counters 128).
    /// The default.
    #[default]
    #[serde(alias = "error_passive")]
    ErrorPassive,
    /// Bus off (`CAN_ERR_BUSOFF`).
    #[serde(alias = "bus_off")]
    BusOff,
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
/// error_frame_at_s = 1.0           # one CAN error frame
/// error_frame_kind = "bus-off"     # or "error-passive"
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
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
}

impl FaultConfig {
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

    /// Checks every field; errors name the key as `faults.<key>`.
    pub fn validate(&self) -> Result<(), KeyError> {
        KeyError::non_negative("faults.after_s", self.after_s)?;
        KeyError::fraction("faults.drop_fraction", self.drop_fraction)?;
        KeyError::non_negative("faults.delay_s", self.delay_s)?;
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
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Deserialize)]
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
            Err(KeyError::NotAFraction {
                key: "faults.drop_fraction",
                value: 1.5
            })
        );
        let faults = FaultConfig {
            silent_after_s: Some(-1.0),
            ..FaultConfig::NONE
        };
        assert!(matches!(
            faults.validate(),
            Err(KeyError::Negative {
                key: "faults.silent_after_s",
                ..
            })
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
