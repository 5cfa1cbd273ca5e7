//! Worst-case bus load of the control cycle, classic CAN or CAN FD.
//!
//! **Classic CAN** (the default): each control cycle puts `sync`,
//! `valve_command`, `valve_status`, `actuator_position` and
//! `valve_pressures` on the bus; `controller_status` goes out every
//! [`BusLoadParams::controller_status_every`] cycles. Wire time per frame is
//! that of classic CAN with an 11-bit id and worst-case bit stuffing,
//! interframe space included ([`frame_bits`]).
//!
//! **CAN FD** ([`BusLoadParams::data_bitrate_bps`] set, `can.fd = true`):
//! the cycle's frames go out in the FD format with bit-rate switching
//! ([`super::Codec::sent_as_fd`]); the cycle
//! is `sync`, `valve_command_fd`, `valve_feedback_fd` (status, spool and
//! the three pressures in one frame), `actuator_position` and, every N-th
//! cycle, `controller_status`. Each frame has an arbitration phase at the
//! nominal rate and a data phase at the data rate ([`fd_frame_bits`]); its
//! wire time is `nominal / bitrate + data / data_bitrate`, which this module
//! expresses in nominal bit times (`nominal + data · bitrate /
//! data_bitrate`) so that both formats share one budget.
//!
//! The figure that matters for a fixed-rate loop is the *worst cycle*: the
//! one in which `controller_status` is sent too. Its bits, divided by the
//! bits the bus can carry in one cycle period, are [`BusLoad::load_fraction`];
//! [`BusLoad::max_loop_hz`] is the highest whole-Hz loop rate at which that
//! stays at or below the load limit (floored, never rounded up: it is the
//! rate the configuration check accepts) (70 % by default, leaving room for EMCY,
//! heartbeats, `position_setpoint` and retransmissions, which are not
//! counted). The mean over cycles is reported as well.

use super::frame::fd_padded_len;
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

/// The bits of one CAN FD frame in each phase: [`fd_frame_bits`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FdFrameBits {
    /// Bits sent at the nominal (arbitration) rate.
    pub nominal: u32,
    /// Bits sent at the data rate.
    pub data: u32,
}

impl FdFrameBits {
    /// Both phases together: the frame's length in bits, as Linux's
    /// `can_frame_bits(true, false, true, true, len)` counts it.
    pub const fn total(&self) -> u32 {
        self.nominal + self.data
    }
}

/// Bits of the arbitration phase before the rate switch: SOF, the 11-bit
/// base id, RRS, IDE, FDF, res and BRS (ISO 11898-1:2015, 10.4.2).
const FD_ARBITRATION_BITS: u32 = 17;
/// Of the bits under dynamic stuffing, those that follow BRS: ESI and the
/// 4-bit DLC (the data field is added per frame).
const FD_CONTROL_DATA_BITS: u32 = 5;
/// The stuff count (3-bit Gray code and parity), the CRC-17 and the CRC
/// delimiter with their 6 fixed stuff bits, for 0..=16 data bytes.
const FD_CRC17_FIELD_BITS: u32 = 4 + 17 + 1 + 6;
/// The same with CRC-21 and 7 fixed stuff bits, for 20..=64 data bytes.
const FD_CRC21_FIELD_BITS: u32 = 4 + 21 + 1 + 7;
/// After the CRC delimiter, back at the nominal rate: ACK slot, ACK
/// delimiter, the 7-bit EOF and the 3-bit intermission.
const FD_TRAILER_BITS: u32 = 1 + 1 + 7 + 3;

