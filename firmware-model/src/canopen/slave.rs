//! A CANopen slave node's communication stack in one piece: NMT slave,
//! heartbeat producer, SDO server, EMCY producer and the dictionary, with
//! the CiA 301 objects wired to what they control (0x1017 restarts the
//! heartbeat, 0x1001 and 0x1003 are the EMCY producer's register and
//! history). The device (hil-sim's valve or sensor) adds its own objects'
//! behaviour through [`ObjectHooks`] and acts on the returned
//! [`NmtAction`].
//!
//! ```text
//! Slave::new(table, node)   initialising
//! boot(now)                 → boot-up (0x700+n, [0]); pre-operational
//! on_frame(now, f, hooks)   NMT → state / reset (+ boot-up); SDO → response
//! poll(now)                 → heartbeat when due, SDO server timeout abort
//! raise / reset_errors      → EMCY (0x080+n) unless stopped
//! ```

use super::emcy::EmcyProducer;
use super::heartbeat::Producer;
use super::nmt::{NmtAction, NmtSlave, SlaveState};
use super::od::{Dictionary, Object, ObjectAddress, ObjectHooks, TableError, Value};
use super::sdo::{SdoAbort, SdoServer};
use super::{Duration, Frame, NodeId};

/// 0x1017.
const HEARTBEAT_TIME: ObjectAddress = ObjectAddress {
    index: 0x1017,
    sub: 0,
};

/// How long the SDO server waits for the next segment request.
pub const SDO_SERVER_TIMEOUT: Duration = Duration::from_millis(1000);

/// What [`Slave::on_frame`] produced.
#[derive(Debug, Clone, Copy, PartialEq)]
#[must_use = "the frame must be sent and the NMT action applied"]
pub struct SlaveOutput {
    /// An SDO response, or the boot-up message after a reset.
    pub frame: Option<Frame>,
    /// What NMT asked for (the dictionary and the stack have already done
    /// their part of a reset; the device resets its application on
    /// [`NmtAction::ResetNode`]).
    pub nmt: NmtAction,
}

/// The communication stack of one node with a dictionary of `N`
/// sub-objects and an error history of `H` entries.
#[derive(Debug, Clone, PartialEq)]
pub struct Slave<const N: usize, const H: usize> {
    nmt: NmtSlave,
    heartbeat: Producer,
    sdo: SdoServer,
    emcy: EmcyProducer<H>,
    od: Dictionary<N>,
}

/// The CiA 301 objects the stack itself serves, then the device's.
struct Hooks<'a, const H: usize, D> {
    emcy: &'a mut EmcyProducer<H>,
    heartbeat: &'a mut Producer,
    now: Duration,
    device: &'a mut D,
}

impl<const H: usize, D: ObjectHooks> ObjectHooks for Hooks<'_, H, D> {
    fn on_read(&self, address: ObjectAddress) -> Option<Value> {
        match (address.index, address.sub) {
            (0x1001, 0) => Some(Value::U8(self.emcy.error_register())),
            (0x1003, 0) => Some(Value::U8(self.emcy.history_len())),
            (0x1003, sub) => Some(Value::U32(self.emcy.history(sub).unwrap_or(0))),
            _ => self.device.on_read(address),
        }
    }

    fn on_write(&mut self, address: ObjectAddress, value: Value) -> Result<(), SdoAbort> {
        match (address.index, address.sub, value) {
            (0x1017, 0, Value::U16(ms)) => {
                self.heartbeat.set_period_ms(ms, self.now);
                Ok(())
            }
            (0x1003, 0, Value::U8(n)) => self.emcy.write_history_len(n),
            _ => self.device.on_write(address, value),
        }
    }
}

impl<const N: usize, const H: usize> Slave<N, H> {
    /// A node with dictionary `objects`, initialising (call
    /// [`Slave::boot`]).
    pub fn new(objects: &'static [Object], node: NodeId) -> Result<Self, TableError> {
        let od = Dictionary::new(objects, node)?;
        let mut s = Slave {
            nmt: NmtSlave::new(node),
            heartbeat: Producer::new(node, 0, Duration::ZERO),
            sdo: SdoServer::new(node, SDO_SERVER_TIMEOUT),
            emcy: EmcyProducer::new(node),
            od,
        };
        s.restart_heartbeat(Duration::ZERO);
        Ok(s)
    }

