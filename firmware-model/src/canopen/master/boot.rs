//! [`NodeBoot`]: the boot sequence of one node as a state machine (see
//! the [module](super) documentation for the sequence).

use super::{
    Arrival, BootError, Booted, BusSeen, Identity, IdentityField, NodeConfig, BOOT_SDO_BYTES,
    DEVICE_TYPE, IDENTITY_SUBS, MAX_RESTARTS,
};
use crate::canopen::nmt::{NmtCommand, NmtFrame, NmtState, NmtTarget};
use crate::canopen::od::{DataType, ObjectAddress, Value};
use crate::canopen::sdo::{
    self, ccs, scs, sdo_bytes, specifier, ClientOutput, Completed, DownloadMode, Response,
    SdoAbort, SdoClient, SdoError, StartError,
};
use crate::canopen::{function_code, node_of, Duration, Frame, NodeId};

/// What one call produced.
#[derive(Debug, Clone, Copy, PartialEq)]
#[must_use = "the frames must be sent and the result looked at"]
pub struct BootOutput {
    /// Frames to send, in order.
    pub frames: [Option<Frame>; 2],
    /// The end of the sequence.
    pub result: Option<Result<Booted, BootError>>,
}

impl BootOutput {
    const NONE: BootOutput = BootOutput {
        frames: [None, None],
        result: None,
    };

    fn send(frame: Frame) -> BootOutput {
        BootOutput {
            frames: [Some(frame), None],
            result: None,
        }
    }

    fn fail(error: BootError) -> BootOutput {
        BootOutput {
            frames: [None, None],
            result: Some(Err(error)),
        }
    }

    /// The frames to send.
    pub fn frames(&self) -> impl Iterator<Item = &Frame> {
        self.frames.iter().flatten()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Waiting {
        deadline: Duration,
    },
    /// Transfer number `job` is in flight (see [`NodeBoot::address_of_job`]).
    Job(usize),
    Done,
}

/// The boot sequence of one node.
#[derive(Debug, Clone)]
pub struct NodeBoot<'a> {
    config: NodeConfig<'a>,
    client: SdoClient<1, BOOT_SDO_BYTES>,
    phase: Phase,
    started: Duration,
    seen: BusSeen,
    arrival: Arrival,
    device_type: u32,
    identity: Identity,
    /// The object of the last transfer that completed.
    last_done: Option<ObjectAddress>,
    restarts: u8,
    /// After a restart, until the current object's answer: answers to
    /// requests sent before the node reset may still come (a repeated
    /// object then is no second device).
    after_restart: bool,
    /// An object whose request of an earlier attempt timed out: one
    /// answer to it may still come, and is no second device.
    late: Option<ObjectAddress>,
}

impl<'a> NodeBoot<'a> {
    /// Starts waiting for `config.node` at `now`.
    pub fn new(config: NodeConfig<'a>, now: Duration) -> Self {
        NodeBoot {
            config,
            client: SdoClient::new(config.sdo_timeout),
            phase: Phase::Waiting {
                deadline: now.saturating_add(config.boot_timeout),
            },
            started: now,
            seen: BusSeen::default(),
            arrival: Arrival::BootUp,
            device_type: 0,
            identity: Identity::default(),
            last_done: None,
            restarts: 0,
            after_restart: false,
            late: None,
        }
    }

    /// Before a new attempt after one whose request for `address` timed
    /// out ([`SdoAbort::Timeout`]): that request's answer may still come
    /// (a slow device), once, and is then not taken for a second device
    /// answering the node id ([`BootError::AnsweredTwice`]).
    pub fn expect_late_answer(&mut self, address: ObjectAddress) {
        self.late = Some(address);
    }

    /// The node.
    pub fn node(&self) -> NodeId {
        self.config.node
    }

    /// Whether the sequence has ended (with either result).
    pub fn done(&self) -> bool {
        self.phase == Phase::Done
    }

    /// Notes that the CAN controller reported a missing acknowledgement
    /// (for [`BootError::NeverBooted`]'s explanation).
    pub fn on_unacknowledged(&mut self) {
        self.seen.unacknowledged = true;
    }

