//! [`Bus`] over a Linux SocketCAN raw socket.
//!
//! Set up once, before the loop: the socket made first (so that a kernel
//! without SocketCAN is told apart from a missing interface), then bound;
//! non-blocking, close-on-exec, kernel receive
//! filters for exactly the ids servod consumes, error frames of every
//! class on (`CAN_RAW_ERR_FILTER` = `CAN_ERR_MASK`), `SO_RXQ_OVFL` on. In
//! the loop: `write` (ENOBUFS, a full txqueue, is a dropped frame to count,
//! not a reason to spin) and `recvmsg` until `WouldBlock` (the socketcan
//! crate's read gives no ancillary data; `SO_RXQ_OVFL`'s drop count comes
//! as one), then `ppoll` with a nanosecond timeout (`read_frame_timeout`
//! would round to milliseconds).
//!
//! With `can.fd` the socket takes CAN FD frames too (`CAN_RAW_FD_FRAMES`;
//! the interface's MTU must be 72): it reads `struct canfd_frame` (72 bytes;
//! a classic frame still arrives as 16) and writes the control cycle's
//! frames (`Codec::sent_as_fd`) as FD frames with bit-rate switching, the
//! rest as classic frames.

use std::os::fd::AsRawFd;

use anyhow::{Context, Result};
use embedded_can::Frame as _;
use firmware_model::protocol::{Codec, Frame, NodeIds, MAX_DATA_LEN};
use socketcan::{CanAddr, CanFilter, CanFrame, CanSocket, Socket, SocketOptions};

use crate::run::bus::{Bus, RxFrame, RxKind, SendOutcome};
use crate::run::rt_sys::{self, Nanos};

/// A raw CAN socket bound to one interface.
pub struct SocketCanBus {
    socket: CanSocket,
    /// `can.fd`: FD frames on, the cycle's frames sent as FD.
    fd: bool,
    codec: Codec,
    /// The kernel's count of frames dropped from our receive queue, as the
    /// last `SO_RXQ_OVFL` message said.
    rx_dropped: u32,
    iface: String,
}

/// `struct canfd_frame` of `linux/can.h` (`CANFD_MTU`, 72 bytes); a
/// classic `struct can_frame` (`CAN_MTU`, 16 bytes) is its first 16 bytes
/// (`flags` is then `pad`, `res1` is `len8_dlc`).
#[repr(C)]
struct RawCanFdFrame {
    can_id: u32,
    len: u8,
    flags: u8,
    res0: u8,
    res1: u8,
    data: [u8; MAX_DATA_LEN],
}

/// `CAN_MTU`: the size of a classic `struct can_frame`.
const CAN_MTU: usize = 16;
/// `CANFD_BRS` of `linux/can.h`: bit-rate switch.
const CANFD_BRS: u8 = 0x01;
/// `CANFD_FDF` of `linux/can.h`: the frame is an FD frame.
const CANFD_FDF: u8 = 0x04;
/// `CAN_RAW_FD_FRAMES` of `linux/can/raw.h`.
const CAN_RAW_FD_FRAMES: libc::c_int = 5;

