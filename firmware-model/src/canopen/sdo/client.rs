//! The SDO client of an NMT master: at most one transfer in flight per
//! server node, `NODES` nodes at once, uploads of up to `BUF` bytes.
//!
//! ```text
//! start_upload(now, node, 0x1008:00) ─► frame to send
//! on_frame(now, 0x580+node frame)    ─► ClientOutput { frame: next request?, completed? }
//! poll(now)                          ─► ClientOutput { frame: abort 0x05040000, completed: Err }
//! ```

use super::{
    abort_frame, address_of, ccs, initiate_frame, scs, sdo_bytes, segment_byte0, segment_frame,
    specifier, SdoAbort, TOGGLE,
};
use crate::canopen::od::{DataType, ObjectAddress, Value};
use crate::canopen::{function_code, node_of, Duration, Frame, NodeId};

/// Upload or download.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Direction {
    /// Server to client (read).
    Upload,
    /// Client to server (write).
    Download,
}

/// Who aborted a transfer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// The device answered with an abort.
    Server,
    /// This client aborted: the device's answer broke the protocol, or it
    /// did not answer in time ([`SdoAbort::Timeout`]).
    Client,
}

/// A failed transfer, naming the node, the object and the abort code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error(
    "SDO {} of node {node} object {address} aborted by the {}: {abort}",
    match direction { Direction::Upload => "upload", Direction::Download => "download" },
    match by { Side::Server => "server", Side::Client => "client" }
)]
pub struct SdoError {
    /// The server's node id.
    pub node: NodeId,
    /// The object.
    pub address: ObjectAddress,
    /// Read or write.
    pub direction: Direction,
    /// Who aborted.
    pub by: Side,
    /// Why.
    pub abort: SdoAbort,
}

/// Why a transfer could not start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum StartError {
    /// One transfer per node: this one is still in flight.
    #[error("node {node} has an SDO transfer of {address} in flight")]
    Busy {
        /// The node.
        node: NodeId,
        /// The object being transferred.
        address: ObjectAddress,
    },
    /// Transfers with all `NODES` nodes are in flight.
    #[error("the SDO client has {0} transfers in flight, its capacity")]
    Full(usize),
    /// The data to download is longer than the client's buffer.
    #[error("{len} bytes to download exceed the SDO client's {capacity}-byte buffer")]
    TooLong {
        /// Bytes given.
        len: usize,
        /// `BUF`.
        capacity: usize,
    },
}

/// How to download.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum DownloadMode {
    /// Expedited when the data has 1..=4 bytes, else segmented.
    #[default]
    Auto,
    /// Segmented whatever the length (size indicated).
    Segmented,
}

/// Uploaded bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SdoData<const BUF: usize> {
    bytes: [u8; BUF],
    len: usize,
}

impl<const BUF: usize> SdoData<BUF> {
    /// The bytes.
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }

    /// The bytes as a value of a numeric `data_type`, if the length fits.
    pub fn to_value(&self, data_type: DataType) -> Option<Value> {
        Value::from_le_bytes(data_type, self.as_bytes())
    }

    /// The bytes as text (VISIBLE_STRING), if they are UTF-8.
    pub fn as_str(&self) -> Option<&str> {
        core::str::from_utf8(self.as_bytes()).ok()
    }
}

/// A successful transfer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Response<const BUF: usize> {
    /// The object's value.
    Uploaded(SdoData<BUF>),
    /// The device accepted the value.
    Downloaded,
}

/// A finished transfer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Completed<const BUF: usize> {
    /// The server's node id.
    pub node: NodeId,
    /// The object.
    pub address: ObjectAddress,
    /// What came of it.
    pub result: Result<Response<BUF>, SdoError>,
}

/// What one call produced: a frame to send and/or a finished transfer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[must_use = "the frame must be sent and the result looked at"]
pub struct ClientOutput<const BUF: usize> {
    /// The next request or an abort.
    pub frame: Option<Frame>,
    /// The transfer that ended.
    pub completed: Option<Completed<BUF>>,
}

