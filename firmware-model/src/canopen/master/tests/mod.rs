//! The boot sequence against the crate's own slave stack ([`Slave`] with
//! the valve's and the sensor's tables) on a simulated bus, in simulated
//! time: every frame goes to every other station, in the order sent.

use std::collections::VecDeque;
use std::vec::Vec;

use super::*;
use crate::canopen::devices::{sensor, valve, ERROR_HISTORY_LEN};
use crate::canopen::nmt::{NmtCommand, NmtFrame, NmtTarget};
use crate::canopen::od::ObjectHooks;
use crate::canopen::slave::Slave;
use crate::canopen::Frame;

type Valve = Slave<{ valve::LEN }, ERROR_HISTORY_LEN>;

const MS: Duration = Duration::from_millis(1);
const VALVE: u8 = 0x10;

fn node(n: u8) -> NodeId {
    NodeId::new(n).unwrap()
}

fn at(index: u16, sub: u8) -> ObjectAddress {
    ObjectAddress { index, sub }
}

/// A device whose reads of one object lie (it keeps a value of its own).
#[derive(Default)]
struct Device {
    lie: Option<(ObjectAddress, Value)>,
}

impl ObjectHooks for Device {
    fn on_read(&self, address: ObjectAddress) -> Option<Value> {
        self.lie.filter(|(a, _)| *a == address).map(|(_, v)| v)
    }
}

struct Station {
    slave: Valve,
    device: Device,
    boot_at: Option<Duration>,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum From {
    Master,
    Third,
    Station(usize),
}

/// Changes (or drops) a frame station `i` sends.
type Mangle = Box<dyn FnMut(usize, &Frame) -> Option<Frame>>;
/// A third party's frame after the n-th frame on the wire.
type Inject = Box<dyn FnMut(&Frame, usize) -> Option<Frame>>;

/// The bus: the master, the stations, and what went over the wire.
struct Sim<'a> {
    now: Duration,
    master: NodeBoot<'a>,
    stations: Vec<Station>,
    queue: VecDeque<(From, Frame)>,
    log: Vec<Frame>,
    /// Mangles each frame a station sends (malformed frames, silence).
    mangle: Mangle,
    /// Frames a third party puts on the bus after the n-th frame (an NMT
    /// reset in the middle).
    inject: Inject,
}

fn valve_station(id: u8, boot_at_ms: u64) -> Station {
    Station {
        slave: Slave::new(valve::OBJECTS, node(id)).unwrap(),
        device: Device::default(),
        boot_at: Some(MS * boot_at_ms as u32),
    }
}

fn config(writes: &[Write]) -> NodeConfig<'_> {
    NodeConfig {
        node: node(VALVE),
        device_type: valve::DEVICE_TYPE,
        vendor_id: Some(0),
        product_code: Some(valve::PRODUCT_CODE),
        boot_timeout: MS * 500,
        sdo_timeout: MS * 100,
        writes,
    }
}

impl<'a> Sim<'a> {
    fn new(config: NodeConfig<'a>, stations: Vec<Station>) -> Self {
        Sim {
            now: Duration::ZERO,
            master: NodeBoot::new(config, Duration::ZERO),
            stations,
            queue: VecDeque::new(),
            log: Vec::new(),
            mangle: Box::new(|_, f| Some(*f)),
            inject: Box::new(|_, _| None),
        }
    }

    fn take(&mut self, out: BootOutput) -> Option<Result<Booted, BootError>> {
        for f in out.frames() {
            self.queue.push_back((From::Master, *f));
        }
        out.result
    }

    fn station_sends(&mut self, i: usize, f: Option<Frame>) {
        if let Some(f) = f.and_then(|f| (self.mangle)(i, &f)) {
            self.queue.push_back((From::Station(i), f));
        }
    }