    /// Takes a received frame (any id).
    pub fn on_frame(&mut self, now: Duration, frame: &Frame) -> BootOutput {
        if self.phase == Phase::Done {
            return BootOutput::NONE;
        }
        self.seen.frames = self.seen.frames.saturating_add(1);
        if let Some(from) = node_of(frame.id(), function_code::HEARTBEAT) {
            // Someone is there: whatever happened before was acknowledged.
            self.seen.unacknowledged = false;
            self.seen.nodes |= 1u128 << from.get();
            if from == self.config.node {
                return self.on_heartbeat(now, frame);
            }
            return BootOutput::NONE;
        }
        match node_of(frame.id(), function_code::SDO_TX) {
            Some(from) if from == self.config.node => self.on_sdo(now, frame),
            _ => BootOutput::NONE,
        }
    }

    /// Time passing: the boot timeout, the SDO timeout.
    pub fn poll(&mut self, now: Duration) -> BootOutput {
        match self.phase {
            Phase::Waiting { deadline } if now >= deadline => {
                self.finish(BootOutput::fail(BootError::NeverBooted {
                    node: self.config.node,
                    waited: now.saturating_sub(self.started),
                    seen: self.seen,
                }))
            }
            Phase::Job(_) => {
                let out = self.client.poll(now);
                self.after(now, out)
            }
            Phase::Waiting { .. } | Phase::Done => BootOutput::NONE,
        }
    }

    /// When [`NodeBoot::poll`] next has something to do.
    pub fn poll_timeout(&self) -> Option<Duration> {
        match self.phase {
            Phase::Waiting { deadline } => Some(deadline),
            Phase::Job(_) => self.client.poll_timeout(),
            Phase::Done => None,
        }
    }

    fn on_heartbeat(&mut self, now: Duration, frame: &Frame) -> BootOutput {
        let state = match frame.data() {
            [b] => NmtState::from_raw(*b),
            _ => None,
        };
        let Some(state) = state else {
            // A malformed heartbeat is no sign of life.
            return BootOutput::NONE;
        };
        match (self.phase, state) {
            (Phase::Waiting { .. }, NmtState::BootUp) => {
                self.arrival = Arrival::BootUp;
                self.start_job(now, 0)
            }
            (Phase::Waiting { .. }, state) => {
                self.arrival = Arrival::Heartbeat(state);
                let out = self.start_job(now, 0);
                if matches!(state, NmtState::Operational | NmtState::Stopped) {
                    // SDO needs pre-operational (or operational), PDO
                    // mapping changes need the PDOs stopped.
                    let preop = NmtFrame {
                        command: NmtCommand::EnterPreOperational,
                        target: NmtTarget::Node(self.config.node),
                    }
                    .emit();
                    return BootOutput {
                        frames: [Some(preop), out.frames[0]],
                        result: out.result,
                    };
                }
                out
            }
            (Phase::Job(_), NmtState::BootUp) => {
                // It reset: what was written is gone. Start again.
                self.restarts = self.restarts.saturating_add(1);
                if self.restarts > MAX_RESTARTS {
                    return self.finish(BootOutput::fail(BootError::KeepsResetting {
                        node: self.config.node,
                        count: self.restarts,
                    }));
                }
                self.client = SdoClient::new(self.config.sdo_timeout);
                self.last_done = None;
                self.after_restart = true;
                self.arrival = Arrival::BootUp;
                self.start_job(now, 0)
            }
            _ => BootOutput::NONE,
        }
    }

