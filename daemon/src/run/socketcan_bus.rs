//! [`Bus`] over a Linux SocketCAN raw socket.
//!
//! Set up once, before the loop: non-blocking, close-on-exec, kernel receive
//! filters for exactly the ids servod consumes, error frames on. In the
//! loop: `write` (ENOBUFS, a full txqueue, is a dropped frame to count, not
//! a reason to spin) and `read` until `WouldBlock`, then `ppoll` with a
//! nanosecond timeout (`read_frame_timeout` would round to milliseconds).

use std::os::fd::AsRawFd;

use anyhow::{Context, Result};
use embedded_can::Frame as _;
use firmware_model::protocol::{Frame, NodeIds};
use socketcan::{CanFilter, CanFrame, CanSocket, Socket, SocketOptions};

use crate::run::bus::{Bus, RxFrame, RxKind, SendOutcome};
use crate::run::rt_sys::{self, Nanos};

/// A raw CAN socket bound to one interface.
pub struct SocketCanBus {
    socket: CanSocket,
}

impl SocketCanBus {
    /// Opens `iface` with filters for the frames addressed to servod.
    pub fn open(iface: &str, nodes: &NodeIds) -> Result<Self> {
        let socket = CanSocket::open(iface).with_context(|| {
            format!(
                "opening CAN interface {iface} (is it up? `ip link set {iface} up`; on a machine without CAN see tests/vm/README.md)"
            )
        })?;
        socket
            .set_nonblocking(true)
            .context("setting the CAN socket non-blocking")?;
        set_cloexec(socket.as_raw_fd()).context("setting FD_CLOEXEC on the CAN socket")?;
        let sdo_mask = 0x7FF;
        let mut filters = Vec::new();
        for node in [nodes.valve(), nodes.sensor()] {
            let node = u32::from(node);
            filters.push(CanFilter::new(0x180 + node, sdo_mask)); // TPDO1
            filters.push(CanFilter::new(0x280 + node, sdo_mask)); // TPDO2
            filters.push(CanFilter::new(0x080 + node, sdo_mask)); // EMCY
            filters.push(CanFilter::new(0x700 + node, sdo_mask)); // heartbeat
        }
        filters.push(CanFilter::new(
            0x300 + u32::from(nodes.controller()),
            sdo_mask,
        )); // RPDO2 setpoint
        filters.push(CanFilter::new(0x080, sdo_mask)); // another SYNC producer: counted
        socket
            .set_filters(&filters)
            .context("setting CAN receive filters")?;
        socket
            .set_error_filter_accept_all()
            .context("enabling CAN error frames")?;
        Ok(SocketCanBus { socket })
    }

    /// A socket that receives everything (for injected-frame counting and
    /// tests).
    pub fn open_unfiltered(iface: &str) -> Result<Self> {
        let socket =
            CanSocket::open(iface).with_context(|| format!("opening CAN interface {iface}"))?;
        socket.set_nonblocking(true)?;
        set_cloexec(socket.as_raw_fd())?;
        socket.set_error_filter_accept_all()?;
        Ok(SocketCanBus { socket })
    }
}

fn set_cloexec(fd: i32) -> std::io::Result<()> {
    // SAFETY: fcntl on a descriptor we own, with integer arguments.
    let flags = unsafe { libc::fcntl(fd, libc::F_GETFD) };
    if flags < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: as above.
    if unsafe { libc::fcntl(fd, libc::F_SETFD, flags | libc::FD_CLOEXEC) } < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

impl Bus for SocketCanBus {
    fn send(&mut self, frame: &Frame) -> SendOutcome {
        let Some(id) = socketcan::StandardId::new(frame.id()) else {
            return SendOutcome::Dropped;
        };
        let Some(out) = CanFrame::new(id, frame.data()) else {
            return SendOutcome::Dropped;
        };
        match self.socket.write_frame(&out) {
            Ok(()) => SendOutcome::Sent,
            Err(_) => SendOutcome::Dropped,
        }
    }

    fn recv_until(&mut self, deadline_ns: Nanos) -> Option<RxFrame> {
        loop {
            match self.socket.read_frame() {
                Ok(frame) => return Some(convert(&frame)),
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    if !rt_sys::wait_readable(self.socket.as_raw_fd(), deadline_ns) {
                        return None;
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(_) => {
                    // A read error other than "nothing there" (e.g. the
                    // interface went down): wait out the window, the
                    // supervisor's feedback timeout handles the rest.
                    rt_sys::sleep_until(deadline_ns);
                    return None;
                }
            }
        }
    }
}

fn convert(frame: &CanFrame) -> RxFrame {
    let mut data = [0u8; 8];
    let bytes = frame.data();
    let n = bytes.len().min(8);
    data[..n].copy_from_slice(&bytes[..n]);
    let (id, kind) = match frame {
        CanFrame::Error(_) => (0, RxKind::Error),
        CanFrame::Remote(_) => (0, RxKind::Foreign),
        CanFrame::Data(_) => match frame.id() {
            socketcan::Id::Standard(s) => (s.as_raw(), RxKind::Data),
            socketcan::Id::Extended(_) => (0, RxKind::Foreign),
        },
    };
    RxFrame {
        id,
        len: n as u8,
        data,
        kind,
    }
}
