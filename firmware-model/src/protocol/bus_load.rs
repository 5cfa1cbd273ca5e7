//! Worst-case bus load of the control cycle.
//!
//! Each control cycle puts `sync`, `valve_command`, `valve_status`,
//! `actuator_position` and `valve_pressures` on the bus; `controller_status`
//! goes out every [`BusLoadParams::controller_status_every`] cycles. Wire
//! time per frame is that of classic CAN with an 11-bit id and worst-case bit
//! stuffing, interframe space included ([`frame_bits`]).
//!
//! The figure that matters for a fixed-rate loop is the *worst cycle*: the
//! one in which `controller_status` is sent too. Its bits, divided by the
//! bits the bus can carry in one cycle period, are [`BusLoad::load_fraction`];
//! [`BusLoad::max_loop_hz`] is the highest whole-Hz loop rate at which that
//! stays at or below the load limit (floored, never rounded up: it is the
//! rate the configuration check accepts) (70 % by default, leaving room for EMCY,
//! heartbeats, `position_setpoint` and retransmissions, which are not
//! counted). The mean over cycles is reported as well.

use super::layout::{self, MessageLayout};
use crate::readable::Readable;
use thiserror::Error;

/// Bits on the wire for a classic CAN data frame with an 11-bit id and
/// `data_len` bytes, with worst-case bit stuffing and the 3-bit interframe
/// space: 47 + 8n + ⌊(34 + 8n − 1)/4⌋ (55 for 0 bytes, 135 for 8). Lengths
/// above 8 count as 8.
pub const fn frame_bits(data_len: u8) -> u32 {
    let n = if data_len > 8 { 8 } else { data_len as u32 };
    47 + 8 * n + (34 + 8 * n - 1) / 4
}

/// The inputs of [`bus_load`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BusLoadParams {
    /// Control-loop rate, Hz (one SYNC per cycle).
    pub loop_hz: f64,
    /// CAN bit rate, bit/s.
    pub bitrate_bps: f64,
    /// `controller_status` goes out once every this many cycles; 0 means
    /// never.
    pub controller_status_every: u32,
    /// The highest acceptable load fraction, in (0, 1].
    pub load_limit: f64,
}

impl BusLoadParams {
    /// Default `controller_status` divider: every 10th cycle (10 ms at
    /// 1 kHz, the DBC's cycle time).
    pub const DEFAULT_CONTROLLER_STATUS_EVERY: u32 = 10;
    /// Default load limit, 70 %.
    pub const DEFAULT_LOAD_LIMIT: f64 = 0.70;

    /// `loop_hz` and `bitrate_bps` with the default divider and limit.
    pub const fn new(loop_hz: f64, bitrate_bps: f64) -> Self {
        BusLoadParams {
            loop_hz,
            bitrate_bps,
            controller_status_every: Self::DEFAULT_CONTROLLER_STATUS_EVERY,
            load_limit: Self::DEFAULT_LOAD_LIMIT,
        }
    }
}

impl Default for BusLoadParams {
    /// 1 kHz at 1 Mbit/s.
    fn default() -> Self {
        BusLoadParams::new(1000.0, 1_000_000.0)
    }
}

/// Wire time of one message of the cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameLoad {
    /// DBC message name.
    pub name: &'static str,
    /// Data bytes.
    pub data_len: u8,
    /// Worst-case bits on the wire, [`frame_bits`].
    pub bits: u32,
    /// Frames per cycle on average (1 for the SYNC-driven frames,
    /// 1/divider for `controller_status`).
    pub per_cycle: f64,
    /// Whether the worst cycle contains this frame.
    pub in_worst_cycle: bool,
}

/// The result of [`bus_load`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BusLoad {
    /// The parameters used.
    pub params: BusLoadParams,
    /// Per-frame wire time: sync, valve_command, valve_status,
    /// actuator_position, valve_pressures, controller_status.
    pub frames: [FrameLoad; 6],
    /// Total bits of the worst cycle (every frame that can share one
    /// cycle).
    pub bits_per_cycle: u32,
    /// Bits per cycle averaged over cycles.
    pub mean_bits_per_cycle: f64,
    /// Bits the bus carries in one cycle period, `bitrate / loop_hz`.
    pub cycle_capacity_bits: f64,
    /// Worst-cycle load: `bits_per_cycle / cycle_capacity_bits`.
    pub load_fraction: f64,
    /// Mean load over cycles.
    pub mean_load_fraction: f64,
    /// Highest whole-Hz loop rate whose worst-cycle load stays at or below
    /// `params.load_limit`, Hz: ⌊limit · bitrate / bits_per_cycle⌋, decided
    /// by the same comparison as `within_limit` (0 when not even 1 Hz
    /// fits).
    pub max_loop_hz: f64,
    /// `load_fraction <= params.load_limit`.
    pub within_limit: bool,
}