impl<const BUF: usize> ClientOutput<BUF> {
    const NONE: Self = ClientOutput {
        frame: None,
        completed: None,
    };
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Initiate,
    Segments,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Transfer<const BUF: usize> {
    node: NodeId,
    address: ObjectAddress,
    direction: Direction,
    phase: Phase,
    /// Download: the data. Upload: what arrived so far.
    buf: [u8; BUF],
    /// Download: data length. Upload: bytes received.
    len: usize,
    /// Download: bytes sent.
    sent: usize,
    /// Upload: indicated size.
    size: Option<usize>,
    toggle: bool,
    deadline: Duration,
}

/// The SDO client: one transfer per node, up to `NODES` nodes in flight,
/// `BUF` bytes per transfer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SdoClient<const NODES: usize, const BUF: usize> {
    timeout: Duration,
    slots: [Option<Transfer<BUF>>; NODES],
    stray: u64,
}

impl<const NODES: usize, const BUF: usize> SdoClient<NODES, BUF> {
    /// A client that aborts a transfer when the server has not answered a
    /// request within `timeout`.
    pub fn new(timeout: Duration) -> Self {
        SdoClient {
            timeout,
            slots: [None; NODES],
            stray: 0,
        }
    }

    /// Server responses that no transfer was waiting for: a late answer
    /// after a timeout, or a second device answering on the same node id.
    pub fn stray_responses(&self) -> u64 {
        self.stray
    }

    /// Whether a transfer with `node` is in flight.
    pub fn busy(&self, node: NodeId) -> bool {
        self.slots.iter().flatten().any(|t| t.node == node)
    }

    /// Starts reading `address` of `node`: the initiate-upload request.
    pub fn start_upload(
        &mut self,
        now: Duration,
        node: NodeId,
        address: ObjectAddress,
    ) -> Result<Frame, StartError> {
        let deadline = now.saturating_add(self.timeout);
        let slot = self.free_slot(node)?;
        *slot = Some(Transfer {
            node,
            address,
            direction: Direction::Upload,
            phase: Phase::Initiate,
            buf: [0; BUF],
            len: 0,
            sent: 0,
            size: None,
            toggle: false,
            deadline,
        });
        Ok(initiate_frame(
            request_id(node),
            ccs::INITIATE_UPLOAD << 5,
            address,
            [0; 4],
        ))
    }

    /// Starts writing `data` to `address` of `node`: the initiate-download
    /// request (expedited or segmented, see [`DownloadMode`]).
    pub fn start_download(
        &mut self,
        now: Duration,
        node: NodeId,
        address: ObjectAddress,
        data: &[u8],
        mode: DownloadMode,
    ) -> Result<Frame, StartError> {
        if data.len() > BUF {
            return Err(StartError::TooLong {
                len: data.len(),
                capacity: BUF,
            });
        }
        let deadline = now.saturating_add(self.timeout);
        let slot = self.free_slot(node)?;
        let mut buf = [0u8; BUF];
        buf[..data.len()].copy_from_slice(data);
        let expedited = mode == DownloadMode::Auto && (1..=4).contains(&data.len());
        *slot = Some(Transfer {
            node,
            address,
            direction: Direction::Download,
            phase: Phase::Initiate,
            buf,
            len: data.len(),
            sent: if expedited { data.len() } else { 0 },
            size: None,
            toggle: false,
            deadline,
        });
        let id = request_id(node);
        let byte0 = ccs::INITIATE_DOWNLOAD << 5;
        Ok(if expedited {
            let mut tail = [0u8; 4];
            tail[..data.len()].copy_from_slice(data);
            // e = 1, s = 1, n = unused bytes.
            let n = (4 - data.len()) as u8;
            initiate_frame(id, byte0 | (n << 2) | 0x03, address, tail)
        } else {
            let size = u32::try_from(data.len()).unwrap_or(u32::MAX);
            initiate_frame(id, byte0 | 0x01, address, size.to_le_bytes())
        })
    }