    /// Runs until the master has a result, or `limit` passes.
    fn run(&mut self, limit: Duration) -> Option<Result<Booted, BootError>> {
        let mut result = None;
        while self.now <= limit {
            while let Some((from, f)) = self.queue.pop_front() {
                self.log.push(f);
                let n = self.log.len();
                if let Some(extra) = (self.inject)(&f, n) {
                    self.queue.push_back((From::Third, extra));
                }
                for i in 0..self.stations.len() {
                    if from == From::Station(i) {
                        continue;
                    }
                    let s = &mut self.stations[i];
                    let out = s.slave.on_frame(self.now, &f, &mut s.device);
                    self.station_sends(i, out.frame);
                }
                if from != From::Master {
                    let out = self.master.on_frame(self.now, &f);
                    result = result.or(self.take(out));
                }
            }
            if result.is_some() {
                return result;
            }
            self.now += MS;
            for i in 0..self.stations.len() {
                let s = &mut self.stations[i];
                let mut sent = Vec::new();
                if s.boot_at.is_some_and(|t| t <= self.now) {
                    s.boot_at = None;
                    sent.extend(s.slave.boot(self.now));
                }
                while let Some(f) = s.slave.poll(self.now) {
                    sent.push(f);
                }
                for f in sent {
                    self.station_sends(i, Some(f));
                }
            }
            let out = self.master.poll(self.now);
            result = self.take(out);
        }
        result
    }

    fn nmt_frames(&self) -> Vec<[u8; 2]> {
        self.log
            .iter()
            .filter(|f| f.id() == 0)
            .map(|f| [f.data()[0], f.data()[1]])
            .collect()
    }
}

/// The valve's configuration as servod writes it: heartbeat, PDOs as the
/// table has them, modes, the command timeout.
fn valve_writes() -> Vec<Write> {
    let mut w = Vec::new();
    valve_configuration(node(VALVE), 50, 30, |x| w.push(x));
    w
}

/// Changes the `n`-th SDO response of the valve (counting from 1) and
/// each after it as `change(n, frame)` says: `Some(replacement)` (`None`
/// drops it), or `None` to pass it unchanged.
fn sdo_responses(change: fn(u32, &Frame) -> Option<Option<Frame>>) -> Mangle {
    let mut answered = 0;
    Box::new(move |_, f| {
        if f.id() != 0x590 {
            return Some(*f);
        }
        answered += 1;
        change(answered, f).unwrap_or(Some(*f))
    })
}

fn boot_error(r: Option<Result<Booted, BootError>>) -> BootError {
    match r {
        Some(Err(e)) => e,
        other => panic!("expected a boot error, got {other:?}"),
    }
}

