//! A blocking CANopen link over SocketCAN for the bench tools and the NMT
//! master: send a frame, wait for the next one until a deadline. Not for
//! the real-time thread (it blocks and allocates on error paths).
//!
//! Time is a [`Duration`] since the link was opened, the `now` the sans-IO
//! state machines of `firmware_model::canopen` take.

use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use firmware_model::bus_health::{BusEvent, ErrorFrame};
use firmware_model::protocol::Frame;
use socketcan::{CanFrame, CanSocket, EmbeddedFrame, Socket, SocketOptions};

use crate::run::socketcan_bus::open_raw;

/// How long a full transmit queue is waited out before a frame counts as
/// not sent.
const TX_RETRY: Duration = Duration::from_millis(50);

/// One raw CAN socket on one interface, all frames and error frames.
pub struct Link {
    socket: CanSocket,
    iface: String,
    epoch: Instant,
    unacknowledged: bool,
}

/// What arrived.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Received {
    /// A classic data frame with an 11-bit id.
    Frame(Frame),
    /// An error frame's events were seen (the NoAck of a lone node is
    /// remembered: [`Link::unacknowledged`]).
    Error,
}

impl Link {
    /// Opens `iface` (error frames on, close-on-exec).
    pub fn open(iface: &str) -> Result<Link> {
        let socket = open_raw(iface)?;
        socket
            .set_error_filter_accept_all()
            .context("enabling CAN error frames")?;
        Ok(Link {
            socket,
            iface: iface.to_owned(),
            epoch: Instant::now(),
            unacknowledged: false,
        })
    }

    /// Receives only data frames with these 11-bit ids (and error
    /// frames), for a listener that must not wake for every PDO.
    pub fn only(&self, ids: &[u16]) -> Result<()> {
        let filters: Vec<socketcan::CanFilter> = ids
            .iter()
            .map(|&id| socketcan::CanFilter::new(u32::from(id), 0x7FF))
            .collect();
        self.socket
            .set_filters(&filters)
            .with_context(|| format!("setting CAN receive filters on {}", self.iface))
    }

    /// Time since the link was opened.
    pub fn now(&self) -> Duration {
        self.epoch.elapsed()
    }

    /// Sends `frame`; a full transmit queue (ENOBUFS) is waited out for a
    /// little while before it is an error.
    pub fn send(&self, frame: &Frame) -> Result<()> {
        let id = socketcan::StandardId::new(frame.id())
            .with_context(|| format!("CAN id {:#05x} is not an 11-bit id", frame.id()))?;
        let out = CanFrame::new(id, frame.data()).context("a CAN frame carries at most 8 bytes")?;
        let start = Instant::now();
        loop {
            match self.socket.write_frame(&out) {
                Ok(()) => return Ok(()),
                Err(e) if e.raw_os_error() == Some(libc::ENOBUFS) && start.elapsed() < TX_RETRY => {
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(e) => {
                    return Err(e)
                        .with_context(|| format!("sending {:#05x} on {}", frame.id(), self.iface))
                }
            }
        }
    }

    /// The next frame, or `None` once `deadline` (link time) has passed.
    /// Remote and 29-bit frames are skipped: CANopen's pre-defined
    /// connection set has neither.
    pub fn recv_until(&mut self, deadline: Duration) -> Result<Option<Received>> {
        loop {
            let now = self.now();
            if now >= deadline {
                return Ok(None);
            }
            // SO_RCVTIMEO of zero means "block forever": never pass it.
            let wait = (deadline - now).max(Duration::from_micros(100));
            self.socket
                .set_read_timeout(wait)
                .context("setting the CAN receive timeout")?;
            let frame = match self.socket.read_frame() {
                Ok(frame) => frame,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock
                            | std::io::ErrorKind::TimedOut
                            | std::io::ErrorKind::Interrupted
                    ) =>
                {
                    continue
                }
                Err(e) => return Err(e).with_context(|| format!("reading from {}", self.iface)),
            };
            match frame {
                CanFrame::Data(_) => {
                    let socketcan::Id::Standard(id) = frame.id() else {
                        continue;
                    };
                    let Some(frame) = Frame::new(id.as_raw(), frame.data()) else {
                        continue;
                    };
                    return Ok(Some(Received::Frame(frame)));
                }
                CanFrame::Remote(_) => continue,
                CanFrame::Error(e) => {
                    let raw = socketcan::Frame::id_word(&e);
                    if let Ok(error) = ErrorFrame::parse(raw, e.data()) {
                        if error.events().iter().any(|ev| ev == BusEvent::NoAck) {
                            self.unacknowledged = true;
                        }
                    }
                    return Ok(Some(Received::Error));
                }
            }
        }
    }

    /// Fails with the bus's own explanation when nothing came back because
    /// nobody acknowledges.
    pub fn check_acknowledged(&self) -> Result<()> {
        if self.unacknowledged {
            bail!(
                "no other node acknowledges on {}: nothing else is powered or connected \
                 (check the wiring, the termination and the nodes' supply)",
                self.iface
            );
        }
        Ok(())
    }
}