    /// Abandons the transfer with `node`, if any: the abort frame to send.
    #[must_use = "the SDO abort must be sent"]
    pub fn cancel(&mut self, node: NodeId, abort: SdoAbort) -> Option<Frame> {
        let slot = self
            .slots
            .iter_mut()
            .find(|s| s.is_some_and(|t| t.node == node))?;
        let t = slot.take()?;
        Some(abort_frame(request_id(t.node), t.address, abort))
    }

    /// Takes a frame from the bus; only server responses (0x580 + a node
    /// with a transfer in flight) do anything.
    pub fn on_frame(&mut self, now: Duration, frame: &Frame) -> ClientOutput<BUF> {
        let Some(node) = node_of(frame.id(), function_code::SDO_TX) else {
            return ClientOutput::NONE;
        };
        let timeout = self.timeout;
        let Some(slot) = self
            .slots
            .iter_mut()
            .find(|s| s.is_some_and(|t| t.node == node))
        else {
            self.stray += 1;
            return ClientOutput::NONE;
        };
        let Some(mut t) = *slot else {
            return ClientOutput::NONE;
        };
        t.deadline = now.saturating_add(timeout);
        let step = match sdo_bytes(frame) {
            None => Err(SdoAbort::CommandSpecifier),
            Some(d) if specifier(d[0]) == ccs::ABORT => {
                *slot = None;
                let code = u32::from_le_bytes([d[4], d[5], d[6], d[7]]);
                return ClientOutput {
                    frame: None,
                    completed: Some(t.fail(Side::Server, SdoAbort::from_code(code))),
                };
            }
            Some(d) => match t.direction {
                Direction::Upload => t.on_upload(&d),
                Direction::Download => t.on_download(&d),
            },
        };
        match step {
            Ok(Step::Send(f)) => {
                *slot = Some(t);
                ClientOutput {
                    frame: Some(f),
                    completed: None,
                }
            }
            Ok(Step::Done(response)) => {
                *slot = None;
                ClientOutput {
                    frame: None,
                    completed: Some(Completed {
                        node,
                        address: t.address,
                        result: Ok(response),
                    }),
                }
            }
            Err(abort) => {
                *slot = None;
                ClientOutput {
                    frame: Some(abort_frame(request_id(node), t.address, abort)),
                    completed: Some(t.fail(Side::Client, abort)),
                }
            }
        }
    }

    /// Aborts the first transfer whose server has not answered in time
    /// (call again until it returns nothing).
    pub fn poll(&mut self, now: Duration) -> ClientOutput<BUF> {
        for slot in &mut self.slots {
            if let Some(t) = *slot {
                if now >= t.deadline {
                    *slot = None;
                    return ClientOutput {
                        frame: Some(abort_frame(
                            request_id(t.node),
                            t.address,
                            SdoAbort::Timeout,
                        )),
                        completed: Some(t.fail(Side::Client, SdoAbort::Timeout)),
                    };
                }
            }
        }
        ClientOutput::NONE
    }

    /// The earliest deadline of a transfer in flight.
    pub fn poll_timeout(&self) -> Option<Duration> {
        self.slots.iter().flatten().map(|t| t.deadline).min()
    }

    fn free_slot(&mut self, node: NodeId) -> Result<&mut Option<Transfer<BUF>>, StartError> {
        if let Some(t) = self.slots.iter().flatten().find(|t| t.node == node) {
            return Err(StartError::Busy {
                node,
                address: t.address,
            });
        }
        self.slots
            .iter_mut()
            .find(|s| s.is_none())
            .ok_or(StartError::Full(NODES))
    }
}

/// 0x600 + node id.
fn request_id(node: NodeId) -> u16 {
    node.cob_id(function_code::SDO_RX)
}

enum Step<const BUF: usize> {
    Send(Frame),
    Done(Response<BUF>),
}

impl<const BUF: usize> Transfer<BUF> {
    fn fail(&self, by: Side, abort: SdoAbort) -> Completed<BUF> {
        Completed {
            node: self.node,
            address: self.address,
            result: Err(SdoError {
                node: self.node,
                address: self.address,
                direction: self.direction,
                by,
                abort,
            }),
        }
    }