#[test]
fn boots_configures_and_starts_the_valve() {
    let writes = valve_writes();
    let mut sim = Sim::new(config(&writes), vec![valve_station(VALVE, 5)]);
    let booted = sim.run(MS * 1000).unwrap().unwrap();
    assert_eq!(booted.arrival, Arrival::BootUp);
    assert_eq!(booted.device_type, 0x0000_0198, "CiA 408");
    assert_eq!(booted.identity.product_code, Some(1));
    assert_eq!(booted.identity.revision, Some(0x0001_0000));
    assert_eq!(booted.identity.serial_number, Some(1));
    // On the wire: boot-up first, NMT start last.
    assert_eq!(sim.log[0].id(), 0x710);
    assert_eq!(sim.log[0].data(), &[0]);
    assert_eq!(sim.nmt_frames(), vec![[0x01, VALVE]]);
    assert_eq!(sim.log.last().unwrap().id(), 0);
    // The first request reads 0x1000 (initiate upload, 0x40).
    assert_eq!(sim.log[1].id(), 0x610);
    assert_eq!(sim.log[1].data(), &[0x40, 0x00, 0x10, 0, 0, 0, 0, 0]);
    let slave = &sim.stations[0].slave;
    assert_eq!(slave.state(), crate::canopen::nmt::SlaveState::Operational);
    let od = slave.dictionary();
    assert_eq!(od.get(at(0x1017, 0)), Ok(Value::U16(50)));
    assert_eq!(od.get(at(0x1400, 5)), Ok(Value::U16(30)));
    assert_eq!(
        od.get(at(0x1400, 1)),
        Ok(Value::U32(0x210)),
        "RPDO valid again"
    );
    assert_eq!(od.get(at(0x1A01, 0)), Ok(Value::U8(3)));
    // The PDO procedure: COB-ID invalid (bit 31) before the mapping count
    // goes to 0, valid again after it is back.
    let downloads: Vec<(ObjectAddress, u32)> = sim
        .log
        .iter()
        .filter(|f| f.id() == 0x610 && f.data()[0] & 0xE0 == 0x20)
        .map(|f| {
            let d = f.data();
            (
                at(u16::from_le_bytes([d[1], d[2]]), d[3]),
                u32::from_le_bytes([d[4], d[5], d[6], d[7]]),
            )
        })
        .collect();
    let pos = |a: ObjectAddress, v: u32| downloads.iter().position(|d| *d == (a, v)).unwrap();
    assert!(pos(at(0x1400, 1), 0x8000_0210) < pos(at(0x1600, 0), 0));
    assert!(pos(at(0x1600, 0), 0) < pos(at(0x1600, 0), 3));
    assert!(pos(at(0x1600, 0), 3) < pos(at(0x1400, 1), 0x210));
    // Heartbeats at the new period once written: 50 ms apart.
    let before = sim.now;
    sim.run(before + MS * 200);
    let beats: Vec<usize> = sim
        .log
        .iter()
        .enumerate()
        .filter(|(_, f)| f.id() == 0x710 && f.data() == [0x05])
        .map(|(i, _)| i)
        .collect();
    assert!(beats.len() >= 3, "operational heartbeats: {beats:?}");
}

#[test]
fn a_node_already_running_is_put_into_pre_operational_first() {
    let writes = valve_writes();
    let mut station = valve_station(VALVE, 0);
    let _ = station.slave.boot(Duration::ZERO);
    let start = NmtFrame {
        command: NmtCommand::Start,
        target: NmtTarget::Node(node(VALVE)),
    }
    .emit();
    let _ = station.slave.on_frame(Duration::ZERO, &start, &mut ());
    station.boot_at = None;
    let mut sim = Sim::new(config(&writes), vec![station]);
    let booted = sim.run(MS * 1000).unwrap().unwrap();
    assert_eq!(booted.arrival, Arrival::Heartbeat(NmtState::Operational));
    assert_eq!(sim.nmt_frames(), vec![[0x80, VALVE], [0x01, VALVE]]);
    let preop = sim.log.iter().position(|f| f.id() == 0).unwrap();
    let first_sdo = sim.log.iter().position(|f| f.id() == 0x610).unwrap();
    assert!(preop < first_sdo);
}

#[test]
fn a_node_that_never_boots_is_named_with_what_the_bus_showed() {
    let mut sim = Sim::new(config(&[]), vec![]);
    let e = boot_error(sim.run(MS * 1000));
    assert!(matches!(e, BootError::NeverBooted { waited, .. } if waited >= MS * 500));
    let text = e.to_string();
    assert!(text.contains("node 0x10"), "{text}");
    assert!(text.contains("nothing at all"), "{text}");

    // Only the sensor (0x11) is there.
    let sensor_station = Station {
        slave: Slave::new(sensor::OBJECTS, node(0x11)).unwrap(),
        device: Device::default(),
        boot_at: Some(MS),
    };
    // (a sensor in a valve-sized store: the store holds more than needed)
    let mut sim = Sim::new(config(&[]), vec![sensor_station]);
    let e = boot_error(sim.run(MS * 1000));
    let BootError::NeverBooted { seen, .. } = e else {
        panic!("{e:?}")
    };
    assert_eq!(seen.nodes().collect::<Vec<_>>(), vec![0x11]);
    assert!(e
        .to_string()
        .contains("only other nodes were seen (heartbeat or boot-up of 0x11)"));

    let mut sim = Sim::new(config(&[]), vec![]);
    sim.master.on_unacknowledged();
    let e = boot_error(sim.run(MS * 1000));
    assert!(e.to_string().contains("no other node acknowledges"), "{e}");
}

