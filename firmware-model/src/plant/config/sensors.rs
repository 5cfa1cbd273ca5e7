//! The `[sensors]` section: resolution, noise and offset of each channel.

use super::{finite, non_negative, PlantConfigError};

/// The rig-file keys of a channel's resolution, noise and offset, e.g.
/// `sensors.spool.resolution_m`.
macro_rules! channel_keys {
    ($channel:literal, $unit:literal) => {
        [
            concat!("sensors.", $channel, ".resolution_", $unit),
            concat!("sensors.", $channel, ".noise_std_", $unit),
            concat!("sensors.", $channel, ".offset_", $unit),
        ]
    };
}

/// What a position and a pressure channel have in common, in the
/// channel's SI unit (m or Pa): `reading = quantize(true + offset +
/// noise)`. Validation and [`crate::plant::Sensors`] work on this.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Channel {
    /// Quantization step; 0 disables quantization.
    pub(crate) resolution: f64,
    /// Standard deviation of the additive white Gaussian noise.
    pub(crate) noise_std: f64,
    /// Constant offset added to the true value.
    pub(crate) offset: f64,
}

/// One position sensor: `reading = quantize(true + offset + noise)`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct PositionSensorConfig {
    /// Quantization step, m; the reading is rounded to the nearest multiple.
    /// 0 disables quantization. Default 0 (set per channel on
    /// [`SensorConfig::DEFAULT`]).
    pub resolution_m: f64,
    /// Standard deviation of the additive white Gaussian noise, m.
    /// Default 0.
    pub noise_std_m: f64,
    /// Constant offset added to the true value, m. Default 0.
    pub offset_m: f64,
}

impl PositionSensorConfig {
    /// A perfect sensor: no quantization, noise or offset.
    pub const IDEAL: PositionSensorConfig = PositionSensorConfig {
        resolution_m: 0.0,
        noise_std_m: 0.0,
        offset_m: 0.0,
    };

    /// The channel in metres.
    pub(crate) fn channel(&self) -> Channel {
        Channel {
            resolution: self.resolution_m,
            noise_std: self.noise_std_m,
            offset: self.offset_m,
        }
    }
}

impl Default for PositionSensorConfig {
    fn default() -> Self {
        PositionSensorConfig::IDEAL
    }
}

/// One pressure sensor: `reading = quantize(true + offset + noise)`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct PressureSensorConfig {
    /// Quantization step, Pa; 0 disables quantization. Default 0 (set per
    /// channel on [`SensorConfig::DEFAULT`]).
    pub resolution_pa: f64,
    /// Standard deviation of the additive white Gaussian noise, Pa.
    /// Default 0.
    pub noise_std_pa: f64,
    /// Constant offset added to the true value, Pa. Default 0.
    pub offset_pa: f64,
}

impl PressureSensorConfig {
    /// A perfect sensor: no quantization, noise or offset.
    pub const IDEAL: PressureSensorConfig = PressureSensorConfig {
        resolution_pa: 0.0,
        noise_std_pa: 0.0,
        offset_pa: 0.0,
    };

    /// The default transducer: 1 kPa steps (a 14-bit reading of a 16 MPa
    /// range) and 2 kPa rms noise (≈ 0.01 % FS), no offset.
    pub const TRANSDUCER: PressureSensorConfig = PressureSensorConfig {
        resolution_pa: 1.0e3,
        noise_std_pa: 2.0e3,
        offset_pa: 0.0,
    };

    /// The channel in pascals.
    pub(crate) fn channel(&self) -> Channel {
        Channel {
            resolution: self.resolution_pa,
            noise_std: self.noise_std_pa,
            offset: self.offset_pa,
        }
    }
}

impl Default for PressureSensorConfig {
    fn default() -> Self {
        PressureSensorConfig::IDEAL
    }
}

/// The `[sensors]` section: what the plant reports as measurements.
///
/// An omitted channel table gets the channel's default below; an omitted
/// key inside a channel table is 0 (see [`PositionSensorConfig`],
/// [`PressureSensorConfig`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct SensorConfig {
    /// Seed of the noise generator (xoshiro256** seeded through splitmix64);
    /// the same seed and inputs give the same readings. Default 1961.
    pub seed: u64,
    /// Spool position (the strain-gauge beam of Sec. 6; today an LVDT).
    /// Default 0.1 µm resolution, 0.1 µm rms noise, no offset.
    pub spool: PositionSensorConfig,
    /// Piston position. Default 1 µm resolution (a magnetostrictive or
    /// glass-scale transducer), 0.5 µm rms noise, no offset.
    pub piston: PositionSensorConfig,
    /// Supply pressure. Default [`PressureSensorConfig::TRANSDUCER`].
    pub supply_pressure: PressureSensorConfig,
    /// Chamber A pressure. Default [`PressureSensorConfig::TRANSDUCER`].
    pub pressure_a: PressureSensorConfig,
    /// Chamber B pressure. Default [`PressureSensorConfig::TRANSDUCER`].
    pub pressure_b: PressureSensorConfig,
}

impl SensorConfig {
    /// The defaults documented on each field.
    pub const DEFAULT: SensorConfig = SensorConfig {
        seed: 1961,
        spool: PositionSensorConfig {
            resolution_m: 1.0e-7,
            noise_std_m: 1.0e-7,
            offset_m: 0.0,
        },
        piston: PositionSensorConfig {
            resolution_m: 1.0e-6,
            noise_std_m: 0.5e-6,
            offset_m: 0.0,
        },
        supply_pressure: PressureSensorConfig::TRANSDUCER,
        pressure_a: PressureSensorConfig::TRANSDUCER,
        pressure_b: PressureSensorConfig::TRANSDUCER,
    };

    /// Perfect sensors (readings equal the true state), seed 1961.
    pub const IDEAL: SensorConfig = SensorConfig {
        seed: 1961,
        spool: PositionSensorConfig::IDEAL,
        piston: PositionSensorConfig::IDEAL,
        supply_pressure: PressureSensorConfig::IDEAL,
        pressure_a: PressureSensorConfig::IDEAL,
        pressure_b: PressureSensorConfig::IDEAL,
    };

    /// Checks every channel; errors name the key as
    /// `sensors.<channel>.<key>`.
    pub fn validate(&self) -> Result<(), PlantConfigError> {
        let channels = [
            (self.spool.channel(), channel_keys!("spool", "m")),
            (self.piston.channel(), channel_keys!("piston", "m")),
            (
                self.supply_pressure.channel(),
                channel_keys!("supply_pressure", "pa"),
            ),
            (self.pressure_a.channel(), channel_keys!("pressure_a", "pa")),
            (self.pressure_b.channel(), channel_keys!("pressure_b", "pa")),
        ];
        for (channel, [resolution, noise, offset]) in channels {
            non_negative(resolution, channel.resolution)?;
            non_negative(noise, channel.noise_std)?;
            finite(offset, channel.offset)?;
        }
        Ok(())
    }
}

impl Default for SensorConfig {
    fn default() -> Self {
        SensorConfig::DEFAULT
    }
}