/// Turns on `CAN_RAW_FD_FRAMES`: the socket reads and writes FD frames.
fn enable_fd_frames(socket: &CanSocket) -> std::io::Result<()> {
    let one: libc::c_int = 1;
    // SAFETY: the fd is an open socket owned by `socket`; the option value
    // points at a live c_int and its length is that of a c_int.
    let r = unsafe {
        libc::setsockopt(
            socket.as_raw_fd(),
            libc::SOL_CAN_RAW,
            CAN_RAW_FD_FRAMES,
            (&one as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    if r < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Room for the `SO_RXQ_OVFL` control message (a `u32`), aligned for
/// `cmsghdr`.
#[repr(C, align(8))]
struct ControlBuffer([u8; 64]);

const CAN_EFF_FLAG: u32 = 0x8000_0000;
const CAN_RTR_FLAG: u32 = 0x4000_0000;
const CAN_ERR_FLAG: u32 = 0x2000_0000;

/// Turns on `SO_RXQ_OVFL`: each frame read after a drop carries the
/// socket's drop count.
fn enable_rx_overflow_count(socket: &CanSocket) -> std::io::Result<()> {
    let one: libc::c_int = 1;
    // SAFETY: the fd is an open socket owned by `socket`; the option value
    // points at a live c_int and its length is that of a c_int.
    let r = unsafe {
        libc::setsockopt(
            socket.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_RXQ_OVFL,
            (&one as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    if r < 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// One `recvmsg` of a classic or (on an FD socket) an FD frame; `dropped`
/// takes the drop count of an `SO_RXQ_OVFL` message. No allocation.
fn recv_frame(fd: std::os::fd::RawFd, dropped: &mut u32) -> std::io::Result<RxFrame> {
    let mut frame = RawCanFdFrame {
        can_id: 0,
        len: 0,
        flags: 0,
        res0: 0,
        res1: 0,
        data: [0; MAX_DATA_LEN],
    };
    let mut control = ControlBuffer([0; 64]);
    let mut iov = libc::iovec {
        iov_base: (&mut frame as *mut RawCanFdFrame).cast(),
        iov_len: std::mem::size_of::<RawCanFdFrame>(),
    };
    // SAFETY: an all-zero msghdr is valid (no name, no buffers); the
    // fields set below point at live locals that outlive the call.
    let mut msg: libc::msghdr = unsafe { std::mem::zeroed() };
    msg.msg_iov = &mut iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control.0.as_mut_ptr().cast();
    msg.msg_controllen = control.0.len() as _;
    // SAFETY: `msg` describes one iovec over `frame` (its exact size) and
    // the control buffer (its exact size); the kernel writes within them.
    let n = unsafe { libc::recvmsg(fd, &mut msg, 0) };
    if n < 0 {
        return Err(std::io::Error::last_os_error());
    }
    let n = n as usize;
    if n != CAN_MTU && n != std::mem::size_of::<RawCanFdFrame>() {
        return Err(std::io::ErrorKind::InvalidData.into());
    }
    let max_len = if n == CAN_MTU { 8 } else { MAX_DATA_LEN };
    // SAFETY: `msg` was filled by recvmsg: CMSG_FIRSTHDR/NXTHDR walk the
    // control messages within `msg_controllen` of `control`, and the data
    // read is a u32 only where the message is long enough to hold one.
    unsafe {
        let mut cmsg = libc::CMSG_FIRSTHDR(&msg);
        while !cmsg.is_null() {
            let header = &*cmsg;
            let wanted = libc::CMSG_LEN(std::mem::size_of::<u32>() as u32) as usize;
            if header.cmsg_level == libc::SOL_SOCKET
                && header.cmsg_type == libc::SO_RXQ_OVFL
                && header.cmsg_len as usize >= wanted
            {
                *dropped = std::ptr::read_unaligned(libc::CMSG_DATA(cmsg).cast::<u32>());
            }
            cmsg = libc::CMSG_NXTHDR(&msg, cmsg);
        }
    }
    let id_word = frame.can_id;
    let kind = if id_word & CAN_ERR_FLAG != 0 {
        RxKind::Error
    } else if id_word & (CAN_EFF_FLAG | CAN_RTR_FLAG) != 0 {
        RxKind::Foreign
    } else {
        RxKind::Data
    };
    let _ = (frame.flags, frame.res0, frame.res1);
    let len = usize::from(frame.len).min(max_len);
    let mut data = [0u8; MAX_DATA_LEN];
    data[..len].copy_from_slice(&frame.data[..len]);
    let len = len as u8;
    Ok(RxFrame {
        id: if kind == RxKind::Data {
            (id_word & 0x7FF) as u16
        } else {
            0
        },
        id_word,
        len,
        data,
        kind,
    })
}

impl SocketCanBus {
    /// Opens `iface` with filters for the frames addressed to servod; with
    /// `fd` (`can.fd`) for CAN FD frames too.
    pub fn open(iface: &str, nodes: &NodeIds, fd: bool) -> Result<Self> {
        let socket = open_raw(iface)?;
        if fd {
            enable_fd_frames(&socket).with_context(|| {
                format!("enabling CAN FD frames on {iface} (CAN_RAW_FD_FRAMES)")
            })?;
            check_fd_mtu(iface)?;
        }
        socket
            .set_nonblocking(true)
            .context("setting the CAN socket non-blocking")?;
        let sdo_mask = 0x7FF;
        let mut filters = Vec::new();
        for node in [nodes.valve(), nodes.sensor()] {
            let node = u32::from(node);
            filters.push(CanFilter::new(0x180 + node, sdo_mask)); // TPDO1
            filters.push(CanFilter::new(0x280 + node, sdo_mask)); // TPDO2
            filters.push(CanFilter::new(0x380 + node, sdo_mask)); // TPDO3 (FD)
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
        // CAN_ERR_MASK: every class of linux/can/error.h.
        socket
            .set_error_filter_accept_all()
            .context("enabling CAN error frames")?;
        enable_rx_overflow_count(&socket).context("enabling SO_RXQ_OVFL on the CAN socket")?;
        Ok(SocketCanBus {
            socket,
            fd,
            codec: Codec::new(*nodes),
            rx_dropped: 0,
            iface: iface.to_owned(),
        })
    }

    /// A socket that receives everything (for injected-frame counting and
    /// tests).
    pub fn open_unfiltered(iface: &str) -> Result<Self> {
        let socket = open_raw(iface)?;
        socket.set_nonblocking(true)?;
        socket.set_error_filter_accept_all()?;
        enable_rx_overflow_count(&socket)?;
        Ok(SocketCanBus {
            socket,
            fd: false,
            codec: Codec::default(),
            rx_dropped: 0,
            iface: iface.to_owned(),
        })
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

/// Refuses an interface whose MTU cannot carry CAN FD frames (a classic
/// vcan has MTU 16; CAN FD needs 72).
fn check_fd_mtu(iface: &str) -> Result<()> {
    let path = format!("/sys/class/net/{iface}/mtu");
    let Ok(text) = std::fs::read_to_string(&path) else {
        // No sysfs entry to read: the first FD write will tell.
        return Ok(());
    };
    let mtu: usize = text.trim().parse().unwrap_or(0);
    if mtu < std::mem::size_of::<RawCanFdFrame>() {
        anyhow::bail!(
            "`can.fd = true` but {iface} has MTU {mtu}: CAN FD needs 72 \
             (`ip link set {iface} mtu 72` on a vcan; `ip link set {iface} type can ... fd on` on hardware)"
        );
    }
    Ok(())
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

impl SocketCanBus {
    /// `frame` as a CAN FD frame with bit-rate switching: one `write` of a
    /// `struct canfd_frame`. No allocation.
    fn send_fd(&mut self, frame: &Frame) -> SendOutcome {
        let mut raw = RawCanFdFrame {
            can_id: u32::from(frame.id()),
            len: frame.len(),
            flags: CANFD_BRS | CANFD_FDF,
            res0: 0,
            res1: 0,
            data: [0; MAX_DATA_LEN],
        };
        raw.data[..frame.data().len()].copy_from_slice(frame.data());
        let size = std::mem::size_of::<RawCanFdFrame>();
        // SAFETY: the fd is an open socket owned by `self.socket`; the
        // buffer is `raw`, a live repr(C) struct of exactly `size` bytes.
        let n = unsafe {
            libc::write(
                self.socket.as_raw_fd(),
                (&raw as *const RawCanFdFrame).cast(),
                size,
            )
        };
        if n == size as isize {
            SendOutcome::Sent
        } else {
            SendOutcome::Dropped
        }
    }
}

impl Bus for SocketCanBus {
    fn send(&mut self, frame: &Frame) -> SendOutcome {
        if self.fd && self.codec.sent_as_fd(frame) {
            return self.send_fd(frame);
        }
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
            match recv_frame(self.socket.as_raw_fd(), &mut self.rx_dropped) {
                Ok(frame) => return Some(frame),
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    if !rt_sys::wait_readable(self.socket.as_raw_fd(), deadline_ns) {
                        return None;
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) if e.kind() == std::io::ErrorKind::InvalidData => continue,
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

    fn rx_dropped(&self) -> u32 {
        self.rx_dropped
    }

    fn iface(&self) -> &str {
        &self.iface
    }

    fn can_interface(&self) -> Option<&str> {
        Some(&self.iface)
    }
}