    fn uploaded(&self) -> Step<BUF> {
        Step::Done(Response::Uploaded(SdoData {
            bytes: self.buf,
            len: self.len,
        }))
    }

    fn on_upload(&mut self, d: &[u8; 8]) -> Result<Step<BUF>, SdoAbort> {
        match (self.phase, specifier(d[0])) {
            (Phase::Initiate, scs::INITIATE_UPLOAD) => {
                if address_of(d) != self.address {
                    return Err(SdoAbort::General);
                }
                let expedited = d[0] & 0x02 != 0;
                let size_indicated = d[0] & 0x01 != 0;
                if expedited {
                    let len = if size_indicated {
                        4 - usize::from((d[0] >> 2) & 0x03)
                    } else {
                        4
                    };
                    if len > BUF {
                        return Err(SdoAbort::OutOfMemory);
                    }
                    self.buf[..len].copy_from_slice(&d[4..4 + len]);
                    self.len = len;
                    return Ok(self.uploaded());
                }
                if size_indicated {
                    let size = u32::from_le_bytes([d[4], d[5], d[6], d[7]]) as usize;
                    if size > BUF {
                        return Err(SdoAbort::OutOfMemory);
                    }
                    self.size = Some(size);
                }
                self.phase = Phase::Segments;
                Ok(Step::Send(self.upload_request()))
            }
            (Phase::Segments, scs::UPLOAD_SEGMENT) => {
                if (d[0] & TOGGLE != 0) != self.toggle {
                    return Err(SdoAbort::ToggleBit);
                }
                let n = 7 - usize::from((d[0] >> 1) & 0x07);
                let total = self.len + n;
                if total > BUF {
                    return Err(SdoAbort::OutOfMemory);
                }
                if self.size.is_some_and(|s| total > s) {
                    return Err(SdoAbort::LengthTooHigh);
                }
                self.buf[self.len..total].copy_from_slice(&d[1..=n]);
                self.len = total;
                if d[0] & 0x01 != 0 {
                    if self.size.is_some_and(|s| total < s) {
                        return Err(SdoAbort::LengthTooLow);
                    }
                    return Ok(self.uploaded());
                }
                self.toggle = !self.toggle;
                Ok(Step::Send(self.upload_request()))
            }
            _ => Err(SdoAbort::CommandSpecifier),
        }
    }

    fn upload_request(&self) -> Frame {
        let byte0 = (ccs::UPLOAD_SEGMENT << 5) | if self.toggle { TOGGLE } else { 0 };
        segment_frame(request_id(self.node), byte0, &[])
    }

    fn on_download(&mut self, d: &[u8; 8]) -> Result<Step<BUF>, SdoAbort> {
        match (self.phase, specifier(d[0])) {
            (Phase::Initiate, scs::INITIATE_DOWNLOAD) => {
                if address_of(d) != self.address {
                    return Err(SdoAbort::General);
                }
                if self.sent == self.len && self.len > 0 {
                    return Ok(Step::Done(Response::Downloaded));
                }
                self.phase = Phase::Segments;
                Ok(Step::Send(self.next_segment()))
            }
            (Phase::Segments, scs::DOWNLOAD_SEGMENT) => {
                if (d[0] & TOGGLE != 0) != self.toggle {
                    return Err(SdoAbort::ToggleBit);
                }
                if self.sent == self.len {
                    return Ok(Step::Done(Response::Downloaded));
                }
                self.toggle = !self.toggle;
                Ok(Step::Send(self.next_segment()))
            }
            _ => Err(SdoAbort::CommandSpecifier),
        }
    }

    fn next_segment(&mut self) -> Frame {
        let end = (self.sent + 7).min(self.len);
        let chunk = &self.buf[self.sent..end];
        let last = end == self.len;
        let byte0 = segment_byte0(ccs::DOWNLOAD_SEGMENT, self.toggle, chunk.len(), last);
        let f = segment_frame(request_id(self.node), byte0, chunk);
        self.sent = end;
        f
    }
}
