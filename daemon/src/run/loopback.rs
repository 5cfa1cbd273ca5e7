//! An in-process [`Bus`] whose other end is hil-sim's real valve and
//! sensor node (`hil_sim::node::Node`: control word, receive timeout, LIMIT
//! bit, latched-fault reset, range clamps) on its own thread, so that
//! `servod bench loop` and the tests of the real-time cycle run on machines
//! without CAN. The node runs on `--clock sync` (one nominal period per
//! SYNC: deterministic physics); its heartbeats follow the thread's wall
//! clock, as on a real bus. [`pair_with_faults`] puts hil-sim's real
//! `FaultLayer` behind the node, as hil-sim's shell does: its error frames
//! reach the loop as a socket's would.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::Context;
use firmware_model::protocol::{Frame, NodeIds, MAX_DATA_LEN};
use firmware_model::rig_file::RigFile;
use hil_sim::fault_config::FaultConfig;
use hil_sim::faults::{FaultLayer, WireFrame};
use hil_sim::node::{Clock, Node, NodeConfig, Output};

use crate::run::bus::{Bus, RxFrame, RxKind, SendOutcome};
use crate::run::rt_sys::{self, Nanos};

/// An eventfd that wakes the other side, like a socket becoming readable.
struct Doorbell(std::os::fd::OwnedFd);

impl Doorbell {
    fn new() -> std::io::Result<Doorbell> {
        // SAFETY: eventfd with flag arguments; the result is checked.
        let fd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
        if fd < 0 {
            return Err(std::io::Error::last_os_error());
        }
        // SAFETY: `fd` is a fresh descriptor that nothing else owns.
        Ok(Doorbell(unsafe { std::os::fd::FromRawFd::from_raw_fd(fd) }))
    }

    fn ring(&self) {
        let one: u64 = 1;
        // SAFETY: writes 8 bytes from a valid u64 to our eventfd.
        unsafe {
            libc::write(
                std::os::fd::AsRawFd::as_raw_fd(&self.0),
                (&one as *const u64).cast(),
                8,
            )
        };
    }

    fn clear(&self) {
        let mut count: u64 = 0;
        // SAFETY: reads 8 bytes into a valid u64 from our non-blocking eventfd.
        unsafe {
            libc::read(
                std::os::fd::AsRawFd::as_raw_fd(&self.0),
                (&mut count as *mut u64).cast(),
                8,
            )
        };
    }

    /// Waits until rung or `deadline_ns`; clears it.
    fn wait(&self, deadline_ns: Nanos) -> bool {
        let rung = rt_sys::wait_readable(std::os::fd::AsRawFd::as_raw_fd(&self.0), deadline_ns);
        if rung {
            self.clear();
        }
        rung
    }
}

/// The controller's end of the loopback.
pub struct LoopbackBus {
    to_rig: rtrb::Producer<Frame>,
    from_rig: rtrb::Consumer<WireFrame>,
    rig_bell: Arc<Doorbell>,
    own_bell: Arc<Doorbell>,
}

/// The simulated rig's thread; stops when dropped.
pub struct SimulatedRig {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    thread_id: libc::pid_t,
}

impl SimulatedRig {
    /// Puts the rig's thread under SCHED_FIFO one below the loop's
    /// `priority` (as a real valve's electronics answer at once); whether
    /// that worked (a warning when not).
    pub fn raise_below(&self, priority: i32) -> bool {
        let param = libc::sched_param {
            sched_priority: (priority - 1).max(1),
        };
        // SAFETY: `param` is a valid sched_param and `thread_id` this
        // process's rig thread, alive until `self` is dropped.
        if unsafe { libc::sched_setscheduler(self.thread_id, libc::SCHED_FIFO, &param) } == 0 {
            return true;
        }
        tracing::warn!(
            "the simulated rig's thread stays under the normal scheduler ({}); \
             on a loaded machine its answers may miss the receive window",
            std::io::Error::last_os_error()
        );
        false
    }
}