    fn on_sdo(&mut self, now: Duration, frame: &Frame) -> BootOutput {
        let Phase::Job(job) = self.phase else {
            return BootOutput::NONE;
        };
        let node = self.config.node;
        let current = self.address_of_job(job);
        if let Some(d) = sdo_bytes(frame) {
            // Initiate responses and aborts name their object.
            let named = matches!(
                specifier(d[0]),
                scs::INITIATE_UPLOAD | scs::INITIATE_DOWNLOAD | ccs::ABORT
            );
            let address = sdo::address_of(&d);
            if named && address != current {
                if self.late == Some(address) {
                    // The earlier attempt's answer, or this attempt's
                    // after the earlier one was taken for it.
                    self.late = None;
                    return BootOutput::NONE;
                }
                // A second answer to the request before this one: a
                // second device on the node id.
                if Some(address) == self.last_done && !self.after_restart {
                    return self
                        .finish(BootOutput::fail(BootError::AnsweredTwice { node, address }));
                }
                // A late answer to a request that timed out, or one sent
                // before the node reset: not about this transfer.
                return BootOutput::NONE;
            }
            self.after_restart = false;
        }
        let strays = self.client.stray_responses();
        let out = self.client.on_frame(now, frame);
        if self.client.stray_responses() > strays {
            return self.finish(BootOutput::fail(BootError::AnsweredTwice {
                node,
                address: self.last_done.unwrap_or(current),
            }));
        }
        self.after(now, out)
    }

    /// The client's frame (next request or abort), then what its
    /// completed transfer leads to.
    fn after(&mut self, now: Duration, out: ClientOutput<BOOT_SDO_BYTES>) -> BootOutput {
        match out.completed {
            Some(c) => {
                let next = self.completed(now, c);
                match out.frame {
                    Some(f) => BootOutput {
                        frames: [Some(f), next.frames[0]],
                        result: next.result,
                    },
                    None => next,
                }
            }
            None => BootOutput {
                frames: [out.frame, None],
                result: None,
            },
        }
    }

    /// The object transfer `job` is about: 0x1000, 0x1018:01..=04, each
    /// write, each write read back.
    fn address_of_job(&self, job: usize) -> ObjectAddress {
        let writes = self.config.writes;
        match job {
            0 => DEVICE_TYPE,
            j if j <= usize::from(IDENTITY_SUBS) => ObjectAddress {
                index: 0x1018,
                sub: j as u8,
            },
            j => writes[(j - 1 - usize::from(IDENTITY_SUBS)) % writes.len().max(1)].address,
        }
    }

    fn first_write_job() -> usize {
        1 + usize::from(IDENTITY_SUBS)
    }

    /// Starts transfer `job`, or skips read-backs of objects written again
    /// later, or sends NMT start when all are done.
    fn start_job(&mut self, now: Duration, mut job: usize) -> BootOutput {
        let writes = self.config.writes;
        let first_write = Self::first_write_job();
        let first_check = first_write + writes.len();
        while job >= first_check && job < first_check + writes.len() {
            let i = job - first_check;
            if writes[i + 1..]
                .iter()
                .all(|w| w.address != writes[i].address)
            {
                break;
            }
            job += 1;
        }
        let node = self.config.node;
        let start = if job < first_write || job >= first_check {
            if job >= first_check + writes.len() {
                return self.started_node();
            }
            self.client
                .start_upload(now, node, self.address_of_job(job))
        } else {
            let w = writes[job - first_write];
            let mut bytes = [0u8; BOOT_SDO_BYTES];
            if w.value.wire_len() > BOOT_SDO_BYTES {
                Err(StartError::TooLong {
                    len: w.value.wire_len(),
                    capacity: BOOT_SDO_BYTES,
                })
            } else {
                let n = w.value.write_le(&mut bytes);
                self.client
                    .start_download(now, node, w.address, &bytes[..n], DownloadMode::Auto)
            }
        };
        match start {
            Ok(frame) => {
                self.phase = Phase::Job(job);
                BootOutput::send(frame)
            }
            Err(error) => self.finish(BootOutput::fail(BootError::Unsendable {
                node,
                address: self.address_of_job(job),
                error,
            })),
        }
    }

    fn started_node(&mut self) -> BootOutput {
        let start = NmtFrame {
            command: NmtCommand::Start,
            target: NmtTarget::Node(self.config.node),
        }
        .emit();
        self.phase = Phase::Done;
        BootOutput {
            frames: [Some(start), None],
            result: Some(Ok(Booted {
                node: self.config.node,
                arrival: self.arrival,
                device_type: self.device_type,
                identity: self.identity,
                written: self.config.writes.len(),
            })),
        }
    }

