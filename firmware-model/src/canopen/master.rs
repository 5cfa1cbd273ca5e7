//! The NMT master's boot sequence for one node, sans-IO: fed received
//! frames and `now`, it returns the frames to send and, at the end, the
//! node's identity or the reason it may not be used.
//!
//! ```text
//! NodeBoot::new(config, now)
//!   wait for boot-up (0x700+n [00]) or a heartbeat ── boot_timeout ──► NeverBooted { what the bus showed }
//!     (a heartbeat in operational or stopped: NMT enter pre-operational first)
//!   SDO upload 0x1000            ─► DeviceType unless = the configured device type
//!   SDO upload 0x1018:01..=04    ─► Identity unless vendor / product are as configured
//!   SDO download each write      (index:sub = value, in order)
//!   SDO upload each written object, once, its last value ─► ReadBack unless equal
//!   NMT start (0x000 [01 n])     ─► Ok(Booted)
//! ```
//!
//! A boot-up message in the middle starts the sequence again (the node
//! reset and lost what was written); a second response to one request
//! means two devices answer to the node id ([`BootError::AnsweredTwice`]).
//! One [`NodeBoot`] per node: the shell feeds every frame to each.

use super::nmt::{NmtCommand, NmtFrame, NmtState, NmtTarget};
use super::od::{DataType, Object, ObjectAddress, SubObject, Value};
use super::sdo::{
    ccs, scs, sdo_bytes, specifier, ClientOutput, Completed, DownloadMode, Response, SdoAbort,
    SdoClient, SdoError, StartError,
};
use super::{function_code, node_of, Duration, Frame, NodeId};

/// Bytes one transfer of the boot sequence carries (numeric objects, and
/// short strings).
pub const BOOT_SDO_BYTES: usize = 8;

/// Boot-up messages during one node's configuration before it counts as
/// resetting without end.
pub const MAX_RESTARTS: u8 = 3;

/// 0x1000.
const DEVICE_TYPE: ObjectAddress = ObjectAddress {
    index: 0x1000,
    sub: 0,
};

/// Sub-indices of 0x1018 read: vendor id, product code, revision, serial.
const IDENTITY_SUBS: u8 = 4;

/// One write of the configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Write {
    /// The object.
    pub address: ObjectAddress,
    /// Its new value (the variant is the data type on the wire).
    pub value: Value,
}

/// What the master expects of one node and writes to it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeConfig<'a> {
    /// Its node id.
    pub node: NodeId,
    /// The expected 0x1000 (all 32 bits).
    pub device_type: u32,
    /// The expected 0x1018:01, if checked.
    pub vendor_id: Option<u32>,
    /// The expected 0x1018:02, if checked.
    pub product_code: Option<u32>,
    /// How long to wait for its boot-up or heartbeat.
    pub boot_timeout: Duration,
    /// How long the node may take to answer each SDO request.
    pub sdo_timeout: Duration,
    /// Written in order, then read back.
    pub writes: &'a [Write],
}

/// How the node showed it was there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrival {
    /// Its boot-up message.
    BootUp,
    /// A heartbeat in this state (it had booted before the master came).
    Heartbeat(NmtState),
}

/// 0x1018 as read; the sub-indices after the vendor id are optional in
/// CiA 301 (`None`: the node has no such sub-index).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Identity {
    /// 0x1018:01.
    pub vendor_id: u32,
    /// 0x1018:02.
    pub product_code: Option<u32>,
    /// 0x1018:03.
    pub revision: Option<u32>,
    /// 0x1018:04.
    pub serial_number: Option<u32>,
}

/// A node configured and started.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Booted {
    /// Its node id.
    pub node: NodeId,
    /// How it arrived.
    pub arrival: Arrival,
    /// 0x1000.
    pub device_type: u32,
    /// 0x1018.
    pub identity: Identity,
    /// Objects written (and read back).
    pub written: usize,
}

/// What the bus carried while the master waited for a node that never
/// came: the clue to why.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BusSeen {
    /// Frames received.
    pub frames: u32,
    /// Nodes whose heartbeat or boot-up came, one bit per id.
    pub nodes: u128,
    /// The controller reported that nobody acknowledges our frames.
    pub unacknowledged: bool,
}

