//! The bus between the two sides: instant, or classic CAN or CAN FD at a
//! bit rate with arbitration by id (see the [module docs](super)).

use std::time::Duration;

use firmware_model::protocol::bus_load::{fd_frame_bits, frame_bits};
use firmware_model::protocol::{Codec, Message, ParseError};

use crate::faults::WireFrame;

/// How long a frame occupies the bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BusTiming {
    /// No time at all: a frame reaches the other side at the instant it is
    /// sent (after those waiting with a lower id).
    Instant,
    /// Classic CAN at this bit rate, bit/s: worst-case stuffed frame length
    /// and the interframe space, one frame at a time.
    Bitrate {
        /// Bit rate, bit/s (> 0).
        bitrate_bps: f64,
    },
    /// CAN FD with bit-rate switching: a frame that goes out in the FD
    /// format (`Codec::sent_as_fd`: the control cycle's) takes its
    /// worst-case arbitration phase at the nominal rate and its data phase
    /// at the data rate (`protocol::bus_load::fd_frame_bits`); the others
    /// (heartbeats, EMCY, SDO) are classic frames at the nominal rate. One
    /// frame at a time.
    Fd {
        /// Nominal (arbitration) bit rate, bit/s (> 0).
        bitrate_bps: f64,
        /// Data-phase bit rate, bit/s (> 0).
        data_bitrate_bps: f64,
    },
}

impl BusTiming {
    /// servod's default bus, 1 Mbit/s.
    pub const DEFAULT: BusTiming = BusTiming::Bitrate { bitrate_bps: 1.0e6 };

    /// CAN FD at 1 Mbit/s arbitration and 5 Mbit/s data.
    pub const FD_1M_5M: BusTiming = BusTiming::Fd {
        bitrate_bps: 1.0e6,
        data_bitrate_bps: 5.0e6,
    };

    /// The time `frame` occupies the bus; `codec` tells FD frames from
    /// classic ones on an FD bus.
    pub fn frame_time(&self, frame: &WireFrame, codec: &Codec) -> Duration {
        match (self, frame) {
            (BusTiming::Instant, _) | (_, WireFrame::Error(_)) => Duration::ZERO,
            (BusTiming::Bitrate { bitrate_bps }, WireFrame::Data(f)) => {
                let bits = f64::from(frame_bits(f.len()));
                Duration::from_nanos((bits * 1e9 / bitrate_bps).round() as u64)
            }
            (BusTiming::Fd { bitrate_bps, .. }, WireFrame::Data(f)) if !codec.sent_as_fd(f) => {
                let bits = f64::from(frame_bits(f.len()));
                Duration::from_nanos((bits * 1e9 / bitrate_bps).round() as u64)
            }
            (
                BusTiming::Fd {
                    bitrate_bps,
                    data_bitrate_bps,
                },
                WireFrame::Data(f),
            ) => {
                let bits = fd_frame_bits(f.len());
                let s =
                    f64::from(bits.nominal) / bitrate_bps + f64::from(bits.data) / data_bitrate_bps;
                Duration::from_nanos((s * 1e9).round() as u64)
            }
        }
    }
}

/// Who put a frame on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sender {
    /// The controller.
    Controller,
    /// The valve and sensor nodes (through the fault layer).
    Nodes,
    /// A test, with [`Pair::inject`](super::Pair::inject).
    Tool,
}

/// One frame put on the bus.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transmission {
    /// Simulated time it was sent (queued for the bus).
    pub at: Duration,
    /// Who sent it.
    pub from: Sender,
    /// The frame.
    pub frame: WireFrame,
}

impl Transmission {
    /// The frame decoded, if it is a data frame.
    pub fn decode(&self, codec: &Codec) -> Option<Result<Message, ParseError>> {
        match self.frame {
            WireFrame::Data(f) => Some(codec.parse(f.id(), f.data())),
            WireFrame::Error(_) => None,
        }
    }
}

/// A frame waiting for, or on, the bus.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Queued {
    seq: u64,
    sent: Transmission,
}

impl Queued {
    /// Arbitration: the lower id wins (an error frame first), then the
    /// earlier one.
    fn priority(&self) -> (u16, u64) {
        match self.sent.frame {
            WireFrame::Data(f) => (f.id() + 1, self.seq),
            WireFrame::Error(_) => (0, self.seq),
        }
    }
}

/// The frames waiting for the bus and the one on it.
#[derive(Debug, Clone)]
pub(super) struct Wire {
    timing: BusTiming,
    codec: Codec,
    waiting: Vec<Queued>,
    on_wire: Option<(Duration, Transmission)>,
    seq: u64,
}

impl Wire {
    pub(super) fn new(timing: BusTiming, codec: Codec) -> Wire {
        Wire {
            timing,
            codec,
            waiting: Vec::with_capacity(16),
            on_wire: None,
            seq: 0,
        }
    }

    /// `sent` waits for the bus.
    pub(super) fn queue(&mut self, sent: Transmission) {
        self.seq += 1;
        self.waiting.push(Queued {
            seq: self.seq,
            sent,
        });
    }

    /// If the bus is idle at `now`, the waiting frame that wins the
    /// arbitration goes on the wire.
    pub(super) fn start_next(&mut self, now: Duration) {
        if self.on_wire.is_some() {
            return;
        }
        // Each sender's frames leave in the order it sent them (a SocketCAN
        // transmit queue is FIFO); the senders' first frames arbitrate.
        let first_of_its_sender = |i: usize| {
            let q = &self.waiting[i];
            !self
                .waiting
                .iter()
                .any(|o| o.sent.from == q.sent.from && o.seq < q.seq)
        };
        let Some(winner) = (0..self.waiting.len())
            .filter(|&i| first_of_its_sender(i))
            .min_by_key(|&i| self.waiting[i].priority())
        else {
            return;
        };
        let q = self.waiting.swap_remove(winner);
        let done = now + self.timing.frame_time(&q.sent.frame, &self.codec);
        self.on_wire = Some((done, q.sent));
    }

    /// When the frame on the wire is done.
    pub(super) fn done_at(&self) -> Option<Duration> {
        self.on_wire.map(|(t, _)| t)
    }

    /// The frame that was on the wire; the bus is idle.
    pub(super) fn take_done(&mut self) -> Option<Transmission> {
        self.on_wire.take().map(|(_, sent)| sent)
    }
}