    fn finish(&mut self, out: BootOutput) -> BootOutput {
        self.phase = Phase::Done;
        out
    }

    fn completed(&mut self, now: Duration, c: Completed<BOOT_SDO_BYTES>) -> BootOutput {
        let Phase::Job(job) = self.phase else {
            return BootOutput::NONE;
        };
        self.last_done = Some(c.address);
        match self.check(job, c.result) {
            Ok(()) => self.start_job(now, job + 1),
            Err(e) => self.finish(BootOutput::fail(e)),
        }
    }

    /// What transfer `job` brought, checked.
    fn check(
        &mut self,
        job: usize,
        result: Result<Response<BOOT_SDO_BYTES>, SdoError>,
    ) -> Result<(), BootError> {
        let node = self.config.node;
        let address = self.address_of_job(job);
        let first_write = Self::first_write_job();
        let optional_identity = (2..=usize::from(IDENTITY_SUBS)).contains(&job);
        let response = match result {
            Err(e)
                if optional_identity
                    && matches!(
                        e.abort,
                        SdoAbort::SubIndexDoesNotExist | SdoAbort::ObjectDoesNotExist
                    ) =>
            {
                None
            }
            Err(e) => return Err(BootError::Sdo(e)),
            Ok(r) => Some(r),
        };
        let uploaded = |data_type: DataType| -> Result<Option<Value>, BootError> {
            match response {
                Some(Response::Uploaded(data)) => {
                    data.to_value(data_type)
                        .map(Some)
                        .ok_or(BootError::WrongLength {
                            node,
                            address,
                            len: data.as_bytes().len(),
                            data_type,
                        })
                }
                _ => Ok(None),
            }
        };
        let as_u32 = |v: Option<Value>| match v {
            Some(Value::U32(x)) => Some(x),
            _ => None,
        };
        if job < first_write {
            let found = as_u32(uploaded(DataType::Unsigned32)?);
            match job {
                0 => {
                    let found = found.unwrap_or(0);
                    self.device_type = found;
                    if found != self.config.device_type {
                        return Err(BootError::DeviceType {
                            node,
                            expected: self.config.device_type,
                            found,
                        });
                    }
                }
                1 => self.identity.vendor_id = found.unwrap_or(0),
                2 => self.identity.product_code = found,
                3 => self.identity.revision = found,
                _ => self.identity.serial_number = found,
            }
            let checks = [
                (
                    1,
                    IdentityField::VendorId,
                    self.config.vendor_id,
                    Some(self.identity.vendor_id),
                ),
                (
                    2,
                    IdentityField::ProductCode,
                    self.config.product_code,
                    self.identity.product_code,
                ),
            ];
            for (at, field, expected, found) in checks {
                if let (true, Some(expected)) = (job == at, expected) {
                    if found != Some(expected) {
                        return Err(BootError::Identity {
                            node,
                            field,
                            expected,
                            found,
                        });
                    }
                }
            }
            return Ok(());
        }
        let writes = self.config.writes;
        if job < first_write + writes.len() {
            return Ok(());
        }
        let wrote = writes[job - first_write - writes.len()].value;
        let read = match (wrote, response) {
            (Value::Str(_) | Value::Domain(_), Some(Response::Uploaded(data))) => {
                let mut expected = [0u8; BOOT_SDO_BYTES];
                let n = wrote.write_le(&mut expected);
                if data.as_bytes() == &expected[..n] {
                    return Ok(());
                }
                return Err(BootError::WrongLength {
                    node,
                    address,
                    len: data.as_bytes().len(),
                    data_type: wrote.data_type(),
                });
            }
            _ => uploaded(wrote.data_type())?,
        };
        match read {
            Some(read) if read.to_bits() == wrote.to_bits() => Ok(()),
            Some(read) => Err(BootError::ReadBack {
                node,
                address,
                wrote,
                read,
            }),
            None => Err(BootError::WrongLength {
                node,
                address,
                len: 0,
                data_type: wrote.data_type(),
            }),
        }
    }
}
