//! The CAN interface as the kernel describes it (rtnetlink `RTM_GETLINK`,
//! what `ip -details -statistics link show IFACE` prints): the link kind,
//! and for a real CAN controller (kind `can`) its state, bit rate,
//! `restart-ms`, error counters and the device's error statistics.
//!
//! At start `servod run` reads it once ([`check`]): on real hardware it
//! refuses a bit rate other than `can.bitrate_bps` and warns when
//! `restart-ms` is 0 (no automatic bus-off recovery: the networkd file
//! sets it); on `vcan` (and any kind without a controller) there is nothing
//! of the sort, and it says so once. The supervisor reads the error
//! counters again for systemd's STATUS= line ([`query`]).
//!
//! Read with one `AF_NETLINK` socket per call, off the real-time thread.
//! The attribute numbers and struct layouts are those of
//! `linux/if_link.h` and `linux/can/netlink.h` (a test reads the header).

use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};

use anyhow::{bail, Context, Result};
use tracing::{info, warn};

/// `IFLA_OPERSTATE` (u8, RFC 2863: 6 = up).
const IFLA_OPERSTATE: u16 = 16;
/// `IFLA_LINKINFO` (nested).
const IFLA_LINKINFO: u16 = 18;
/// `IFLA_INFO_KIND` (string) in `IFLA_LINKINFO`.
const IFLA_INFO_KIND: u16 = 1;
/// `IFLA_INFO_DATA` (nested, the kind's own) in `IFLA_LINKINFO`.
const IFLA_INFO_DATA: u16 = 2;
/// `IFLA_INFO_XSTATS` (the kind's statistics) in `IFLA_LINKINFO`.
const IFLA_INFO_XSTATS: u16 = 3;
/// `IFLA_CAN_BITTIMING` (`struct can_bittiming`, bitrate first).
const IFLA_CAN_BITTIMING: u16 = 1;
/// `IFLA_CAN_STATE` (u32, `enum can_state`).
const IFLA_CAN_STATE: u16 = 4;
/// `IFLA_CAN_RESTART_MS` (u32).
const IFLA_CAN_RESTART_MS: u16 = 6;
/// `IFLA_CAN_BERR_COUNTER` (`struct can_berr_counter`: u16 tx, u16 rx).
const IFLA_CAN_BERR_COUNTER: u16 = 8;
/// `NLA_F_NESTED | NLA_F_NET_BYTEORDER`: flag bits of an attribute's type.
const NLA_TYPE_MASK: u16 = !(0x8000 | 0x4000);

/// `enum can_state` of `linux/can/netlink.h`, in order.
const CAN_STATES: [&str; 6] = [
    "error_active",
    "warning",
    "error_passive",
    "bus_off",
    "stopped",
    "sleeping",
];

/// `struct can_device_stats`: what the controller's driver counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct DeviceStats {
    /// Bus errors.
    pub bus_error: u32,
    /// Changes to the warning state.
    pub error_warning: u32,
    /// Changes to the error-passive state.
    pub error_passive: u32,
    /// Changes to bus off.
    pub bus_off: u32,
    /// Arbitrations lost.
    pub arbitration_lost: u32,
    /// Restarts (bus-on after bus off).
    pub restarts: u32,
}

/// What the kernel says of one interface.
#[derive(Debug, Clone, PartialEq, Eq, Default, serde::Serialize)]
pub struct LinkInfo {
    /// `IFLA_INFO_KIND`: `can` for a controller, `vcan`, `vxcan`, … (none
    /// for an interface without one, e.g. `lo`).
    pub kind: Option<String>,
    /// RFC 2863 operational state (`IF_OPER_UP` = 6).
    pub operstate: Option<u8>,
    /// The controller's state (`can` only).
    pub state: Option<&'static str>,
    /// The bit rate, bit/s (`can` only, once configured).
    pub bitrate_bps: Option<u32>,
    /// Automatic bus-off recovery after this many ms; 0: none (`can` only).
    pub restart_ms: Option<u32>,
    /// Transmit and receive error counters (`can` only, where the driver
    /// reports them).
    pub error_counters: Option<(u16, u16)>,
    /// The driver's error statistics (`can` only).
    pub stats: Option<DeviceStats>,
}

