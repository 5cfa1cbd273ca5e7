//! `--record FILE.mcap` on a CAN interface: every frame on the bus, sent
//! and received, into channel `/servod/can` of the record.
//!
//! A thread of the supervisor's (never the real-time one) holds its own
//! raw socket on the interface, unfiltered, error frames of every class
//! on, `SO_TIMESTAMPNS` on: each frame comes with the kernel's receive
//! time. The frames servod's own socket sends are there too, as the
//! kernel loops every frame sent on an interface back to the other
//! sockets on it (`CAN_RAW_LOOPBACK`, on by default). The thread hands
//! the frames to the supervisor through a bounded channel; a frame that
//! finds it full is dropped and counted ([`FrameRecorder::dropped`]), so
//! a slow disk never holds the socket's queue (where the kernel would
//! drop instead, uncounted by us).

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, UNIX_EPOCH};

use anyhow::{Context, Result};
use socketcan::{CanSocket, EmbeddedFrame, Frame, Socket, SocketOptions};

const CAN_EFF_MASK: u32 = 0x1FFF_FFFF;

use crate::run::socketcan_bus::open_raw;

/// Frames the channel holds between two supervisor ticks (10 ms; a 1 kHz
/// loop puts about 5 frames a cycle on the bus).
pub const FRAME_QUEUE_CAPACITY: usize = 16_384;

/// How long a read waits before the thread looks at its stop flag.
const POLL: Duration = Duration::from_millis(20);
/// How long after the stop the thread still reads a bus that stays busy.
const STOP_WITHIN: Duration = Duration::from_secs(1);

/// One frame as seen on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SeenFrame {
    /// The identifier (11 or 29 bits; for an error frame, the classes).
    pub id: u32,
    /// 29-bit identifier.
    pub extended: bool,
    /// Remote request.
    pub rtr: bool,
    /// An error frame (`CAN_ERR_FLAG`).
    pub error_frame: bool,
    /// Data length code.
    pub dlc: u8,
    /// Data bytes (the first `dlc`, at most 8).
    pub data: [u8; 8],
    /// The kernel's receive time, ns since the Unix epoch.
    pub t_ns: u64,
}

/// The recording thread and the supervisor's end of its channel.
pub struct FrameRecorder {
    frames: Receiver<SeenFrame>,
    stop: Arc<AtomicBool>,
    dropped: Arc<AtomicU64>,
    thread: Option<JoinHandle<()>>,
}

impl FrameRecorder {
    /// Opens the socket on `iface` and starts the thread.
    pub fn start(iface: &str) -> Result<FrameRecorder> {
        let socket = open_raw(iface)?;
        socket
            .set_error_filter_accept_all()
            .context("enabling CAN error frames on the recording socket")?;
        socket
            .set_recv_timestamp(true)
            .context("enabling SO_TIMESTAMPNS on the recording socket")?;
        socket
            .set_read_timeout(POLL)
            .context("setting the recording socket's read timeout")?;
        let (tx, frames) = std::sync::mpsc::sync_channel(FRAME_QUEUE_CAPACITY);
        let stop = Arc::new(AtomicBool::new(false));
        let dropped = Arc::new(AtomicU64::new(0));
        let thread = std::thread::Builder::new()
            .name("servod-can-rec".into())
            .spawn({
                let (stop, dropped) = (stop.clone(), dropped.clone());
                move || record(&socket, &tx, &stop, &dropped)
            })
            .context("starting the CAN recording thread")?;
        Ok(FrameRecorder {
            frames,
            stop,
            dropped,
            thread: Some(thread),
        })
    }

    /// The frames seen since the last call.
    pub fn drain(&self, mut each: impl FnMut(&SeenFrame) -> Result<()>) -> Result<()> {
        while let Ok(f) = self.frames.try_recv() {
            each(&f)?;
        }
        Ok(())
    }

    /// Frames dropped because the channel was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Stops the thread after it has read what the socket holds; the
    /// frames it read stay to [`drain`](Self::drain).
    pub fn stop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            // The thread only reads and sends: a panic there is a bug to
            // report, not a reason to lose the record.
            if t.join().is_err() {
                tracing::warn!("the CAN recording thread panicked");
            }
        }
    }
}

impl Drop for FrameRecorder {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The thread: reads until stopped and the socket is empty.
fn record(socket: &CanSocket, tx: &SyncSender<SeenFrame>, stop: &AtomicBool, dropped: &AtomicU64) {
    // A bus that never falls quiet for POLL still ends the thread.
    let mut stopped_at = None;
    loop {
        if stop.load(Ordering::Relaxed) {
            let at = *stopped_at.get_or_insert_with(std::time::Instant::now);
            if at.elapsed() > STOP_WITHIN {
                return;
            }
        }
        match socket.read_frame_with_timestamp() {
            Ok((frame, at)) => {
                let t_ns = at
                    .duration_since(UNIX_EPOCH)
                    .map_or(0, |d| d.as_nanos() as u64);
                match tx.try_send(seen(&frame, t_ns)) {
                    Ok(()) => {}
                    Err(TrySendError::Full(_)) => {
                        dropped.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(TrySendError::Disconnected(_)) => return,
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                // Nothing for POLL: all there was has been read.
                if stop.load(Ordering::Relaxed) {
                    return;
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => {
                tracing::warn!("CAN recording socket: {e}; no more frames are recorded");
                return;
            }
        }
    }
}

/// A frame of the socketcan crate as recorded.
fn seen(frame: &socketcan::CanFrame, t_ns: u64) -> SeenFrame {
    let mut data = [0; 8];
    let bytes = frame.data();
    let n = bytes.len().min(8);
    data[..n].copy_from_slice(&bytes[..n]);
    SeenFrame {
        // An error frame's classes are bits of the whole 29-bit field.
        id: if frame.is_error_frame() {
            frame.id_word() & CAN_EFF_MASK
        } else {
            frame.raw_id()
        },
        extended: frame.is_extended(),
        rtr: frame.is_remote_frame(),
        error_frame: frame.is_error_frame(),
        dlc: frame.dlc() as u8,
        data,
        t_ns,
    }
}