#[test]
fn the_wrong_device_type_or_identity_is_refused_before_anything_is_written() {
    let writes = valve_writes();
    let mut c = config(&writes);
    c.device_type = sensor::DEVICE_TYPE;
    let mut sim = Sim::new(c, vec![valve_station(VALVE, 1)]);
    let e = boot_error(sim.run(MS * 1000));
    assert_eq!(
        e,
        BootError::DeviceType {
            node: node(VALVE),
            expected: 0x0008_0196,
            found: 0x0000_0198
        }
    );
    assert!(e.to_string().contains("0x00000198"), "{e}");
    assert!(sim
        .log
        .iter()
        .all(|f| !(f.id() == 0x610 && f.data()[0] & 0xE0 == 0x20)));
    assert!(sim.nmt_frames().is_empty(), "never started");

    let mut c = config(&writes);
    c.product_code = Some(0x99);
    let mut sim = Sim::new(c, vec![valve_station(VALVE, 1)]);
    let e = boot_error(sim.run(MS * 1000));
    assert_eq!(
        e,
        BootError::Identity {
            node: node(VALVE),
            field: IdentityField::ProductCode,
            expected: 0x99,
            found: Some(1)
        }
    );
    assert!(e.to_string().contains("product code 0x1018:02"), "{e}");

    let mut c = config(&writes);
    c.vendor_id = Some(0x0000_0123);
    let mut sim = Sim::new(c, vec![valve_station(VALVE, 1)]);
    let e = boot_error(sim.run(MS * 1000));
    assert!(matches!(
        e,
        BootError::Identity {
            field: IdentityField::VendorId,
            found: Some(0),
            ..
        }
    ));
}

#[test]
fn an_sdo_abort_names_node_object_and_code_and_the_node_is_not_started() {
    let writes = [
        Write {
            address: at(0x1017, 0),
            value: Value::U16(50),
        },
        Write {
            address: at(0x6042, 0),
            value: Value::I8(2),
        },
    ];
    let mut sim = Sim::new(config(&writes), vec![valve_station(VALVE, 1)]);
    let e = boot_error(sim.run(MS * 1000));
    let BootError::Sdo(sdo) = e else {
        panic!("{e:?}")
    };
    assert_eq!(sdo.address, at(0x6042, 0));
    assert_eq!(sdo.by, crate::canopen::sdo::Side::Server);
    assert_eq!(sdo.abort.code(), 0x0609_0031, "value too high");
    let text = e.to_string();
    assert!(
        text.contains("0x10") && text.contains("0x6042:00"),
        "{text}"
    );
    assert!(sim.nmt_frames().is_empty());

    let writes = [Write {
        address: at(0x2FFF, 0),
        value: Value::U8(1),
    }];
    let mut sim = Sim::new(config(&writes), vec![valve_station(VALVE, 1)]);
    let BootError::Sdo(sdo) = boot_error(sim.run(MS * 1000)) else {
        panic!()
    };
    assert_eq!(sdo.abort.code(), 0x0602_0000);
}

#[test]
fn a_node_that_stops_answering_times_out() {
    let writes = valve_writes();
    let mut sim = Sim::new(config(&writes), vec![valve_station(VALVE, 1)]);
    // Answers 0x1000, then nothing more over SDO.
    sim.mangle = sdo_responses(|n, _| (n > 1).then_some(None));
    let e = boot_error(sim.run(MS * 1000));
    let BootError::Sdo(sdo) = e else {
        panic!("{e:?}")
    };
    assert_eq!(sdo.abort.code(), 0x0504_0000);
    assert_eq!(sdo.by, crate::canopen::sdo::Side::Client);
    assert_eq!(sdo.address, at(0x1018, 1));
    // The client told the node: an abort frame 0x05040000 went out.
    assert!(sim
        .log
        .iter()
        .any(|f| f.id() == 0x610 && f.data()[0] == 0x80 && f.data()[4..] == [0, 0, 4, 5]));
    assert!(sim.nmt_frames().is_empty());
}