/// Bits on the wire for a CAN FD data frame with an 11-bit id, bit-rate
/// switching and `data_len` payload bytes, with worst-case stuffing and the
/// 3-bit intermission, split into the two phases.
///
/// The structure is ISO 11898-1:2015's FD base format (clause 10.4):
///
/// | field | bits | phase | stuffing |
/// |---|---|---|---|
/// | SOF, base id, RRS, IDE, FDF, res, BRS | 1 + 11 + 5 = 17 | nominal | dynamic |
/// | ESI, DLC | 1 + 4 | data | dynamic |
/// | data field | 8·n | data | dynamic |
/// | stuff count (Gray code + parity), CRC-17 or CRC-21 | 4 + 17 / 4 + 21 | data | fixed: 6 / 7 stuff bits |
/// | CRC delimiter | 1 | data | none |
/// | ACK slot, ACK delimiter, EOF, intermission | 1 + 1 + 7 + 3 | nominal | none |
///
/// The payload is first rounded up to the FD length that carries it (12,
/// 16, 20, 24, 32, 48 or 64 bytes: those bytes are on the wire);
/// CRC-17 covers up to 16 bytes, CRC-21 above. Dynamic stuffing (one
/// stuff bit after five equal bits, the stuff bit counting towards the next
/// five) adds at worst ⌊(L − 1)/4⌋ bits to the L = 22 + 8n bits from SOF to
/// the end of the data field: the alternating pattern 1 1111 0000 1111 …
/// with a stuff bit after the 5th bit and then every 4th. Three of them
/// fall before the rate switch at BRS's sample point (after bits 5, 9 and
/// 13 of the first 17), the rest in the data phase; putting as many as the
/// pattern allows into the slower phase is the worst case for time too.
/// The fixed stuff bits of the CRC field are one before the stuff count
/// and one after every 4 bits of stuff count and CRC.
///
/// Check against published figures: 712 bits for 64 bytes (Linux's
/// `include/linux/can/length.h`: "CAN-FD SFF bitstuffing 712"), and the
/// same totals as its `can_frame_bits` for every length (tests).
/// Lengths above 64 count as 64.
pub const fn fd_frame_bits(data_len: u8) -> FdFrameBits {
    let n = match fd_padded_len(data_len as usize) {
        Some(n) => n as u32,
        None => 64,
    };
    let dynamic = FD_ARBITRATION_BITS + FD_CONTROL_DATA_BITS + 8 * n;
    let stuff = (dynamic - 1) / 4;
    // The stuff bits inserted before the 17th bit (BRS): after the 5th,
    // 9th and 13th.
    let stuff_arbitration = (FD_ARBITRATION_BITS - 2) / 4;
    let crc_field = if n <= 16 {
        FD_CRC17_FIELD_BITS
    } else {
        FD_CRC21_FIELD_BITS
    };
    FdFrameBits {
        nominal: FD_ARBITRATION_BITS + stuff_arbitration + FD_TRAILER_BITS,
        data: FD_CONTROL_DATA_BITS + 8 * n + (stuff - stuff_arbitration) + crc_field,
    }
}

/// The inputs of [`bus_load`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BusLoadParams {
    /// Control-loop rate, Hz (one SYNC per cycle).
    pub loop_hz: f64,
    /// CAN bit rate, bit/s: the nominal (arbitration) rate in FD mode.
    pub bitrate_bps: f64,
    /// CAN FD's data-phase bit rate, bit/s; `None` for classic CAN.
    pub data_bitrate_bps: Option<f64>,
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

    /// Classic CAN: `loop_hz` and `bitrate_bps` with the default divider
    /// and limit.
    pub const fn new(loop_hz: f64, bitrate_bps: f64) -> Self {
        BusLoadParams {
            loop_hz,
            bitrate_bps,
            data_bitrate_bps: None,
            controller_status_every: Self::DEFAULT_CONTROLLER_STATUS_EVERY,
            load_limit: Self::DEFAULT_LOAD_LIMIT,
        }
    }

    /// CAN FD: `loop_hz`, the nominal `bitrate_bps` and the
    /// `data_bitrate_bps`, with the default divider and limit.
    pub const fn fd(loop_hz: f64, bitrate_bps: f64, data_bitrate_bps: f64) -> Self {
        BusLoadParams {
            data_bitrate_bps: Some(data_bitrate_bps),
            ..Self::new(loop_hz, bitrate_bps)
        }
    }
}

impl Default for BusLoadParams {
    /// 1 kHz at 1 Mbit/s, classic CAN.
    fn default() -> Self {
        BusLoadParams::new(1000.0, 1_000_000.0)
    }
}

