//! The thin SocketCAN shell: opens the interface, reads frames and the
//! monotonic clock, and hands both to the sans-IO node and fault layer;
//! writes what they return.
//!
//! * The socket is made before the interface name is looked up, so that
//!   a kernel without SocketCAN (EAFNOSUPPORT) is told apart from a
//!   missing interface (ENODEV) and from one that is not CAN; each error
//!   says what to do.
//! * One raw CAN socket, close-on-exec, with kernel receive filters set
//!   once at start for exactly the ids the nodes consume
//!   ([`Node::receive_ids`]: SYNC, the valve's RPDO1, NMT and both nodes'
//!   SDO requests; 11-bit data frames only): the kernel drops the rest of
//!   the bus traffic before it reaches the process.
//! * The receive wait is `SO_RCVTIMEO` (microsecond resolution) set to the
//!   next deadline (heartbeat, receive timeout, delayed frame), at most
//!   50 ms so that SIGINT/SIGTERM are seen promptly; `read_frame_timeout`
//!   is not used because it rounds to whole milliseconds.
//! * Writes have a 1 ms timeout. A full transmit queue (`ENOBUFS`) or a
//!   write that would block is a dropped frame: counted, logged once per
//!   1000, never retried in a loop.
//! * An error frame the kernel refuses is replaced by the valve EMCY that
//!   reports the same condition.
//! * The socket is a CAN FD raw socket (`CAN_RAW_FD_FRAMES`) in both modes:
//!   it reads classic and FD frames alike. Classic mode writes classic
//!   frames; `--fd` writes the control cycle's frames (`Codec::sent_as_fd`)
//!   in the FD format with bit-rate switching and the CANopen management
//!   frames (heartbeat, EMCY, SDO) as classic frames (the interface's MTU
//!   must be 72, else an FD write fails with EINVAL, counted as a send
//!   error and logged).