impl LinkInfo {
    /// Whether a CAN controller stands behind the interface.
    pub fn is_controller(&self) -> bool {
        self.kind.as_deref() == Some("can")
    }

    /// The state and counters in a few words, for logs and STATUS=.
    pub fn short(&self) -> String {
        let mut s = self.state.unwrap_or("?").to_string();
        if let Some((tx, rx)) = self.error_counters {
            s.push_str(&format!(" tx {tx} rx {rx}"));
        }
        s
    }
}

/// Reads `iface` from the kernel.
pub fn query(iface: &str) -> Result<LinkInfo> {
    let name = std::ffi::CString::new(iface).context("an interface name has no NUL byte")?;
    // SAFETY: `name` is a NUL-terminated string that outlives the call.
    let index = unsafe { libc::if_nametoindex(name.as_ptr()) };
    if index == 0 {
        bail!("no network interface named {iface} (`ip link show` lists them)");
    }
    let reply = request_link(index).with_context(|| format!("reading {iface} over rtnetlink"))?;
    parse_link(&reply).with_context(|| format!("the kernel's description of {iface}"))
}

/// One `RTM_GETLINK` for interface `index`; the reply's payload after the
/// `nlmsghdr`.
fn request_link(index: u32) -> Result<Vec<u8>> {
    // SAFETY: plain socket(2); the result is checked before use.
    let fd = unsafe {
        libc::socket(
            libc::AF_NETLINK,
            libc::SOCK_RAW | libc::SOCK_CLOEXEC,
            libc::NETLINK_ROUTE,
        )
    };
    if fd < 0 {
        return Err(std::io::Error::last_os_error()).context("socket(AF_NETLINK)");
    }
    // SAFETY: `fd` is a fresh socket owned by nothing else.
    let fd = unsafe { OwnedFd::from_raw_fd(fd) };
    // nlmsghdr (16 bytes) + ifinfomsg (16 bytes).
    let mut req = [0u8; 32];
    req[0..4].copy_from_slice(&32u32.to_ne_bytes());
    req[4..6].copy_from_slice(&libc::RTM_GETLINK.to_ne_bytes());
    req[6..8].copy_from_slice(&(libc::NLM_F_REQUEST as u16).to_ne_bytes());
    req[8..12].copy_from_slice(&1u32.to_ne_bytes());
    req[16] = libc::AF_UNSPEC as u8;
    req[20..24].copy_from_slice(&index.to_ne_bytes());
    // SAFETY: `req` is a live buffer of its length; the kernel only reads it.
    let sent = unsafe { libc::send(fd.as_raw_fd(), req.as_ptr().cast(), req.len(), 0) };
    if sent < 0 {
        return Err(std::io::Error::last_os_error()).context("sending RTM_GETLINK");
    }
    let mut buf = vec![0u8; 16 * 1024];
    // SAFETY: `buf` is a live, writable buffer of its length.
    let n = unsafe { libc::recv(fd.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len(), 0) };
    if n < 0 {
        return Err(std::io::Error::last_os_error()).context("receiving the link");
    }
    buf.truncate(n as usize);
    let Some(header) = buf.get(..16) else {
        bail!("a reply of {n} bytes, shorter than a netlink header");
    };
    let len = u32::from_ne_bytes([header[0], header[1], header[2], header[3]]) as usize;
    let kind = u16::from_ne_bytes([header[4], header[5]]);
    if kind == libc::NLMSG_ERROR as u16 {
        let errno = buf
            .get(16..20)
            .map_or(0, |b| i32::from_ne_bytes([b[0], b[1], b[2], b[3]]));
        return Err(std::io::Error::from_raw_os_error(-errno)).context("RTM_GETLINK refused");
    }
    if kind != libc::RTM_NEWLINK || len > buf.len() || len < 16 {
        bail!("an unexpected netlink reply (type {kind}, {len} of {n} bytes)");
    }
    Ok(buf[16..len].to_vec())
}