/// Wire time of one message of the cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameLoad {
    /// DBC message name.
    pub name: &'static str,
    /// Data bytes on the wire (an FD payload rounded up to its FD length).
    pub data_len: u8,
    /// Worst-case bits at the nominal rate: the whole frame in classic
    /// CAN ([`frame_bits`]), the arbitration phase and trailer in FD
    /// ([`FdFrameBits::nominal`]).
    pub bits: u32,
    /// Worst-case bits at the data rate ([`FdFrameBits::data`]); 0 in
    /// classic CAN.
    pub data_bits: u32,
    /// The frame's wire time in nominal bit times: `bits + data_bits ·
    /// bitrate / data_bitrate`.
    pub equivalent_bits: f64,
    /// Frames per cycle on average (1 for the SYNC-driven frames,
    /// 1/divider for `controller_status`).
    pub per_cycle: f64,
    /// Whether the worst cycle contains this frame.
    pub in_worst_cycle: bool,
}

/// The most frames a cycle has (classic CAN's six).
const MAX_FRAMES: usize = 6;

/// The result of [`bus_load`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BusLoad {
    /// The parameters used.
    pub params: BusLoadParams,
    frames: [Option<FrameLoad>; MAX_FRAMES],
    /// Bits at the nominal rate of the worst cycle (every frame that can
    /// share one cycle): all of them in classic CAN.
    pub bits_per_cycle: u32,
    /// Bits at the data rate of the worst cycle; 0 in classic CAN.
    pub data_bits_per_cycle: u32,
    /// The worst cycle's wire time in nominal bit times (`bits_per_cycle`
    /// in classic CAN).
    pub equivalent_bits_per_cycle: f64,
    /// Bits per cycle averaged over cycles, in nominal bit times.
    pub mean_bits_per_cycle: f64,
    /// Bits the bus carries in one cycle period at the nominal rate,
    /// `bitrate / loop_hz`.
    pub cycle_capacity_bits: f64,
    /// Worst-cycle load: `equivalent_bits_per_cycle / cycle_capacity_bits`.
    pub load_fraction: f64,
    /// Mean load over cycles.
    pub mean_load_fraction: f64,
    /// Highest whole-Hz loop rate whose worst-cycle load stays at or below
    /// `params.load_limit`, Hz: ⌊limit · bitrate / equivalent bits⌋,
    /// decided by the same comparison as `within_limit` (0 when not even
    /// 1 Hz fits).
    pub max_loop_hz: f64,
    /// `load_fraction <= params.load_limit`.
    pub within_limit: bool,
}

impl BusLoad {
    /// Per-frame wire time, in the order the cycle sends them. Classic:
    /// sync, valve_command, valve_status, actuator_position,
    /// valve_pressures, controller_status. FD: sync, valve_command_fd,
    /// valve_feedback_fd, actuator_position, controller_status.
    pub fn frames(&self) -> impl Iterator<Item = &FrameLoad> {
        self.frames.iter().flatten()
    }

    /// Whether this is the FD figure.
    pub fn is_fd(&self) -> bool {
        self.params.data_bitrate_bps.is_some()
    }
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
    /// `data_bitrate_bps` is not a finite number ≥ the nominal rate.
    #[error(
        "data bit rate must be a finite number at least the nominal {} bit/s, got {}",
        Readable(*.nominal),
        Readable(*.data)
    )]
    DataBitrate {
        /// The data rate given, bit/s.
        data: f64,
        /// The nominal rate, bit/s.
        nominal: f64,
    },
    /// `load_limit` is not in (0, 1].
    #[error("load limit must be in (0, 1], got {}", Readable(*.0))]
    LoadLimit(f64),
}

