//! The SDO server of one node: answers the client's requests on
//! 0x600 + node id from its [`Dictionary`], on 0x580 + node id.

use super::{
    abort_frame, address_of, ccs, initiate_frame, scs, sdo_bytes, segment_byte0, segment_frame,
    specifier, SdoAbort, TOGGLE,
};
use crate::canopen::od::{Dictionary, ObjectAddress, ObjectHooks, Value};
use crate::canopen::{function_code, Duration, Frame, NodeId};

/// Largest object a segmented download can write: the store keeps values
/// of up to 32 bits.
const DOWNLOAD_CAPACITY: usize = 4;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Transfer {
    Download {
        address: ObjectAddress,
        size: Option<usize>,
        buf: [u8; DOWNLOAD_CAPACITY],
        len: usize,
        toggle: bool,
        deadline: Duration,
    },
    Upload {
        address: ObjectAddress,
        value: Value,
        sent: usize,
        toggle: bool,
        deadline: Duration,
    },
}

/// What the server saw that was not a valid request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ServerCounters {
    /// Requests with another length than 8 bytes (ignored).
    pub wrong_length: u64,
    /// Requests answered with an abort.
    pub aborted: u64,
    /// Transfers the client abandoned (server timeout).
    pub timed_out: u64,
}

/// The SDO server of one node. One transfer at a time: a new initiate
/// request ends the one in progress.
#[derive(Debug, Clone, PartialEq)]
pub struct SdoServer {
    node: NodeId,
    timeout: Duration,
    transfer: Option<Transfer>,
    counters: ServerCounters,
}

impl SdoServer {
    /// The server of `node`; a segmented transfer with no request for
    /// `timeout` is aborted with [`SdoAbort::Timeout`].
    pub const fn new(node: NodeId, timeout: Duration) -> SdoServer {
        SdoServer {
            node,
            timeout,
            transfer: None,
            counters: ServerCounters {
                wrong_length: 0,
                aborted: 0,
                timed_out: 0,
            },
        }
    }

    /// The COB-ID it listens on (0x600 + node id).
    pub const fn request_id(&self) -> u16 {
        self.node.cob_id(function_code::SDO_RX)
    }

    /// The COB-ID it answers on (0x580 + node id).
    pub const fn response_id(&self) -> u16 {
        self.node.cob_id(function_code::SDO_TX)
    }

    /// Its counters.
    pub const fn counters(&self) -> &ServerCounters {
        &self.counters
    }

    /// Whether a segmented transfer is in progress.
    pub const fn busy(&self) -> bool {
        self.transfer.is_some()
    }

    /// Drops a transfer in progress (NMT reset, leaving pre-operational
    /// and operational).
    pub fn reset(&mut self) {
        self.transfer = None;
    }

    /// Answers one request. Frames on other ids and requests with another
    /// length than 8 give `None`; everything else gets an answer or an
    /// abort, and only a download that passes every check changes
    /// `dictionary`.
    #[must_use = "the SDO response must be sent"]
    pub fn on_frame<const N: usize>(
        &mut self,
        now: Duration,
        frame: &Frame,
        dictionary: &mut Dictionary<N>,
        hooks: &mut impl ObjectHooks,
    ) -> Option<Frame> {
        if frame.id() != self.request_id() {
            return None;
        }
        let Some(d) = sdo_bytes(frame) else {
            self.counters.wrong_length += 1;
            return None;
        };
        let deadline = now.saturating_add(self.timeout);
        let result = match specifier(d[0]) {
            ccs::INITIATE_DOWNLOAD => self.initiate_download(&d, deadline, dictionary, hooks),
            ccs::DOWNLOAD_SEGMENT => self.download_segment(&d, deadline, dictionary, hooks),
            ccs::INITIATE_UPLOAD => self.initiate_upload(&d, deadline, dictionary, hooks),
            ccs::UPLOAD_SEGMENT => self.upload_segment(&d, deadline),
            ccs::ABORT => {
                self.transfer = None;
                return None;
            }
            _ => Err((self.current_address(&d), SdoAbort::CommandSpecifier)),
        };
        match result {
            Ok(response) => Some(response),
            Err((address, abort)) => {
                self.transfer = None;
                self.counters.aborted += 1;
                Some(abort_frame(self.response_id(), address, abort))
            }
        }
    }