use std::io::{BufWriter, ErrorKind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use firmware_model::protocol::{Codec, Frame};
use hil_sim::faults::{FaultLayer, WireFrame};
use hil_sim::node::{Node, Output};
use hil_sim::record::Recorder;
use socketcan::id::{FdFlags, CAN_EFF_FLAG, CAN_RTR_FLAG, CAN_SFF_MASK};
use socketcan::{
    CanAddr, CanAnyFrame, CanDataFrame, CanErrorFrame, CanFdFrame, CanFdSocket, CanFilter,
    CanFrame, CanSocket, EmbeddedFrame, Socket, SocketOptions, StandardId,
};

/// Longest single receive wait, so that signals and `--duration-s` are
/// noticed.
const MAX_WAIT: Duration = Duration::from_millis(50);

/// What the shell counts (the node and the fault layer count the rest).
#[derive(Debug, Clone, Copy, Default)]
pub struct ShellCounters {
    /// Frames read.
    pub rx_frames: u64,
    /// Error frames read (only if an error mask were set; none by default).
    pub rx_error_frames: u64,
    /// Frames written.
    pub tx_frames: u64,
    /// Frames dropped because the transmit queue was full (ENOBUFS) or the
    /// write timed out.
    pub tx_dropped: u64,
    /// Frames that failed to send otherwise.
    pub tx_errors: u64,
    /// Error frames replaced by an EMCY.
    pub error_frames_as_emcy: u64,
}

/// The shell's settings.
pub struct Shell {
    /// Interface name.
    pub iface: String,
    /// `--record`.
    pub record: Option<PathBuf>,
    /// `--duration-s`.
    pub duration: Option<Duration>,
}

struct Io {
    socket: CanFdSocket,
    codec: Codec,
    fd: bool,
    counters: ShellCounters,
}

impl Io {
    fn write(&mut self, frame: &WireFrame) {
        let result = match frame {
            WireFrame::Data(f) if self.fd && self.codec.sent_as_fd(f) => match to_socketcan_fd(f) {
                Some(data) => self.socket.write_frame(&data),
                None => return,
            },
            WireFrame::Data(f) => match to_socketcan(f) {
                Some(data) => self.socket.write_frame(&CanFrame::Data(data)),
                None => return,
            },
            WireFrame::Error(e) => match CanErrorFrame::new_error(e.class_bits, &e.data) {
                Ok(err) => match self.socket.write_frame(&CanFrame::Error(err)) {
                    Ok(()) => Ok(()),
                    Err(io) => {
                        tracing::warn!(
                            error = %io,
                            "the interface refused the error frame; sending an EMCY instead"
                        );
                        self.counters.error_frames_as_emcy += 1;
                        match self.codec.emit(&hil_sim::faults::fallback_emcy(e)) {
                            Ok(emcy) => return self.write(&WireFrame::Data(emcy)),
                            Err(_) => return,
                        }
                    }
                },
                Err(_) => return,
            },
        };
        match result {
            Ok(()) => self.counters.tx_frames += 1,
            Err(e)
                if e.raw_os_error() == Some(libc::ENOBUFS)
                    || e.kind() == ErrorKind::WouldBlock
                    || e.kind() == ErrorKind::TimedOut =>
            {
                self.counters.tx_dropped += 1;
                if self.counters.tx_dropped % 1000 == 1 {
                    tracing::warn!(
                        error = %e,
                        dropped = self.counters.tx_dropped,
                        "transmit queue full: frame dropped (raise txqueuelen?)"
                    );
                }
            }
            Err(e) => {
                self.counters.tx_errors += 1;
                if self.counters.tx_errors % 1000 == 1 {
                    tracing::warn!(error = %e, errors = self.counters.tx_errors, "write failed");
                }
            }
        }
    }
}

fn to_socketcan(frame: &Frame) -> Option<CanDataFrame> {
    CanDataFrame::new(StandardId::new(frame.id())?, frame.data())
}

/// `frame` as a CAN FD frame with bit-rate switching.
fn to_socketcan_fd(frame: &Frame) -> Option<CanFdFrame> {
    CanFdFrame::with_flags(StandardId::new(frame.id())?, frame.data(), FdFlags::BRS)
}

impl Shell {
    /// Runs until `stop` is set or `--duration-s` has passed.
    pub fn run(&self, node: Node, faults: FaultLayer, stop: Arc<AtomicBool>) -> Result<()> {
        let iface = &self.iface;
        let socket = open_socket(iface, &node)
            .with_context(|| format!("opening CAN interface `{iface}`"))?;
        let recorder = match &self.record {
            Some(path) => Some(open_recorder(path)?),
            None => None,
        };
        let mut shell = Running {
            io: Io {
                socket,
                codec: *node.codec(),
                fd: node.config().fd,
                counters: ShellCounters::default(),
            },
            node,
            faults,
            recorder,
            wire: Vec::with_capacity(32),
        };
        shell.serve(&self.iface, self.duration, &stop)?;
        shell.finish()
    }
}

/// What to say when the kernel has no SocketCAN.
const NO_SOCKETCAN: &str =
    "this kernel has no SocketCAN: modprobe can vcan, or use tests/vm/run-on-vcan";

/// The raw CAN FD socket on `iface`, close-on-exec, with the receive
/// filters of `node` and a 1 ms write timeout.
fn open_socket(iface: &str, node: &Node) -> Result<CanFdSocket> {
    // A socket bound to every interface (ifindex 0), dropped at once: made
    // first because `CanSocket::open` looks the name up before it makes the
    // socket, and a kernel without CAN then reports a missing interface.
    if let Err(e) = CanSocket::open_iface(0) {
        return Err(if e.raw_os_error() == Some(libc::EAFNOSUPPORT) {
            anyhow::Error::new(e).context(NO_SOCKETCAN)
        } else {
            anyhow::Error::new(e)
                .context("creating a CAN socket (socket(AF_CAN, SOCK_RAW, CAN_RAW))")
        });
    }
    let addr = CanAddr::from_iface(iface).with_context(|| {
        format!("no interface {iface}: ip link add dev {iface} type vcan && ip link set up {iface}")
    })?;
    let socket = CanFdSocket::open_addr(&addr).map_err(|e| {
        if e.raw_os_error() == Some(libc::ENODEV) {
            anyhow::Error::new(e).context(format!(
                "{iface} is not a CAN interface (`ip -details link show {iface}` shows its type)"
            ))
        } else {
            anyhow::Error::new(e).context(format!("binding a CAN socket to {iface}"))
        }
    })?;
    socket
        .as_raw_socket()
        .set_cloexec(true)
        .context("setting FD_CLOEXEC on the CAN socket")?;
    let exact = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG;
    let receive_ids = node.receive_ids();
    let filters = receive_ids.map(|id| CanFilter::new(u32::from(id), exact));
    socket
        .set_filters(&filters)
        .context("setting the receive filters")?;
    socket
        .set_write_timeout(Duration::from_millis(1))
        .context("setting the write timeout")?;
    let nodes = node.config().nodes;
    tracing::info!(
        iface = %iface,
        valve_node = format_args!("{:#04x}", nodes.valve()),
        sensor_node = format_args!("{:#04x}", nodes.sensor()),
        clock = ?node.config().clock,
        command_timeout_s = node.config().command_timeout_s,
        filters = ?receive_ids.map(|id| format!("{id:#05x}")),
        nmt = ?node.config().nmt,
        fd = node.config().fd,
        "hil-sim running"
    );
    Ok(socket)
}

type FileRecorder = Recorder<BufWriter<std::fs::File>>;

fn open_recorder(path: &Path) -> Result<FileRecorder> {
    let file = std::fs::File::create(path)
        .with_context(|| format!("creating the record file {}", path.display()))?;
    Recorder::new(BufWriter::new(file))
        .with_context(|| format!("writing the record file {}", path.display()))
}

/// The shell while it serves the bus.
struct Running {
    io: Io,
    node: Node,
    faults: FaultLayer,
    recorder: Option<FileRecorder>,
    wire: Vec<WireFrame>,
}

impl Running {
    /// The receive loop: boot-up, then frames and timers until `stop` or
    /// `duration`.
    fn serve(&mut self, iface: &str, duration: Option<Duration>, stop: &AtomicBool) -> Result<()> {
        let start = Instant::now();
        let out = self.node.on_tick(Duration::ZERO);
        self.send(out, Duration::ZERO)?;
        loop {
            let now = start.elapsed();
            if stop.load(Ordering::Relaxed) {
                tracing::info!("signal received, stopping");
                return Ok(());
            }
            if duration.is_some_and(|d| now >= d) {
                tracing::info!("--duration-s reached, stopping");
                return Ok(());
            }
            let mut deadline = self.node.poll_timeout();
            if let Some(t) = self.faults.poll_timeout() {
                deadline = deadline.min(t);
            }
            if now >= deadline {
                let out = self.node.on_tick(now);
                self.send(out, now)?;
                continue;
            }
            // SO_RCVTIMEO of zero would mean "forever": at least 1 µs.
            let wait = (deadline - now).clamp(Duration::from_micros(1), MAX_WAIT);
            self.io
                .socket
                .set_read_timeout(wait)
                .context("setting the receive timeout")?;
            match self.io.socket.read_frame() {
                Ok(CanAnyFrame::Error(_)) => self.io.counters.rx_error_frames += 1,
                Ok(frame) => {
                    self.io.counters.rx_frames += 1;
                    let now = start.elapsed();
                    let out = self.node.on_frame(now, &frame);
                    self.send(out, now)?;
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                    ) => {}
                Err(e) => {
                    return Err(e).with_context(|| format!("reading from CAN interface `{iface}`"))
                }
            }
        }
    }

    /// The nodes' output through the faults onto the socket; the SYNC
    /// sample to the record file.
    fn send(&mut self, out: Output, now: Duration) -> Result<()> {
        self.wire.clear();
        self.faults
            .handle(now, self.node.sim_time_s(), out.frames(), &mut self.wire);
        while let Some(reset) = self.faults.node_reset_due(self.node.sim_time_s()) {
            let boot = self.node.power_reset(now, &reset);
            self.faults
                .handle(now, self.node.sim_time_s(), boot.frames(), &mut self.wire);
        }
        while let Some(change) = self.faults.rig_change_due(self.node.sim_time_s()) {
            self.node.change_rig(&change);
        }
        for frame in &self.wire {
            self.io.write(frame);
        }
        if let (Some(rec), Some(sample)) = (self.recorder.as_mut(), out.sample) {
            rec.write(&sample).context("writing the record file")?;
        }
        Ok(())
    }

    /// Flushes the record and logs what was counted.
    fn finish(mut self) -> Result<()> {
        if let Some(rec) = self.recorder.as_mut() {
            rec.flush().context("writing the record file")?;
            tracing::info!(rows = rec.rows(), "record file written");
        }
        let c = self.node.counters();
        let s = self.io.counters;
        let f = self.faults.counters();
        tracing::info!(
            syncs = c.syncs,
            commands = c.commands,
            command_counter_mismatches = c.command_counter_mismatches,
            wrong_length = c.wrong_length,
            unknown_id = c.unknown_id,
            malformed = c.malformed,
            ignored = c.ignored,
            timeouts = c.timeouts,
            rx_frames = s.rx_frames,
            tx_frames = s.tx_frames,
            tx_dropped = s.tx_dropped,
            tx_errors = s.tx_errors,
            fault_dropped = f.dropped,
            fault_silenced = f.silenced,
            fault_delayed = f.delayed,
            fault_corrupted = f.corrupted,
            fault_error_frames = f.error_frames,
            error_frames_as_emcy = s.error_frames_as_emcy,
            "hil-sim stopped"
        );
        Ok(())
    }
}