#[test]
fn a_malformed_sdo_response_is_an_error_naming_the_object() {
    let writes = valve_writes();
    let mut sim = Sim::new(config(&writes), vec![valve_station(VALVE, 1)]);
    // The third response is cut to 5 bytes.
    sim.mangle = sdo_responses(|n, f| (n == 3).then(|| Frame::new(f.id(), &f.data()[..5])));
    let BootError::Sdo(sdo) = boot_error(sim.run(MS * 1000)) else {
        panic!()
    };
    assert_eq!(sdo.address, at(0x1018, 2));
    assert_eq!(sdo.by, crate::canopen::sdo::Side::Client);
    assert_eq!(sdo.abort.code(), 0x0504_0001, "command specifier");
    assert!(sim.nmt_frames().is_empty());
}

/// The valve answers the upload of 0x1000 segmented (`initiate`, the
/// first byte of its answer) and then `segment` (its answer to the
/// master's first segment request); the boot error.
fn segmented_device_type(initiate: [u8; 8], segment: [u8; 8]) -> (BootError, Vec<[u8; 2]>) {
    let writes = valve_writes();
    let mut sim = Sim::new(config(&writes), vec![valve_station(VALVE, 1)]);
    let mut answered = 0;
    sim.mangle = Box::new(move |_, f| {
        if f.id() != 0x590 {
            return Some(*f);
        }
        answered += 1;
        match answered {
            1 => Frame::new(f.id(), &initiate),
            2 => Frame::new(f.id(), &segment),
            _ => Some(*f),
        }
    });
    (boot_error(sim.run(MS * 1000)), sim.nmt_frames())
}

#[test]
fn a_segmented_answer_with_a_wrong_toggle_or_too_long_names_node_object_and_code() {
    // 0x1000 announced as 4 bytes, segmented; the first segment has the
    // toggle bit 1 where 0 is due (0x17: toggle, 3 bytes unused, last).
    let init_4 = [0x41, 0x00, 0x10, 0x00, 4, 0, 0, 0];
    let bad_toggle = [0x17, 0x98, 0x01, 0x00, 0x00, 0, 0, 0];
    // More in the last segment than the 2 bytes announced (0x07: toggle 0,
    // 3 bytes unused, last: 4 bytes).
    let init_2 = [0x41, 0x00, 0x10, 0x00, 2, 0, 0, 0];
    let four_bytes = [0x07, 0x98, 0x01, 0x00, 0x00, 0, 0, 0];
    // 20 bytes announced for a transfer of at most BOOT_SDO_BYTES.
    let init_20 = [0x41, 0x00, 0x10, 0x00, 20, 0, 0, 0];
    let cases = [
        (init_4, bad_toggle, 0x0503_0000, "toggle bit"),
        (init_2, four_bytes, 0x0607_0012, "too high"),
        (init_20, bad_toggle, 0x0504_0005, "memory"),
    ];
    for (initiate, segment, code, meaning) in cases {
        let (e, nmt) = segmented_device_type(initiate, segment);
        let BootError::Sdo(sdo) = e else {
            panic!("{e:?}")
        };
        assert_eq!(sdo.node, node(VALVE));
        assert_eq!(sdo.address, at(0x1000, 0));
        assert_eq!(sdo.abort.code(), code, "{e}");
        let text = e.to_string();
        for needle in ["node 0x10", "0x1000:00", &format!("{code:#010x}"), meaning] {
            assert!(text.contains(needle), "no {needle:?} in {text}");
        }
        assert!(nmt.is_empty(), "a node that failed is not started: {nmt:?}");
    }
}

