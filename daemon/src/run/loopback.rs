//! An in-process [`Bus`] whose other end is firmware-model's plant on its
//! own thread, answering each SYNC as the valve and sensor nodes would.
//! Used by `servod bench loop` and by tests of the real-time cycle on
//! machines without CAN. The simulated rig advances one nominal period per
//! SYNC (deterministic, like `hil-sim --clock sync`).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use firmware_model::plant::{Inputs, Plant};
use firmware_model::protocol::{
    ActuatorPosition, Codec, ControlWord, Frame, Message, NodeIds, StatusWord, ValvePressures,
    ValveStatus,
};
use firmware_model::rig_file::RigFile;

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
    from_rig: rtrb::Consumer<Frame>,
    rig_bell: Arc<Doorbell>,
    own_bell: Arc<Doorbell>,
}

/// The simulated rig's thread; stops when dropped.
pub struct SimulatedRig {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Drop for SimulatedRig {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Builds the two ends; the rig thread starts at once.
pub fn pair(
    rig: RigFile,
    nodes: NodeIds,
    period_s: f64,
) -> anyhow::Result<(LoopbackBus, SimulatedRig)> {
    let (to_rig, mut rig_rx) = rtrb::RingBuffer::<Frame>::new(256);
    let (mut rig_tx, from_rig) = rtrb::RingBuffer::<Frame>::new(256);
    let mut plant = Plant::try_from(&rig).map_err(|e| anyhow::anyhow!("{e}"))?;
    let stop = Arc::new(AtomicBool::new(false));
    let stop_rig = stop.clone();
    let rig_bell = Arc::new(Doorbell::new()?);
    let own_bell = Arc::new(Doorbell::new()?);
    let (rig_bell_rig, own_bell_rig) = (rig_bell.clone(), own_bell.clone());
    let thread = std::thread::Builder::new()
        .name("sim-rig".into())
        .spawn(move || {
            let codec = Codec::new(nodes);
            let mut inputs = Inputs::DISABLED;
            while !stop_rig.load(Ordering::Relaxed) {
                let Ok(frame) = rig_rx.pop() else {
                    rig_bell_rig.wait(rt_sys::now_ns() + 10_000_000);
                    continue;
                };
                match codec.parse(frame.id(), frame.data()) {
                    Ok(Message::Sync(s)) => {
                        let out = plant.step(period_s, &inputs);
                        let m = out.measured;
                        let status = if inputs.enabled {
                            StatusWord::ENABLED | StatusWord::READY
                        } else {
                            StatusWord::READY
                        };
                        let answers = [
                            Message::ValveStatus(ValveStatus {
                                status_word: StatusWord(status),
                                spool_position_m: m.spool_m,
                                sync_counter: s.counter,
                            }),
                            Message::ActuatorPosition(ActuatorPosition {
                                position_m: m.piston_position_m,
                                sync_counter: s.counter,
                            }),
                            Message::ValvePressures(ValvePressures {
                                supply_pressure_pa: m.supply_pressure_pa.clamp(0.0, 65.0e6),
                                pressure_a_pa: m.pressure_a_pa.clamp(0.0, 65.0e6),
                                pressure_b_pa: m.pressure_b_pa.clamp(0.0, 65.0e6),
                            }),
                        ];
                        for a in answers {
                            if let Ok(f) = codec.emit(&a) {
                                let _ = rig_tx.push(f);
                            }
                        }
                        own_bell_rig.ring();
                    }
                    Ok(Message::ValveCommand(c)) => {
                        inputs = Inputs {
                            current_a: c.current_setpoint_a,
                            enabled: c.control_word.contains(ControlWord::ENABLE),
                            spool_override_m: None,
                        };
                    }
                    _ => {}
                }
            }
        })?;
    Ok((
        LoopbackBus {
            to_rig,
            from_rig,
            rig_bell,
            own_bell,
        },
        SimulatedRig {
            stop,
            thread: Some(thread),
        },
    ))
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
            if let Ok(f) = self.from_rig.pop() {
                let mut data = [0u8; 8];
                data[..f.data().len()].copy_from_slice(f.data());
                return Some(RxFrame {
                    id: f.id(),
                    len: f.len(),
                    data,
                    kind: RxKind::Data,
                });
            }
            if !self.own_bell.wait(deadline_ns) && self.from_rig.is_empty() {
                return None;
            }
        }
    }
}