/// Why [`bus_load`] refused its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum BusLoadError {
    /// `loop_hz` is not a finite number > 0.
    #[error("loop rate must be a finite number > 0 Hz, got {}", Readable(*.0))]
    LoopHz(f64),
    /// `bitrate_bps` is not a finite number > 0.
    #[error("bit rate must be a finite number > 0 bit/s, got {}", Readable(*.0))]
    Bitrate(f64),
    /// `load_limit` is not in (0, 1].
    #[error("load limit must be in (0, 1], got {}", Readable(*.0))]
    LoadLimit(f64),
}

fn frame(m: &MessageLayout, per_cycle: f64) -> FrameLoad {
    FrameLoad {
        name: m.name,
        data_len: m.len,
        bits: frame_bits(m.len),
        per_cycle,
        in_worst_cycle: per_cycle > 0.0,
    }
}

/// The bus load of one control cycle's frames under `params`.
pub fn bus_load(params: &BusLoadParams) -> Result<BusLoad, BusLoadError> {
    let p = *params;
    if !(p.loop_hz.is_finite() && p.loop_hz > 0.0) {
        return Err(BusLoadError::LoopHz(p.loop_hz));
    }
    if !(p.bitrate_bps.is_finite() && p.bitrate_bps > 0.0) {
        return Err(BusLoadError::Bitrate(p.bitrate_bps));
    }
    if !(p.load_limit > 0.0 && p.load_limit <= 1.0) {
        return Err(BusLoadError::LoadLimit(p.load_limit));
    }
    let status_rate = if p.controller_status_every == 0 {
        0.0
    } else {
        1.0 / f64::from(p.controller_status_every)
    };
    let frames = [
        frame(&layout::sync::MESSAGE, 1.0),
        frame(&layout::valve_command::MESSAGE, 1.0),
        frame(&layout::valve_status::MESSAGE, 1.0),
        frame(&layout::actuator_position::MESSAGE, 1.0),
        frame(&layout::valve_pressures::MESSAGE, 1.0),
        frame(&layout::controller_status::MESSAGE, status_rate),
    ];
    let bits_per_cycle: u32 = frames
        .iter()
        .filter(|f| f.in_worst_cycle)
        .map(|f| f.bits)
        .sum();
    let mean_bits_per_cycle: f64 = frames.iter().map(|f| f64::from(f.bits) * f.per_cycle).sum();
    let cycle_capacity_bits = p.bitrate_bps / p.loop_hz;
    let load_fraction = worst_load(bits_per_cycle, p.bitrate_bps, p.loop_hz);
    Ok(BusLoad {
        params: p,
        frames,
        bits_per_cycle,
        mean_bits_per_cycle,
        cycle_capacity_bits,
        load_fraction,
        mean_load_fraction: mean_bits_per_cycle / cycle_capacity_bits,
        max_loop_hz: max_whole_loop_hz(bits_per_cycle, &p),
        within_limit: load_fraction <= p.load_limit,
    })
}

/// The worst-cycle load at `loop_hz`: bits of the cycle over the bits the
/// bus carries in one period.
fn worst_load(bits_per_cycle: u32, bitrate_bps: f64, loop_hz: f64) -> f64 {
    f64::from(bits_per_cycle) / (bitrate_bps / loop_hz)
}

