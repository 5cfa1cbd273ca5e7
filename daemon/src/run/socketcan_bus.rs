//! [`Bus`] over a Linux SocketCAN raw socket.
//!
//! Set up once, before the loop: the socket made first (so that a kernel
//! without SocketCAN is told apart from a missing interface), then bound;
//! non-blocking, close-on-exec, kernel receive
//! filters for exactly the ids servod consumes, error frames on. In the
//! loop: `write` (ENOBUFS, a full txqueue, is a dropped frame to count, not
//! a reason to spin) and `read` until `WouldBlock`, then `ppoll` with a
//! nanosecond timeout (`read_frame_timeout` would round to milliseconds).

use std::os::fd::AsRawFd;

use anyhow::{Context, Result};
use embedded_can::Frame as _;
use firmware_model::protocol::{Frame, NodeIds};
use socketcan::{CanAddr, CanFilter, CanFrame, CanSocket, Socket, SocketOptions};

use crate::run::bus::{Bus, RxFrame, RxKind, SendOutcome};
use crate::run::rt_sys::{self, Nanos};

/// A raw CAN socket bound to one interface.
pub struct SocketCanBus {
    socket: CanSocket,
}

impl SocketCanBus {
    /// Opens `iface` with filters for the frames addressed to servod.
    pub fn open(iface: &str, nodes: &NodeIds) -> Result<Self> {
        let socket = open_raw(iface)?;
        socket
            .set_nonblocking(true)
            .context("setting the CAN socket non-blocking")?;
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
        let socket = open_raw(iface)?;
        socket.set_nonblocking(true)?;
        socket.set_error_filter_accept_all()?;
        Ok(SocketCanBus { socket })
    }
}

/// A raw CAN socket bound to `iface`, close-on-exec. The socket is made
/// before the name is looked up, so that a kernel without SocketCAN
/// (EAFNOSUPPORT) is told apart from a missing interface (ENODEV).
pub(crate) fn open_raw(iface: &str) -> Result<CanSocket> {
    // socket2 sets SOCK_CLOEXEC on the new socket (Linux).
    let socket = socket2::Socket::new(
        socket2::Domain::from(libc::AF_CAN),
        socket2::Type::RAW,
        Some(socket2::Protocol::from(libc::CAN_RAW)),
    )
    .map_err(|e| {
        let err = anyhow::Error::new(e);
        if is_no_can_kernel(&err) {
            err.context(NO_CAN_KERNEL)
        } else {
            err.context("creating a CAN socket (socket(AF_CAN, SOCK_RAW, CAN_RAW))")
        }
    })?;
    let addr = CanAddr::from_iface(iface).with_context(|| {
        format!(
            "no CAN interface named {iface} (`ip link show` lists them; for a virtual bus: \
             `ip link add dev {iface} type vcan && ip link set up {iface}`)"
        )
    })?;
    socket
        .bind(&addr.into_sock_addr())
        .with_context(|| format!("binding the CAN socket to {iface}"))?;
    Ok(CanSocket::from(std::os::fd::OwnedFd::from(socket)))
}

/// What to say when the kernel has no SocketCAN.
const NO_CAN_KERNEL: &str =
    "this kernel has no SocketCAN (socket(AF_CAN) fails with EAFNOSUPPORT): \
     load it with `modprobe can can_raw vcan` (a kernel built with CONFIG_CAN), \
     or run servod on vcan in the VM of tests/vm (tests/vm/run-on-vcan, see tests/vm/README.md)";

/// Whether `e` is the "address family not supported" of a kernel without
/// SocketCAN.
fn is_no_can_kernel(e: &anyhow::Error) -> bool {
    e.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .and_then(std::io::Error::raw_os_error)
            == Some(libc::EAFNOSUPPORT)
    })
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