/// The attributes (type without flags, payload) of `bytes`, 4-aligned.
fn attributes(mut bytes: &[u8]) -> impl Iterator<Item = (u16, &[u8])> {
    std::iter::from_fn(move || {
        let head = bytes.get(..4)?;
        let len = usize::from(u16::from_ne_bytes([head[0], head[1]]));
        let kind = u16::from_ne_bytes([head[2], head[3]]) & NLA_TYPE_MASK;
        let payload = bytes.get(4..len.max(4))?;
        let next = (len + 3) & !3;
        bytes = bytes.get(next.min(bytes.len())..).unwrap_or(&[]);
        Some((kind, payload))
    })
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    let b = b.get(at..at + 4)?;
    Some(u32::from_ne_bytes([b[0], b[1], b[2], b[3]]))
}

/// The link of an `RTM_NEWLINK` payload (`ifinfomsg`, then attributes).
fn parse_link(payload: &[u8]) -> Result<LinkInfo> {
    let Some(attrs) = payload.get(16..) else {
        bail!("{} bytes, shorter than an ifinfomsg", payload.len());
    };
    let mut info = LinkInfo::default();
    for (kind, value) in attributes(attrs) {
        match kind {
            IFLA_OPERSTATE => info.operstate = value.first().copied(),
            IFLA_LINKINFO => parse_linkinfo(value, &mut info),
            _ => {}
        }
    }
    Ok(info)
}

fn parse_linkinfo(nested: &[u8], info: &mut LinkInfo) {
    for (kind, value) in attributes(nested) {
        match kind {
            IFLA_INFO_KIND => {
                let text = value.split(|b| *b == 0).next().unwrap_or(&[]);
                info.kind = Some(String::from_utf8_lossy(text).into_owned());
            }
            IFLA_INFO_DATA => {
                for (k, v) in attributes(value) {
                    match k {
                        IFLA_CAN_BITTIMING => info.bitrate_bps = u32_at(v, 0).filter(|b| *b > 0),
                        IFLA_CAN_STATE => {
                            info.state = u32_at(v, 0)
                                .map(|s| CAN_STATES.get(s as usize).copied().unwrap_or("unknown"));
                        }
                        IFLA_CAN_RESTART_MS => info.restart_ms = u32_at(v, 0),
                        IFLA_CAN_BERR_COUNTER if v.len() >= 4 => {
                            info.error_counters = Some((
                                u16::from_ne_bytes([v[0], v[1]]),
                                u16::from_ne_bytes([v[2], v[3]]),
                            ));
                        }
                        _ => {}
                    }
                }
            }
            IFLA_INFO_XSTATS if value.len() >= 24 => {
                let at = |i: usize| u32_at(value, 4 * i).unwrap_or(0);
                info.stats = Some(DeviceStats {
                    bus_error: at(0),
                    error_warning: at(1),
                    error_passive: at(2),
                    bus_off: at(3),
                    arbitration_lost: at(4),
                    restarts: at(5),
                });
            }
            _ => {}
        }
    }
}

