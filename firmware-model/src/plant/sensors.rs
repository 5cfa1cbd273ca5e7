//! Sensor models and their deterministic noise source.
//!
//! Each reading is `quantize(true + offset + noise)`, where the noise is
//! white Gaussian from a xoshiro256** generator (Blackman & Vigna) seeded
//! through splitmix64 and shaped by the Box–Muller transform. The generator
//! is written here (a few lines, no dependency) so the stream is fixed by
//! this crate's version alone: the same seed and inputs give bit-identical
//! readings on every target.

use crate::plant::config::{Channel, SensorConfig};

/// xoshiro256**: a small, fast, statistically sound 64-bit generator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Xoshiro256StarStar {
    s: [u64; 4],
}

impl Xoshiro256StarStar {
    /// Seeds the 256-bit state from `seed` with splitmix64, as the
    /// generator's authors recommend (never all-zero).
    pub fn from_seed(seed: u64) -> Self {
        let mut z = seed;
        let mut next = || {
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            x ^ (x >> 31)
        };
        Xoshiro256StarStar {
            s: [next(), next(), next(), next()],
        }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// A uniform number in (0, 1] with 53 random bits.
    pub fn next_unit(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// Standard normal numbers by Box–Muller, two per pair of uniforms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussianNoise {
    rng: Xoshiro256StarStar,
    spare: Option<f64>,
}

impl GaussianNoise {
    /// A stream seeded with `seed`.
    pub fn from_seed(seed: u64) -> Self {
        GaussianNoise {
            rng: Xoshiro256StarStar::from_seed(seed),
            spare: None,
        }
    }

    /// The next N(0, 1) sample.
    pub fn next_standard(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let u1 = self.rng.next_unit();
        let u2 = self.rng.next_unit();
        let r = libm::sqrt(-2.0 * libm::log(u1));
        let theta = 2.0 * core::f64::consts::PI * u2;
        self.spare = Some(r * libm::sin(theta));
        r * libm::cos(theta)
    }
}

/// The five sensed quantities: what the sensors report, and (as the
/// argument of [`Sensors::sample`]) the true values they look at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurements {
    /// Spool position, m.
    pub spool_m: f64,
    /// Piston position, m.
    pub piston_position_m: f64,
    /// Supply pressure, Pa.
    pub supply_pressure_pa: f64,
    /// Chamber A pressure, Pa.
    pub pressure_a_pa: f64,
    /// Chamber B pressure, Pa.
    pub pressure_b_pa: f64,
}

/// All sensor channels with one shared noise stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensors {
    config: SensorConfig,
    noise: GaussianNoise,
}

/// `round(value / resolution) · resolution`, or `value` for resolution 0.
fn quantize(value: f64, resolution: f64) -> f64 {
    if resolution > 0.0 {
        libm::round(value / resolution) * resolution
    } else {
        value
    }
}

impl Sensors {
    /// The sensors of `config` (which must be valid,
    /// [`SensorConfig::validate`]), noise stream at its seed.
    pub fn new(config: &SensorConfig) -> Self {
        Sensors {
            config: *config,
            noise: GaussianNoise::from_seed(config.seed),
        }
    }

    /// One reading of `channel` looking at `value` (draws noise only when
    /// the channel has some).
    fn read(&mut self, channel: Channel, value: f64) -> f64 {
        let noise = if channel.noise_std > 0.0 {
            channel.noise_std * self.noise.next_standard()
        } else {
            0.0
        };
        quantize(value + channel.offset + noise, channel.resolution)
    }

    /// One reading of every channel (draws fresh noise).
    pub fn sample(&mut self, truth: &Measurements) -> Measurements {
        let c = self.config;
        Measurements {
            spool_m: self.read(c.spool.channel(), truth.spool_m),
            piston_position_m: self.read(c.piston.channel(), truth.piston_position_m),
            supply_pressure_pa: self.read(c.supply_pressure.channel(), truth.supply_pressure_pa),
            pressure_a_pa: self.read(c.pressure_a.channel(), truth.pressure_a_pa),
            pressure_b_pa: self.read(c.pressure_b.channel(), truth.pressure_b_pa),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xoshiro_matches_reference_stream() {
        // Reference: state {1, 2, 3, 4} gives 11520, 0, 1509978240,
        // 1215971899390074240 (the generator authors' C code).
        let mut rng = Xoshiro256StarStar { s: [1, 2, 3, 4] };
        assert_eq!(rng.next_u64(), 11520);
        assert_eq!(rng.next_u64(), 0);
        assert_eq!(rng.next_u64(), 1_509_978_240);
        assert_eq!(rng.next_u64(), 1_215_971_899_390_074_240);
    }

    #[test]
    fn gaussian_moments() {
        let mut g = GaussianNoise::from_seed(7);
        let n = 200_000;
        let (mut sum, mut sum2) = (0.0, 0.0);
        for _ in 0..n {
            let z = g.next_standard();
            sum += z;
            sum2 += z * z;
        }
        let mean = sum / n as f64;
        let var = sum2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.01, "{var}");
    }
}