impl Drop for SimulatedRig {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Longest wait of the rig's thread, so that a stop is seen.
const MAX_WAIT_NS: Nanos = 10_000_000;

/// Builds the two ends; the rig thread starts at once.
pub fn pair(
    rig: RigFile,
    nodes: NodeIds,
    period_s: f64,
) -> anyhow::Result<(LoopbackBus, SimulatedRig)> {
    pair_with_faults(rig, nodes, period_s, FaultConfig::NONE)
}

/// [`pair`] with the nodes in CAN FD mode when `fd` (servod's `can.fd`):
/// they answer with `valve_feedback_fd` and take `valve_command_fd`.
pub fn pair_in_mode(
    rig: RigFile,
    nodes: NodeIds,
    period_s: f64,
    fd: bool,
) -> anyhow::Result<(LoopbackBus, SimulatedRig)> {
    pair_with(rig, nodes, period_s, FaultConfig::NONE, fd)
}

/// [`pair`] with hil-sim's fault layer (`faults`, which must be valid)
/// between the node and the loop.
pub fn pair_with_faults(
    rig: RigFile,
    nodes: NodeIds,
    period_s: f64,
    faults: FaultConfig,
) -> anyhow::Result<(LoopbackBus, SimulatedRig)> {
    pair_with(rig, nodes, period_s, faults, false)
}

fn pair_with(
    rig: RigFile,
    nodes: NodeIds,
    period_s: f64,
    faults: FaultConfig,
    fd: bool,
) -> anyhow::Result<(LoopbackBus, SimulatedRig)> {
    let (to_rig, rig_rx) = rtrb::RingBuffer::<Frame>::new(256);
    let (rig_tx, from_rig) = rtrb::RingBuffer::<WireFrame>::new(256);
    let config = NodeConfig {
        nodes,
        clock: Clock::Sync { period_s },
        fd,
        ..NodeConfig::default()
    };
    let node = Node::new(config, &rig, Duration::ZERO)
        .context("building the simulated valve and sensor nodes")?;
    let stop = Arc::new(AtomicBool::new(false));
    let rig_bell = Arc::new(Doorbell::new()?);
    let own_bell = Arc::new(Doorbell::new()?);
    let (tid_tx, tid_rx) = std::sync::mpsc::sync_channel(1);
    let mut thread = RigThread {
        node,
        faults: FaultLayer::new(faults, nodes),
        wire: Vec::with_capacity(64),
        rx: rig_rx,
        tx: rig_tx,
        bell: rig_bell.clone(),
        controller_bell: own_bell.clone(),
        stop: stop.clone(),
    };
    let handle = std::thread::Builder::new()
        .name("sim-rig".into())
        .spawn(move || {
            // SAFETY: gettid has no preconditions and cannot fail.
            let _ = tid_tx.send(unsafe { libc::gettid() });
            thread.run();
        })?;
    let thread_id = tid_rx
        .recv()
        .context("the simulated rig's thread ended before it started")?;
    Ok((
        LoopbackBus {
            to_rig,
            from_rig,
            rig_bell,
            own_bell,
        },
        SimulatedRig {
            stop,
            thread: Some(handle),
            thread_id,
        },
    ))
}

/// The rig's thread: the node, fed from one ring, answering into the other.
struct RigThread {
    node: Node,
    faults: FaultLayer,
    wire: Vec<WireFrame>,
    rx: rtrb::Consumer<Frame>,
    tx: rtrb::Producer<WireFrame>,
    bell: Arc<Doorbell>,
    controller_bell: Arc<Doorbell>,
    stop: Arc<AtomicBool>,
}

impl RigThread {
    fn run(&mut self) {
        let start_ns = rt_sys::now_ns();
        let elapsed = |now_ns: Nanos| Duration::from_nanos(now_ns.saturating_sub(start_ns));
        while !self.stop.load(Ordering::Relaxed) {
            let now = elapsed(rt_sys::now_ns());
            let deadline = match self.faults.poll_timeout() {
                Some(t) => t.min(self.node.poll_timeout()),
                None => self.node.poll_timeout(),
            };
            if now >= deadline {
                let out = self.node.on_tick(now);
                self.send(now, &out);
            }
            while let Ok(frame) = self.rx.pop() {
                let now = elapsed(rt_sys::now_ns());
                let out = self.node.on_frame(now, &frame);
                self.send(now, &out);
            }
            let due = deadline.saturating_sub(now);
            let wait_ns =
                Nanos::try_from(due.as_nanos()).map_or(MAX_WAIT_NS, |d| d.min(MAX_WAIT_NS));
            self.bell.wait(rt_sys::now_ns() + wait_ns);
        }
    }

    fn send(&mut self, now: Duration, out: &Output) {
        self.wire.clear();
        self.faults
            .handle(now, self.node.sim_time_s(), out.frames(), &mut self.wire);
        if self.wire.is_empty() {
            return;
        }
        for frame in self.wire.drain(..) {
            // A full ring is a frame lost on the bus: the controller counts
            // the missing feedback.
            let _ = self.tx.push(frame);
        }
        self.controller_bell.ring();
    }
}

impl Bus for LoopbackBus {
    fn send(&mut self, frame: &Frame) -> SendOutcome {
        match self.to_rig.push(*frame) {
            Ok(()) => {
                self.rig_bell.ring();
                SendOutcome::Sent
            }
            Err(_) => SendOutcome::Dropped,
        }
    }

    fn recv_until(&mut self, deadline_ns: Nanos) -> Option<RxFrame> {
        loop {
            match self.from_rig.pop() {
                Ok(WireFrame::Data(f)) => {
                    let mut data = [0u8; MAX_DATA_LEN];
                    data[..f.data().len()].copy_from_slice(f.data());
                    return Some(RxFrame {
                        id: f.id(),
                        id_word: u32::from(f.id()),
                        len: f.len(),
                        data,
                        kind: RxKind::Data,
                    });
                }
                Ok(WireFrame::Error(e)) => {
                    let mut data = [0u8; MAX_DATA_LEN];
                    data[..8].copy_from_slice(&e.data);
                    return Some(RxFrame {
                        id: 0,
                        id_word: e.id_word(),
                        len: 8,
                        data,
                        kind: RxKind::Error,
                    });
                }
                Err(_) => {}
            }
            if !self.own_bell.wait(deadline_ns) && self.from_rig.is_empty() {
                return None;
            }
        }
    }
}