impl BusSeen {
    /// The node ids that sent heartbeats or boot-ups, ascending.
    pub fn nodes(&self) -> impl Iterator<Item = u8> + '_ {
        (1..=127u8).filter(|n| self.nodes & (1u128 << n) != 0)
    }
}

impl core::fmt::Display for BusSeen {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        if self.unacknowledged {
            return f.write_str(
                "no other node acknowledges on the bus (nothing else is powered or connected)",
            );
        }
        if self.frames == 0 {
            return f.write_str("nothing at all was seen on the bus");
        }
        if self.nodes == 0 {
            return write!(
                f,
                "{} frames were seen, but no heartbeat or boot-up of any node",
                self.frames
            );
        }
        f.write_str("only other nodes were seen (heartbeat or boot-up of")?;
        for n in self.nodes() {
            write!(f, " {n:#04x}")?;
        }
        f.write_str(")")
    }
}

/// Which identity entry did not match.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IdentityField {
    /// 0x1018:01.
    VendorId,
    /// 0x1018:02.
    ProductCode,
}

impl IdentityField {
    fn describe(self) -> &'static str {
        match self {
            IdentityField::VendorId => "vendor id 0x1018:01",
            IdentityField::ProductCode => "product code 0x1018:02",
        }
    }
}

/// Why a node may not be used. Every variant names the node; those about
/// an object name it too.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum BootError {
    /// No boot-up and no heartbeat within the boot timeout.
    #[error("node {node} sent no boot-up message or heartbeat within {} ms: {seen}", waited.as_millis())]
    NeverBooted {
        /// The node.
        node: NodeId,
        /// How long the master waited.
        waited: Duration,
        /// What the bus carried meanwhile.
        seen: BusSeen,
    },
    /// 0x1000 is not the configured device type.
    #[error("node {node} is not the configured device: its device type 0x1000 is {found:#010x}, expected {expected:#010x}")]
    DeviceType {
        /// The node.
        node: NodeId,
        /// Configured.
        expected: u32,
        /// Read.
        found: u32,
    },
    /// A checked identity entry differs (or the node has none).
    #[error("node {node} is not the configured device: its {} is {}, expected {expected:#010x}", field.describe(), OrAbsent(*found))]
    Identity {
        /// The node.
        node: NodeId,
        /// Which entry.
        field: IdentityField,
        /// Configured.
        expected: u32,
        /// Read (`None`: the node has no such entry).
        found: Option<u32>,
    },
    /// An SDO transfer failed: the node, the object and the abort code.
    #[error(transparent)]
    Sdo(SdoError),
    /// An SDO transfer could not start (a value longer than the buffer).
    #[error("node {node} object {address}: {error}")]
    Unsendable {
        /// The node.
        node: NodeId,
        /// The object.
        address: ObjectAddress,
        /// Why.
        error: StartError,
    },
    /// A second response came to one request.
    #[error("node id {node} is answered by two devices: a second SDO response to {address} came")]
    AnsweredTwice {
        /// The node id.
        node: NodeId,
        /// The object of the request answered twice.
        address: ObjectAddress,
    },
    /// An upload's length does not fit the object's type.
    #[error("node {node} object {address}: {len} bytes read, expected a {}", data_type.name())]
    WrongLength {
        /// The node.
        node: NodeId,
        /// The object.
        address: ObjectAddress,
        /// Bytes read.
        len: usize,
        /// The type expected.
        data_type: DataType,
    },
    /// An object read back differs from what was written.
    #[error("node {node} object {address} reads back {read} after {wrote} was written: the device did not take the configuration")]
    ReadBack {
        /// The node.
        node: NodeId,
        /// The object.
        address: ObjectAddress,
        /// Written.
        wrote: Value,
        /// Read.
        read: Value,
    },
    /// Boot-up messages kept coming during the configuration.
    #[error(
        "node {node} sent {count} boot-up messages during its configuration: it keeps resetting"
    )]
    KeepsResetting {
        /// The node.
        node: NodeId,
        /// Boot-ups seen.
        count: u8,
    },
}

impl BootError {
    /// The node the error is about.
    pub fn node(&self) -> NodeId {
        match *self {
            BootError::NeverBooted { node, .. }
            | BootError::DeviceType { node, .. }
            | BootError::Identity { node, .. }
            | BootError::Unsendable { node, .. }
            | BootError::AnsweredTwice { node, .. }
            | BootError::WrongLength { node, .. }
            | BootError::ReadBack { node, .. }
            | BootError::KeepsResetting { node, .. } => node,
            BootError::Sdo(e) => e.node,
        }
    }
}