/// At start: reads `iface` and checks it against `can.bitrate_bps`; logs
/// what it found, once. A failed read is a warning, never a refusal (the
/// socket's own errors say more); a controller at another bit rate is.
pub fn check(iface: &str, bitrate_bps: f64) -> Result<Option<LinkInfo>> {
    let info = match query(iface) {
        Ok(info) => info,
        Err(e) => {
            warn!(
                "CAN interface {iface}: {e:#}; its state, bit rate and restart-ms are not checked"
            );
            return Ok(None);
        }
    };
    if !info.is_controller() {
        info!(
            "CAN interface {iface} is {}: no controller, so no bit rate, bus state, restart-ms or \
             error counters to read; not checked",
            info.kind
                .as_deref()
                .map_or("of no link kind".to_string(), |k| format!(
                    "a {k} interface"
                ))
        );
        return Ok(Some(info));
    }
    if let Some(actual) = info.bitrate_bps {
        if f64::from(actual) != bitrate_bps {
            bail!(
                "`can.bitrate_bps` = {bitrate_bps} but {iface} runs at {actual} bit/s \
                 (`ip -details link show {iface}`): set the one or the other"
            );
        }
    } else {
        warn!("CAN interface {iface}: the kernel reports no bit rate (not configured?)");
    }
    if info.restart_ms == Some(0) {
        warn!(
            "CAN interface {iface}: restart-ms is 0, so the controller never recovers from bus off \
             by itself (`ip link set {iface} type can restart-ms 100`, or RestartSec= in its .network file)"
        );
    }
    info!(
        state = info.state.unwrap_or("?"),
        bitrate_bps = info.bitrate_bps,
        restart_ms = info.restart_ms,
        error_counters = ?info.error_counters,
        stats = ?info.stats,
        "CAN interface {iface}: a CAN controller"
    );
    Ok(Some(info))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn attr(kind: u16, payload: &[u8]) -> Vec<u8> {
        let mut v = Vec::new();
        v.extend_from_slice(&((4 + payload.len()) as u16).to_ne_bytes());
        v.extend_from_slice(&kind.to_ne_bytes());
        v.extend_from_slice(payload);
        while v.len() % 4 != 0 {
            v.push(0);
        }
        v
    }

    fn link(linkinfo: &[u8]) -> Vec<u8> {
        let mut p = vec![0u8; 16];
        p.extend(attr(3, b"can0\0"));
        p.extend(attr(IFLA_OPERSTATE, &[6]));
        p.extend(attr(IFLA_LINKINFO | 0x8000, linkinfo));
        p
    }

    #[test]
    fn a_can_controller_as_the_kernel_describes_it() {
        let mut timing = 500_000u32.to_ne_bytes().to_vec();
        timing.extend_from_slice(&[0; 28]);
        let mut data = attr(IFLA_CAN_BITTIMING, &timing);
        data.extend(attr(IFLA_CAN_STATE, &2u32.to_ne_bytes()));
        data.extend(attr(IFLA_CAN_RESTART_MS, &100u32.to_ne_bytes()));
        let berr: Vec<u8> = [130u16.to_ne_bytes(), 7u16.to_ne_bytes()].concat();
        data.extend(attr(IFLA_CAN_BERR_COUNTER, &berr));
        let stats: Vec<u8> = (1u32..=6).flat_map(u32::to_ne_bytes).collect();
        let mut li = attr(IFLA_INFO_KIND, b"can\0");
        li.extend(attr(IFLA_INFO_DATA | 0x8000, &data));
        li.extend(attr(IFLA_INFO_XSTATS, &stats));
        let info = parse_link(&link(&li)).unwrap();
        assert!(info.is_controller());
        assert_eq!(info.operstate, Some(6));
        assert_eq!(info.bitrate_bps, Some(500_000));
        assert_eq!(info.state, Some("error_passive"));
        assert_eq!(info.restart_ms, Some(100));
        assert_eq!(info.error_counters, Some((130, 7)));
        assert_eq!(info.stats.unwrap().restarts, 6);
        assert_eq!(info.stats.unwrap().bus_error, 1);
        assert_eq!(info.short(), "error_passive tx 130 rx 7");
    }

    #[test]
    fn a_vcan_has_a_kind_and_nothing_else() {
        let info = parse_link(&link(&attr(IFLA_INFO_KIND, b"vcan\0"))).unwrap();
        assert_eq!(info.kind.as_deref(), Some("vcan"));
        assert!(!info.is_controller());
        assert_eq!(
            (info.state, info.bitrate_bps, info.restart_ms),
            (None, None, None)
        );
        // Truncated input: no panic, what could be read.
        let full = link(&attr(IFLA_INFO_KIND, b"vcan\0"));
        for n in 0..full.len() {
            let _ = parse_link(&full[..n]);
        }
    }

    #[test]
    fn the_loopback_interface_is_read_from_this_kernel() {
        // rtnetlink works without CAN in the kernel: `lo` has no link kind.
        let info = query("lo").unwrap();
        assert_eq!(info.kind, None);
        assert!(query("no-such-if0").is_err());
        assert!(check("lo", 1e6).unwrap().is_some());
    }

    /// The numbers are the kernel's: `linux/can/netlink.h` and
    /// `linux/if_link.h` (linux-libc-dev), enums counted in order.
    #[test]
    fn attribute_numbers_match_the_kernel_headers() {
        let position = |path: &str, name: &str| -> u16 {
            let text = std::fs::read_to_string(path)
                .unwrap_or_else(|e| panic!("{path}: {e} (apt-get install linux-libc-dev)"));
            let line = text
                .lines()
                .position(|l| {
                    l.trim().trim_end_matches(',').split(['\t', ' ']).next() == Some(name)
                })
                .unwrap_or_else(|| panic!("{name} not in {path}"));
            // Counted back to the enum's first member (`…_UNSPEC`).
            let lines: Vec<&str> = text.lines().collect();
            let first = (0..=line)
                .rev()
                .find(|&i| lines[i].trim().ends_with("UNSPEC,") || lines[i].contains("UNSPEC = 0"))
                .unwrap_or_else(|| panic!("no UNSPEC before {name}"));
            lines[first + 1..=line]
                .iter()
                .filter(|l| {
                    let t = l.trim();
                    t.starts_with("IFLA_")
                        && !t.starts_with("IFLA_LINKINFO IFLA")
                        && !t.contains("#define")
                })
                .count() as u16
        };
        let netlink = "/usr/include/linux/can/netlink.h";
        let if_link = "/usr/include/linux/if_link.h";
        assert_eq!(position(netlink, "IFLA_CAN_BITTIMING"), IFLA_CAN_BITTIMING);
        assert_eq!(position(netlink, "IFLA_CAN_STATE"), IFLA_CAN_STATE);
        assert_eq!(
            position(netlink, "IFLA_CAN_RESTART_MS"),
            IFLA_CAN_RESTART_MS
        );
        assert_eq!(
            position(netlink, "IFLA_CAN_BERR_COUNTER"),
            IFLA_CAN_BERR_COUNTER
        );
        assert_eq!(position(if_link, "IFLA_INFO_KIND"), IFLA_INFO_KIND);
        assert_eq!(position(if_link, "IFLA_INFO_DATA"), IFLA_INFO_DATA);
        assert_eq!(position(if_link, "IFLA_INFO_XSTATS"), IFLA_INFO_XSTATS);
        assert_eq!(libc::IFLA_LINKINFO, IFLA_LINKINFO);
        assert_eq!(libc::IFLA_OPERSTATE, IFLA_OPERSTATE);
        // enum can_state, from CAN_STATE_ERROR_ACTIVE = 0 on.
        let text = std::fs::read_to_string(netlink).unwrap();
        let kernel: Vec<&str> = text
            .lines()
            .skip_while(|l| !l.contains("CAN_STATE_ERROR_ACTIVE = 0"))
            .take(CAN_STATES.len())
            .filter_map(|l| l.split_whitespace().next())
            .map(|t| t.trim_end_matches(','))
            .collect();
        let ours: Vec<String> = CAN_STATES
            .iter()
            .map(|s| {
                format!(
                    "CAN_STATE_{}",
                    s.to_uppercase().replace("WARNING", "ERROR_WARNING")
                )
            })
            .collect();
        assert_eq!(kernel, ours);
    }
}