#[test]
fn two_devices_on_one_node_id_are_found_out() {
    let writes = valve_writes();
    let mut sim = Sim::new(
        config(&writes),
        vec![valve_station(VALVE, 1), valve_station(VALVE, 1)],
    );
    let e = boot_error(sim.run(MS * 1000));
    assert!(
        matches!(e, BootError::AnsweredTwice { node: n, .. } if n == node(VALVE)),
        "{e:?}"
    );
    assert!(e.to_string().contains("two devices"), "{e}");
    assert!(sim.nmt_frames().is_empty());
}

#[test]
fn a_value_that_does_not_stick_fails_the_read_back() {
    let writes = valve_writes();
    let mut station = valve_station(VALVE, 1);
    station.device.lie = Some((at(0x1400, 5), Value::U16(20)));
    let mut sim = Sim::new(config(&writes), vec![station]);
    let e = boot_error(sim.run(MS * 1000));
    assert_eq!(
        e,
        BootError::ReadBack {
            node: node(VALVE),
            address: at(0x1400, 5),
            wrote: Value::U16(30),
            read: Value::U16(20)
        }
    );
    assert!(sim.nmt_frames().is_empty());
}

#[test]
fn a_reset_in_the_middle_starts_the_configuration_again() {
    let writes = valve_writes();
    let mut sim = Sim::new(config(&writes), vec![valve_station(VALVE, 1)]);
    let reset = NmtFrame {
        command: NmtCommand::ResetNode,
        target: NmtTarget::Node(node(VALVE)),
    }
    .emit();
    sim.inject = Box::new(move |_, n| (n == 20).then_some(reset));
    let booted = sim.run(MS * 2000).unwrap().unwrap();
    assert_eq!(booted.arrival, Arrival::BootUp);
    let boot_ups = sim
        .log
        .iter()
        .filter(|f| f.id() == 0x710 && f.data() == [0])
        .count();
    assert_eq!(boot_ups, 2);
    let od = sim.stations[0].slave.dictionary();
    assert_eq!(
        od.get(at(0x1017, 0)),
        Ok(Value::U16(50)),
        "written after the reset"
    );
    assert_eq!(od.get(at(0x1400, 5)), Ok(Value::U16(30)));

    // A node that resets whenever its heartbeat time is written is given
    // up after MAX_RESTARTS.
    let mut sim = Sim::new(config(&writes), vec![valve_station(VALVE, 1)]);
    sim.inject = Box::new(move |f, _| {
        (f.id() == 0x610 && f.data()[..4] == [0x2B, 0x17, 0x10, 0]).then_some(reset)
    });
    let e = boot_error(sim.run(MS * 2000));
    assert!(
        matches!(e, BootError::KeepsResetting { count: 4, .. }),
        "{e:?}"
    );
}

#[test]
fn pdo_configuration_is_the_tables_and_restores_its_defaults() {
    let mut writes = Vec::new();
    pdo_configuration(valve::OBJECTS, node(VALVE), |w| writes.push(w));
    let mut od =
        crate::canopen::od::Dictionary::<{ valve::LEN }>::new(valve::OBJECTS, node(VALVE)).unwrap();
    let fresh = od.clone();
    for w in &writes {
        let mut bytes = [0u8; 8];
        let n = w.value.write_le(&mut bytes);
        od.write(w.address, &bytes[..n], &mut ()).unwrap();
    }
    assert_eq!(od, fresh, "the final values are the table's defaults");
    // Every PDO: 0x1400, 0x1800, 0x1801.
    let invalidated: Vec<u16> = writes
        .iter()
        .filter(|w| matches!(w.value, Value::U32(v) if v & 0x8000_0000 != 0))
        .map(|w| w.address.index)
        .collect();
    assert_eq!(invalidated, vec![0x1400, 0x1800, 0x1801]);
}

mod late_answer;