    /// Its NMT state.
    pub fn state(&self) -> SlaveState {
        self.nmt.state()
    }

    /// Whether its PDOs may run (operational).
    pub fn pdo_allowed(&self) -> bool {
        self.nmt.pdo_allowed()
    }

    /// The dictionary (the device reads its configuration from it and sets
    /// its actual values in it).
    pub fn dictionary(&self) -> &Dictionary<N> {
        &self.od
    }

    /// The dictionary, for the device's own [`Dictionary::set`].
    pub fn dictionary_mut(&mut self) -> &mut Dictionary<N> {
        &mut self.od
    }

    /// The EMCY producer (error register, history).
    pub fn emcy(&self) -> &EmcyProducer<H> {
        &self.emcy
    }

    /// Ends initialisation: the boot-up message; heartbeats follow every
    /// 0x1017 ms from `now`. `None` unless initialising.
    #[must_use = "the boot-up message must be sent"]
    pub fn boot(&mut self, now: Duration) -> Option<Frame> {
        let f = self.nmt.boot()?;
        self.restart_heartbeat(now);
        Some(f)
    }

    /// Takes a received frame: NMT commands (a reset restores the
    /// dictionary and boots again, returning the boot-up message) and, in
    /// pre-operational and operational, SDO requests.
    pub fn on_frame(
        &mut self,
        now: Duration,
        frame: &Frame,
        device: &mut impl ObjectHooks,
    ) -> SlaveOutput {
        let nmt = self.nmt.on_frame(frame);
        match nmt {
            NmtAction::ResetNode | NmtAction::ResetCommunication => {
                if nmt == NmtAction::ResetNode {
                    self.od.reset_node();
                    self.emcy = EmcyProducer::new(self.nmt.node());
                } else {
                    self.od.reset_communication();
                }
                self.sdo.reset();
                return SlaveOutput {
                    frame: self.boot(now),
                    nmt,
                };
            }
            NmtAction::Changed { to, .. } => {
                // Stopped serves no SDO: a transfer in progress ends there.
                if to == SlaveState::Stopped {
                    self.sdo.reset();
                }
                return SlaveOutput { frame: None, nmt };
            }
            NmtAction::None => {}
        }
        if !self.nmt.sdo_allowed() {
            return SlaveOutput { frame: None, nmt };
        }
        let mut hooks = Hooks {
            emcy: &mut self.emcy,
            heartbeat: &mut self.heartbeat,
            now,
            device,
        };
        SlaveOutput {
            frame: self.sdo.on_frame(now, frame, &mut self.od, &mut hooks),
            nmt,
        }
    }

    /// The next frame due at `now` (a heartbeat, or the SDO server's
    /// timeout abort); call until `None`.
    #[must_use = "the frame must be sent"]
    pub fn poll(&mut self, now: Duration) -> Option<Frame> {
        if self.nmt.state() == SlaveState::Initialising {
            return None;
        }
        if let Some(f) = self.heartbeat.poll(now, self.nmt.state().heartbeat()) {
            return Some(f);
        }
        self.sdo.poll(now)
    }

    /// When [`Slave::poll`] next has something to send.
    pub fn poll_timeout(&self) -> Option<Duration> {
        if self.nmt.state() == SlaveState::Initialising {
            return None;
        }
        match (self.heartbeat.poll_timeout(), self.sdo.poll_timeout()) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// Records an error (see [`EmcyProducer::raise`]); the EMCY to send,
    /// unless the node is stopped or initialising (the error is recorded
    /// all the same).
    #[must_use = "the EMCY must be sent"]
    pub fn raise(&mut self, error_code: u16, register_bits: u8, vendor: [u8; 5]) -> Option<Frame> {
        let f = self.emcy.raise(error_code, register_bits, vendor);
        self.nmt.emcy_allowed().then_some(f)
    }

    /// All errors are gone: the EMCY "error reset", unless stopped.
    #[must_use = "the EMCY must be sent"]
    pub fn reset_errors(&mut self) -> Option<Frame> {
        let f = self.emcy.reset();
        self.nmt.emcy_allowed().then_some(f)
    }

    fn restart_heartbeat(&mut self, now: Duration) {
        let ms = match self.od.get(HEARTBEAT_TIME) {
            Ok(Value::U16(ms)) => ms,
            _ => 0,
        };
        self.heartbeat = Producer::new(self.nmt.node(), ms, now);
    }
}