/// ⌊limit · bitrate / bits⌋, moved by one where rounding of the quotient
/// would disagree with [`worst_load`]'s comparison against the limit.
fn max_whole_loop_hz(bits_per_cycle: u32, p: &BusLoadParams) -> f64 {
    let fits = |hz: f64| worst_load(bits_per_cycle, p.bitrate_bps, hz) <= p.load_limit;
    let mut hz = libm::floor(p.load_limit * p.bitrate_bps / f64::from(bits_per_cycle));
    if fits(hz + 1.0) {
        hz += 1.0;
    } else if hz >= 1.0 && !fits(hz) {
        hz -= 1.0;
    }
    hz
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_bits_formula() {
        assert_eq!(frame_bits(0), 55);
        assert_eq!(frame_bits(1), 65);
        assert_eq!(frame_bits(4), 95);
        assert_eq!(frame_bits(5), 105);
        assert_eq!(frame_bits(6), 115);
        assert_eq!(frame_bits(7), 125);
        assert_eq!(frame_bits(8), 135);
        assert_eq!(frame_bits(200), 135);
    }

    #[test]
    fn one_khz_one_mbit() {
        let b = bus_load(&BusLoadParams::new(1000.0, 1_000_000.0)).expect("valid");
        let bits: [u32; 6] = [65, 125, 125, 105, 115, 135];
        for (f, want) in b.frames.iter().zip(bits) {
            assert_eq!(f.bits, want, "{}", f.name);
        }
        assert_eq!(b.bits_per_cycle, 670);
        assert!((b.mean_bits_per_cycle - 548.5).abs() < 1e-9);
        assert!((b.load_fraction - 0.670).abs() < 1e-12);
        assert!((b.mean_load_fraction - 0.5485).abs() < 1e-12);
        // 700 000 / 670 = 1044.78: 1044 Hz fits, 1045 Hz does not.
        assert_eq!(b.max_loop_hz, 1044.0);
        assert!(b.within_limit);
    }

    #[test]
    fn one_khz_500k_is_over_budget() {
        let b = bus_load(&BusLoadParams::new(1000.0, 500_000.0)).expect("valid");
        assert!((b.load_fraction - 1.34).abs() < 1e-12);
        assert!(!b.within_limit);
        // 350 000 / 670 = 522.39.
        assert_eq!(b.max_loop_hz, 522.0);
    }

    #[test]
    fn the_highest_rate_is_floored_and_is_the_one_the_check_accepts() {
        for (bitrate, limit) in [
            (1_000_000.0, 0.7),
            (125_000.5, 0.7),
            (500_000.0, 0.7),
            // 670 bits at 670 kbit/s and a full bus: exactly 1000 Hz.
            (670_000.0, 1.0),
            (250_000.0, 0.335),
            (100.0, 0.7),
        ] {
            let p = BusLoadParams {
                load_limit: limit,
                ..BusLoadParams::new(1000.0, bitrate)
            };
            let top = bus_load(&p).expect("valid").max_loop_hz;
            assert_eq!(top, libm::floor(top), "{bitrate}");
            let at = |hz: f64| bus_load(&BusLoadParams { loop_hz: hz, ..p });
            if top >= 1.0 {
                assert!(at(top).expect("valid").within_limit, "{bitrate}: {top}");
            }
            assert!(
                !at(top + 1.0).expect("valid").within_limit,
                "{bitrate}: {top}"
            );
        }
        let p = BusLoadParams::new(1000.0, 125_000.5);
        assert_eq!(bus_load(&p).expect("valid").max_loop_hz, 130.0);
        let p = BusLoadParams {
            load_limit: 1.0,
            ..BusLoadParams::new(1000.0, 670_000.0)
        };
        assert_eq!(bus_load(&p).expect("valid").max_loop_hz, 1000.0);
    }

    #[test]
    fn divider_parameter() {
        let p = BusLoadParams {
            controller_status_every: 0,
            ..BusLoadParams::default()
        };
        let b = bus_load(&p).expect("valid");
        assert_eq!(b.bits_per_cycle, 535);
        assert_eq!(b.mean_bits_per_cycle, 535.0);
        let p = BusLoadParams {
            controller_status_every: 1,
            ..BusLoadParams::default()
        };
        let b = bus_load(&p).expect("valid");
        assert_eq!(b.bits_per_cycle, 670);
        assert_eq!(b.mean_bits_per_cycle, 670.0);
    }

    #[test]
    fn huge_values_in_errors_are_in_scientific_notation() {
        let p = BusLoadParams {
            load_limit: 1e300,
            ..BusLoadParams::default()
        };
        let e = bus_load(&p).expect_err("limit above 1");
        assert_eq!(e.to_string(), "load limit must be in (0, 1], got 1e300");
        let p = BusLoadParams {
            load_limit: 1.5,
            ..BusLoadParams::default()
        };
        let e = bus_load(&p).expect_err("limit above 1");
        assert_eq!(e.to_string(), "load limit must be in (0, 1], got 1.5");
    }

    #[test]
    fn bad_params() {
        let d = BusLoadParams::default();
        let p = BusLoadParams { loop_hz: 0.0, ..d };
        assert_eq!(bus_load(&p), Err(BusLoadError::LoopHz(0.0)));
        let p = BusLoadParams {
            bitrate_bps: f64::INFINITY,
            ..d
        };
        assert!(matches!(bus_load(&p), Err(BusLoadError::Bitrate(_))));
        let p = BusLoadParams {
            load_limit: f64::NAN,
            ..d
        };
        assert!(matches!(bus_load(&p), Err(BusLoadError::LoadLimit(_))));
        let p = BusLoadParams {
            load_limit: 1.5,
            ..d
        };
        assert!(matches!(bus_load(&p), Err(BusLoadError::LoadLimit(_))));
    }
}