struct OrAbsent(Option<u32>);

impl core::fmt::Display for OrAbsent {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.0 {
            Some(v) => write!(f, "{v:#010x}"),
            None => f.write_str("absent"),
        }
    }
}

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
        }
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
            let address = super::sdo::address_of(&d);
            if named && address != current {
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

/// The writes that configure a node's PDOs as its device table describes
/// them (the layouts the codec uses), in the CiA 301 order: for each PDO,
/// its COB-ID marked invalid (bit 31), the mapping count 0, the entries,
/// the count, the other communication parameters, then the COB-ID valid.
pub fn pdo_configuration(objects: &[Object], node: NodeId, mut emit: impl FnMut(Write)) {
    let writable = |o: &Object| {
        let subs: &'static [SubObject] = o.subs;
        subs.iter().filter(|s| s.access.writable())
    };
    let at = |index: u16, s: &SubObject| Write {
        address: ObjectAddress { index, sub: s.sub },
        value: default_for(s, node),
    };
    for comm in objects
        .iter()
        .filter(|o| matches!(o.index, 0x1400..=0x15FF | 0x1800..=0x19FF))
    {
        let cob_id = writable(comm)
            .find(|s| s.sub == 1)
            .map(|s| at(comm.index, s));
        if let Some(Write {
            address,
            value: Value::U32(id),
        }) = cob_id
        {
            emit(Write {
                address,
                value: Value::U32(id | 0x8000_0000),
            });
        }
        if let Some(mapping) = objects.iter().find(|o| o.index == comm.index + 0x200) {
            let count = writable(mapping).find(|s| s.sub == 0);
            if count.is_some() {
                emit(Write {
                    address: ObjectAddress {
                        index: mapping.index,
                        sub: 0,
                    },
                    value: Value::U8(0),
                });
            }
            for s in writable(mapping).filter(|s| s.sub > 0) {
                emit(at(mapping.index, s));
            }
            if let Some(count) = count {
                emit(at(mapping.index, count));
            }
        }
        for s in writable(comm).filter(|s| s.sub > 1) {
            emit(at(comm.index, s));
        }
        if let Some(w) = cob_id {
            emit(w);
        }
    }
}

/// What servod writes to a device of `objects` at boot: the producer
/// heartbeat time 0x1017, then its PDOs as the table has them
/// ([`pdo_configuration`]).
pub fn device_configuration(
    objects: &[Object],
    node: NodeId,
    heartbeat_ms: u16,
    mut emit: impl FnMut(Write),
) {
    emit(Write {
        address: ObjectAddress {
            index: 0x1017,
            sub: 0,
        },
        value: Value::U16(heartbeat_ms),
    });
    pdo_configuration(objects, node, &mut emit);
}

/// What servod writes to the valve at boot: [`device_configuration`],
/// then device mode 0x6042 (setpoint via bus), control mode 0x6043 (the
/// torque-motor current), and the receive (command) timeout 0x1400:05.
pub fn valve_configuration(
    node: NodeId,
    heartbeat_ms: u16,
    command_timeout_ms: u16,
    mut emit: impl FnMut(Write),
) {
    use super::devices::valve;
    device_configuration(valve::OBJECTS, node, heartbeat_ms, &mut emit);
    let at = |index, sub| ObjectAddress { index, sub };
    emit(Write {
        address: at(0x6042, 0),
        value: Value::I8(valve::DEVICE_MODE_BUS),
    });
    emit(Write {
        address: at(0x6043, 0),
        value: Value::I8(valve::CONTROL_MODE_CURRENT),
    });
    emit(Write {
        address: at(0x1400, 5),
        value: Value::U16(command_timeout_ms),
    });
}

/// A sub-object's default on node `node` (`$NODEID+` added).
fn default_for(s: &SubObject, node: NodeId) -> Value {
    match (s.default, s.node_relative) {
        (Value::U32(v), true) => Value::U32(v.wrapping_add(u32::from(node.get()))),
        (Value::U16(v), true) => Value::U16(v.wrapping_add(u16::from(node.get()))),
        (v, _) => v,
    }
}

#[cfg(test)]
mod tests;