    /// Aborts a transfer whose client has gone quiet for longer than the
    /// timeout.
    #[must_use = "the SDO abort must be sent"]
    pub fn poll(&mut self, now: Duration) -> Option<Frame> {
        let (address, deadline) = match self.transfer? {
            Transfer::Download {
                address, deadline, ..
            }
            | Transfer::Upload {
                address, deadline, ..
            } => (address, deadline),
        };
        if now < deadline {
            return None;
        }
        self.transfer = None;
        self.counters.timed_out += 1;
        Some(abort_frame(self.response_id(), address, SdoAbort::Timeout))
    }

    /// When [`SdoServer::poll`] may next abort a transfer.
    pub fn poll_timeout(&self) -> Option<Duration> {
        self.transfer.map(|t| match t {
            Transfer::Download { deadline, .. } | Transfer::Upload { deadline, .. } => deadline,
        })
    }

    /// The object an abort of a segment request names: the transfer's.
    fn current_address(&self, d: &[u8; 8]) -> ObjectAddress {
        match self.transfer {
            Some(Transfer::Download { address, .. } | Transfer::Upload { address, .. }) => address,
            None => address_of(d),
        }
    }

    fn initiate_download<const N: usize>(
        &mut self,
        d: &[u8; 8],
        deadline: Duration,
        dictionary: &mut Dictionary<N>,
        hooks: &mut impl ObjectHooks,
    ) -> Result<Frame, (ObjectAddress, SdoAbort)> {
        self.transfer = None;
        let address = address_of(d);
        let fail = |abort| (address, abort);
        let expedited = d[0] & 0x02 != 0;
        let size_indicated = d[0] & 0x01 != 0;
        let (_, sub) = dictionary.find(address).map_err(fail)?;
        if !sub.access.writable() {
            return Err(fail(SdoAbort::ReadOnly));
        }
        let object_size = sub.data_type().size().ok_or(fail(SdoAbort::ReadOnly))?;
        if expedited {
            let len = if size_indicated {
                4 - usize::from((d[0] >> 2) & 0x03)
            } else {
                object_size
            };
            dictionary
                .write(address, &d[4..4 + len], hooks)
                .map_err(fail)?;
            return Ok(self.initiate_response(scs::INITIATE_DOWNLOAD << 5, address, [0; 4]));
        }
        let size = if size_indicated {
            let size = u32::from_le_bytes([d[4], d[5], d[6], d[7]]) as usize;
            if size > object_size {
                return Err(fail(SdoAbort::LengthTooHigh));
            }
            if size < object_size {
                return Err(fail(SdoAbort::LengthTooLow));
            }
            Some(size)
        } else {
            None
        };
        self.transfer = Some(Transfer::Download {
            address,
            size,
            buf: [0; DOWNLOAD_CAPACITY],
            len: 0,
            toggle: false,
            deadline,
        });
        Ok(self.initiate_response(scs::INITIATE_DOWNLOAD << 5, address, [0; 4]))
    }