/// A frame of `m` in the format of `params`.
fn frame(m: &MessageLayout, per_cycle: f64, p: &BusLoadParams) -> Option<FrameLoad> {
    let (data_len, bits, data_bits, equivalent_bits) = match p.data_bitrate_bps {
        None => {
            let bits = frame_bits(m.len);
            (m.len, bits, 0, f64::from(bits))
        }
        Some(data_rate) => {
            let b = fd_frame_bits(m.len);
            let len = fd_padded_len(usize::from(m.len)).unwrap_or(64);
            let equivalent = f64::from(b.nominal) + f64::from(b.data) * p.bitrate_bps / data_rate;
            (len, b.nominal, b.data, equivalent)
        }
    };
    Some(FrameLoad {
        name: m.name,
        data_len,
        bits,
        data_bits,
        equivalent_bits,
        per_cycle,
        in_worst_cycle: per_cycle > 0.0,
    })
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
    if let Some(data) = p.data_bitrate_bps {
        if !(data.is_finite() && data >= p.bitrate_bps) {
            return Err(BusLoadError::DataBitrate {
                data,
                nominal: p.bitrate_bps,
            });
        }
    }
    if !(p.load_limit > 0.0 && p.load_limit <= 1.0) {
        return Err(BusLoadError::LoadLimit(p.load_limit));
    }
    let status_rate = if p.controller_status_every == 0 {
        0.0
    } else {
        1.0 / f64::from(p.controller_status_every)
    };
    let frames = if p.data_bitrate_bps.is_some() {
        [
            frame(&layout::sync::MESSAGE, 1.0, &p),
            frame(&layout::valve_command_fd::MESSAGE, 1.0, &p),
            frame(&layout::valve_feedback_fd::MESSAGE, 1.0, &p),
            frame(&layout::actuator_position::MESSAGE, 1.0, &p),
            frame(&layout::controller_status::MESSAGE, status_rate, &p),
            None,
        ]
    } else {
        [
            frame(&layout::sync::MESSAGE, 1.0, &p),
            frame(&layout::valve_command::MESSAGE, 1.0, &p),
            frame(&layout::valve_status::MESSAGE, 1.0, &p),
            frame(&layout::actuator_position::MESSAGE, 1.0, &p),
            frame(&layout::valve_pressures::MESSAGE, 1.0, &p),
            frame(&layout::controller_status::MESSAGE, status_rate, &p),
        ]
    };
    let worst = || frames.iter().flatten().filter(|f| f.in_worst_cycle);
    let bits_per_cycle: u32 = worst().map(|f| f.bits).sum();
    let data_bits_per_cycle: u32 = worst().map(|f| f.data_bits).sum();
    let equivalent_bits_per_cycle = match p.data_bitrate_bps {
        None => f64::from(bits_per_cycle),
        Some(data_rate) => {
            f64::from(bits_per_cycle) + f64::from(data_bits_per_cycle) * p.bitrate_bps / data_rate
        }
    };
    let mean_bits_per_cycle: f64 = frames
        .iter()
        .flatten()
        .map(|f| f.equivalent_bits * f.per_cycle)
        .sum();
    let cycle_capacity_bits = p.bitrate_bps / p.loop_hz;
    let load_fraction = worst_load(equivalent_bits_per_cycle, p.bitrate_bps, p.loop_hz);
    Ok(BusLoad {
        params: p,
        frames,
        bits_per_cycle,
        data_bits_per_cycle,
        equivalent_bits_per_cycle,
        mean_bits_per_cycle,
        cycle_capacity_bits,
        load_fraction,
        mean_load_fraction: mean_bits_per_cycle / cycle_capacity_bits,
        max_loop_hz: max_whole_loop_hz(equivalent_bits_per_cycle, &p),
        within_limit: load_fraction <= p.load_limit,
    })
}

/// The worst-cycle load at `loop_hz`: bits of the cycle (in nominal bit
/// times) over the bits the bus carries in one period.
fn worst_load(bits_per_cycle: f64, bitrate_bps: f64, loop_hz: f64) -> f64 {
    bits_per_cycle / (bitrate_bps / loop_hz)
}

/// ⌊limit · bitrate / bits⌋, moved by one where rounding of the quotient
/// would disagree with [`worst_load`]'s comparison against the limit.
fn max_whole_loop_hz(bits_per_cycle: f64, p: &BusLoadParams) -> f64 {
    let fits = |hz: f64| worst_load(bits_per_cycle, p.bitrate_bps, hz) <= p.load_limit;
    let mut hz = libm::floor(p.load_limit * p.bitrate_bps / bits_per_cycle);
    if fits(hz + 1.0) {
        hz += 1.0;
    } else if hz >= 1.0 && !fits(hz) {
        hz -= 1.0;
    }
    hz
}

#[cfg(test)]
mod tests;