    fn download_segment<const N: usize>(
        &mut self,
        d: &[u8; 8],
        new_deadline: Duration,
        dictionary: &mut Dictionary<N>,
        hooks: &mut impl ObjectHooks,
    ) -> Result<Frame, (ObjectAddress, SdoAbort)> {
        let fallback = self.current_address(d);
        let Some(Transfer::Download {
            address,
            size,
            mut buf,
            len,
            toggle,
            ..
        }) = self.transfer
        else {
            return Err((fallback, SdoAbort::CommandSpecifier));
        };
        let fail = |abort| (address, abort);
        let t = d[0] & TOGGLE != 0;
        if t != toggle {
            return Err(fail(SdoAbort::ToggleBit));
        }
        let n = 7 - usize::from((d[0] >> 1) & 0x07);
        let last = d[0] & 0x01 != 0;
        let total = len + n;
        if total > DOWNLOAD_CAPACITY || size.is_some_and(|s| total > s) {
            return Err(fail(SdoAbort::LengthTooHigh));
        }
        buf[len..total].copy_from_slice(&d[1..=n]);
        let byte0 = (scs::DOWNLOAD_SEGMENT << 5) | if t { TOGGLE } else { 0 };
        if !last {
            self.transfer = Some(Transfer::Download {
                address,
                size,
                buf,
                len: total,
                toggle: !toggle,
                deadline: new_deadline,
            });
            return Ok(segment_frame(self.response_id(), byte0, &[]));
        }
        self.transfer = None;
        if size.is_some_and(|s| total < s) {
            return Err(fail(SdoAbort::LengthTooLow));
        }
        dictionary
            .write(address, &buf[..total], hooks)
            .map_err(fail)?;
        Ok(segment_frame(self.response_id(), byte0, &[]))
    }

    fn initiate_upload<const N: usize>(
        &mut self,
        d: &[u8; 8],
        deadline: Duration,
        dictionary: &Dictionary<N>,
        hooks: &impl ObjectHooks,
    ) -> Result<Frame, (ObjectAddress, SdoAbort)> {
        self.transfer = None;
        let address = address_of(d);
        let value = dictionary.read(address, hooks).map_err(|a| (address, a))?;
        let len = value.wire_len();
        if (1..=4).contains(&len) {
            let mut data = [0u8; 4];
            value.write_le(&mut data);
            // e = 1, s = 1, n = unused bytes.
            let byte0 = (scs::INITIATE_UPLOAD << 5) | (((4 - len) as u8) << 2) | 0x03;
            return Ok(self.initiate_response(byte0, address, data));
        }
        self.transfer = Some(Transfer::Upload {
            address,
            value,
            sent: 0,
            toggle: false,
            deadline,
        });
        let size = u32::try_from(len).unwrap_or(u32::MAX).to_le_bytes();
        Ok(self.initiate_response((scs::INITIATE_UPLOAD << 5) | 0x01, address, size))
    }

    fn upload_segment(
        &mut self,
        d: &[u8; 8],
        new_deadline: Duration,
    ) -> Result<Frame, (ObjectAddress, SdoAbort)> {
        let fallback = self.current_address(d);
        let Some(Transfer::Upload {
            address,
            value,
            sent,
            toggle,
            ..
        }) = self.transfer
        else {
            return Err((fallback, SdoAbort::CommandSpecifier));
        };
        let t = d[0] & TOGGLE != 0;
        if t != toggle {
            return Err((address, SdoAbort::ToggleBit));
        }
        let bytes: &[u8] = match value {
            Value::Str(s) => s.as_bytes(),
            Value::Domain(b) => b,
            // Numbers are at most 4 bytes and always go expedited.
            _ => &[],
        };
        let end = (sent + 7).min(bytes.len());
        let chunk = &bytes[sent.min(end)..end];
        let last = end == bytes.len();
        self.transfer = if last {
            None
        } else {
            Some(Transfer::Upload {
                address,
                value,
                sent: end,
                toggle: !toggle,
                deadline: new_deadline,
            })
        };
        let byte0 = segment_byte0(scs::UPLOAD_SEGMENT, t, chunk.len(), last);
        Ok(segment_frame(self.response_id(), byte0, chunk))
    }

    fn initiate_response(&self, byte0: u8, address: ObjectAddress, tail: [u8; 4]) -> Frame {
        initiate_frame(self.response_id(), byte0, address, tail)
    }
}
