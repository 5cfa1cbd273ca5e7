//! The nodes as CANopen devices, in process on the open-loop Pair in
//! simulated time: boot into pre-operational (no SYNC answers until an NMT
//! start), NMT reset → boot-up and defaults again, SDO writes that change
//! the node (0x1017 the heartbeat period, 0x1400:05 when the valve trips,
//! the PDOs), rejected writes that change nothing, the live objects and
//! the EMCY history. The SDO side is firmware-model's `SdoClient`.

use std::time::Duration;

use firmware_model::canopen::od::ObjectAddress;
use firmware_model::canopen::sdo::{DownloadMode, Response, SdoAbort, SdoClient};
use firmware_model::canopen::NodeId;
use firmware_model::plant::SensorConfig;
use firmware_model::protocol::{ControlWord, Frame, Message, StatusWord};
use firmware_model::rig_file::RigFile;
use hil_sim::fault_config::FaultConfig;
use hil_sim::faults::WireFrame;
use hil_sim::node::{Clock, DeviceState, NmtStartup, NodeConfig};
use hil_sim::pair::{Pair, Sender};

const MS: Duration = Duration::from_millis(1);
const VALVE: u8 = 0x10;
const SENSOR: u8 = 0x20;

fn pair(nmt: NmtStartup, clock: Clock) -> Pair {
    let mut file = RigFile::FIG11;
    file.sensors = SensorConfig::IDEAL;
    let config = NodeConfig {
        nmt,
        clock,
        ..NodeConfig::default()
    };
    Pair::open_loop_rig(config, &file, FaultConfig::NONE).unwrap()
}

fn sync_clock() -> Clock {
    Clock::Sync { period_s: 1e-3 }
}

/// The data frames the nodes sent from log index `from` on.
fn node_frames(h: &Pair, from: usize) -> Vec<(Duration, Frame)> {
    h.log[from..]
        .iter()
        .filter(|t| t.from == Sender::Nodes)
        .filter_map(|t| match t.frame {
            WireFrame::Data(f) => Some((t.at, f)),
            WireFrame::Error(_) => None,
        })
        .collect()
}

fn nmt(h: &mut Pair, command: u8, node: u8) {
    h.inject(Frame::new(0x000, &[command, node]).unwrap());
}

type Client = SdoClient<1, 64>;

fn at(index: u16, sub: u8) -> ObjectAddress {
    ObjectAddress { index, sub }
}

/// Runs one transfer that `client` has begun with `request` over the bus.
fn run(
    h: &mut Pair,
    client: &mut Client,
    node: u8,
    mut request: Frame,
) -> Result<Vec<u8>, SdoAbort> {
    loop {
        let mark = h.log.len();
        h.inject(request);
        let response = node_frames(h, mark)
            .into_iter()
            .map(|(_, f)| f)
            .find(|f| f.id() == 0x580 + u16::from(node))
            .expect("the node answers every SDO request at once");
        let out = client.on_frame(h.now, &response);
        if let Some(done) = out.completed {
            return match done.result {
                Ok(Response::Uploaded(data)) => Ok(data.as_bytes().to_vec()),
                Ok(Response::Downloaded) => Ok(Vec::new()),
                Err(e) => Err(e.abort),
            };
        }
        request = out
            .frame
            .expect("an unfinished transfer has a next request");
    }
}

fn read(h: &mut Pair, node: u8, index: u16, sub: u8) -> Result<Vec<u8>, SdoAbort> {
    let mut client = Client::new(Duration::from_secs(1));
    let id = NodeId::new(node).unwrap();
    let first = client.start_upload(h.now, id, at(index, sub)).unwrap();
    run(h, &mut client, node, first)
}

fn write(h: &mut Pair, node: u8, index: u16, sub: u8, bytes: &[u8]) -> Result<(), SdoAbort> {
    let mut client = Client::new(Duration::from_secs(1));
    let id = NodeId::new(node).unwrap();
    let first = client
        .start_download(h.now, id, at(index, sub), bytes, DownloadMode::Auto)
        .unwrap();
    run(h, &mut client, node, first).map(|_| ())
}

fn read_u32(h: &mut Pair, node: u8, index: u16, sub: u8) -> u32 {
    let bytes = read(h, node, index, sub).unwrap();
    let mut word = [0u8; 4];
    word[..bytes.len()].copy_from_slice(&bytes);
    u32::from_le_bytes(word)
}

/// The heartbeat states (byte 0 of 0x700 + node) from log index `from`.
fn heartbeats(h: &Pair, from: usize, node: u8) -> Vec<(Duration, u8)> {
    node_frames(h, from)
        .into_iter()
        .filter(|(_, f)| f.id() == 0x700 + u16::from(node))
        .map(|(t, f)| (t, f.data()[0]))
        .collect()
}

/// The ids of the frames the nodes answered a SYNC with.
fn sync_answer_ids(h: &mut Pair) -> Vec<u16> {
    let mark = h.log.len();
    h.inject_sync();
    node_frames(h, mark)
        .into_iter()
        .map(|(_, f)| f.id())
        .collect()
}

const SYNC_ANSWER: [u16; 3] = [0x190, 0x1A0, 0x290];

#[test]
fn boots_into_pre_operational_and_answers_no_sync_until_started() {
    let mut h = pair(NmtStartup::PreOperational, sync_clock());
    let boot: Vec<_> = node_frames(&h, 0)
        .into_iter()
        .map(|(_, f)| (f.id(), f.data().to_vec()))
        .collect();
    assert_eq!(boot, vec![(0x710, vec![0]), (0x720, vec![0])]);
    h.drive_for(250 * MS);
    // Pre-operational is 0x7F in the heartbeats.
    assert_eq!(
        heartbeats(&h, 0, VALVE),
        vec![(Duration::ZERO, 0), (100 * MS, 0x7F), (200 * MS, 0x7F)]
    );
    assert!(sync_answer_ids(&mut h).is_empty());
    let counter = h.inject_sync();
    h.inject_command(counter, ControlWord::ACTIVE, 0.01);
    assert_eq!(
        h.nodes.state().valve.state,
        DeviceState::Disabled,
        "commands are ignored"
    );
    assert_eq!(h.nodes.counters().pdo_ignored, 3);
    // SDO works in pre-operational.
    assert_eq!(read_u32(&mut h, VALVE, 0x1000, 0), 0x0000_0198);
    assert_eq!(read_u32(&mut h, SENSOR, 0x1000, 0), 0x0008_0196);
    nmt(&mut h, 0x01, 0);
    assert_eq!(sync_answer_ids(&mut h), SYNC_ANSWER);
    let mark = h.log.len();
    h.drive_for(100 * MS);
    assert_eq!(heartbeats(&h, mark, VALVE), vec![(300 * MS, 5)]);
    // Stopped: no PDOs, no SDO, heartbeat 4.
    nmt(&mut h, 0x02, VALVE);
    assert_eq!(
        sync_answer_ids(&mut h),
        vec![0x1A0],
        "only the sensor answers"
    );
    let mark = h.log.len();
    let mut client = Client::new(Duration::from_secs(1));
    h.inject(
        client
            .start_upload(h.now, NodeId::new(VALVE).unwrap(), at(0x1000, 0))
            .unwrap(),
    );
    assert!(
        node_frames(&h, mark).is_empty(),
        "a stopped node serves no SDO"
    );
    h.drive_for(100 * MS);
    assert_eq!(heartbeats(&h, mark, VALVE), vec![(400 * MS, 4)]);
}

#[test]
fn auto_start_is_operational_after_the_boot_up() {
    let mut h = pair(NmtStartup::AutoStart, sync_clock());
    assert_eq!(sync_answer_ids(&mut h), SYNC_ANSWER);
    h.drive_for(100 * MS);
    assert_eq!(
        heartbeats(&h, 0, VALVE),
        vec![(Duration::ZERO, 0), (100 * MS, 5)]
    );
}

#[test]
fn nmt_reset_boots_again_with_the_defaults() {
    let mut h = pair(NmtStartup::AutoStart, sync_clock());
    write(&mut h, VALVE, 0x1017, 0, &250u16.to_le_bytes()).unwrap();
    write(&mut h, VALVE, 0x1400, 5, &50u16.to_le_bytes()).unwrap();
    let counter = h.inject_sync();
    h.inject_command(counter, ControlWord::ACTIVE, 0.01);
    assert_eq!(h.nodes.state().valve.state, DeviceState::Active);
    let mark = h.log.len();
    nmt(&mut h, 0x81, VALVE);
    let after: Vec<_> = node_frames(&h, mark)
        .into_iter()
        .map(|(_, f)| (f.id(), f.data().to_vec()))
        .collect();
    assert_eq!(
        after,
        vec![(0x710, vec![0])],
        "a new boot-up of the valve only"
    );
    assert_eq!(
        h.nodes.state().valve.state,
        DeviceState::Disabled,
        "the device was reset"
    );
    assert_eq!(read_u32(&mut h, VALVE, 0x1017, 0), 100);
    assert_eq!(read_u32(&mut h, VALVE, 0x1400, 5), 20);
    assert_eq!(
        read_u32(&mut h, VALVE, 0x6040, 0),
        0,
        "no command since the reset"
    );
    // Pre-operational after a reset, even with auto-start; the sensor runs on.
    assert_eq!(sync_answer_ids(&mut h), vec![0x1A0]);
    let t = h.now;
    h.drive_for(100 * MS);
    assert_eq!(
        heartbeats(&h, mark, VALVE),
        vec![(t, 0), (t + 100 * MS, 0x7F)],
        "boot-up, then pre-operational at the default 100 ms"
    );
    nmt(&mut h, 0x01, VALVE);
    assert_eq!(sync_answer_ids(&mut h), SYNC_ANSWER);
    // Reset communication: 0x1017 back too, a boot-up again.
    write(&mut h, SENSOR, 0x1017, 0, &30u16.to_le_bytes()).unwrap();
    let mark = h.log.len();
    nmt(&mut h, 0x82, 0);
    let boots: Vec<_> = node_frames(&h, mark)
        .into_iter()
        .map(|(_, f)| f.id())
        .collect();
    assert_eq!(boots, vec![0x710, 0x720]);
    assert_eq!(read_u32(&mut h, SENSOR, 0x1017, 0), 100);
}

#[test]
fn a_0x1017_write_changes_the_heartbeat_period() {
    let mut h = pair(NmtStartup::AutoStart, sync_clock());
    h.drive_for(50 * MS);
    write(&mut h, VALVE, 0x1017, 0, &250u16.to_le_bytes()).unwrap();
    assert_eq!(read_u32(&mut h, VALVE, 0x1017, 0), 250);
    let mark = h.log.len();
    h.drive_for(1000 * MS);
    let valve: Vec<_> = heartbeats(&h, mark, VALVE)
        .into_iter()
        .map(|(t, _)| t)
        .collect();
    assert_eq!(valve, [300, 550, 800, 1050].map(|ms| ms * MS));
    let sensor = heartbeats(&h, mark, SENSOR);
    assert_eq!(sensor.len(), 10, "the sensor keeps its 100 ms: {sensor:?}");
    // 0 turns it off.
    write(&mut h, VALVE, 0x1017, 0, &0u16.to_le_bytes()).unwrap();
    let mark = h.log.len();
    h.drive_for(1000 * MS);
    assert!(heartbeats(&h, mark, VALVE).is_empty());
}

/// SYNC cycles after the last command until the valve reports FAULT.
fn cycles_to_trip(h: &mut Pair) -> usize {
    h.open_loop_cycle(Some((ControlWord::ACTIVE, 0.0)), MS);
    for k in 1..=500 {
        h.open_loop_cycle(None, MS);
        if h.nodes.state().valve.state == DeviceState::Fault {
            return k;
        }
    }
    usize::MAX
}

#[test]
fn a_command_timeout_write_changes_when_the_valve_trips() {
    let mut h = pair(NmtStartup::AutoStart, sync_clock());
    assert_eq!(read_u32(&mut h, VALVE, 0x1400, 5), 20);
    assert_eq!(cycles_to_trip(&mut h), 21);
    let mut h = pair(NmtStartup::AutoStart, sync_clock());
    write(&mut h, VALVE, 0x1400, 5, &50u16.to_le_bytes()).unwrap();
    assert_eq!(h.nodes.timeout_syncs(), Some(50));
    assert_eq!(cycles_to_trip(&mut h), 51);
    // The EMCY went through the stack: 0x1001 and the history.
    assert_eq!(read_u32(&mut h, VALVE, 0x1001, 0), 0x11);
    assert_eq!(read_u32(&mut h, VALVE, 0x1003, 0), 1);
    assert_eq!(read_u32(&mut h, VALVE, 0x1003, 1), 0x8130);
    let emcy: Vec<_> = node_frames(&h, 0)
        .into_iter()
        .filter(|(_, f)| f.id() == 0x090)
        .map(|(_, f)| f.data().to_vec())
        .collect();
    assert_eq!(emcy, vec![vec![0x30, 0x81, 0x11, 0, 0, 0, 0, 0]]);
    // 0: off.
    let mut h = pair(NmtStartup::AutoStart, sync_clock());
    write(&mut h, VALVE, 0x1400, 5, &0u16.to_le_bytes()).unwrap();
    assert_eq!(h.nodes.timeout_syncs(), None);
    assert_eq!(cycles_to_trip(&mut h), usize::MAX);
}

#[test]
fn rejected_writes_leave_the_dictionary_unchanged() {
    let mut h = pair(NmtStartup::AutoStart, sync_clock());
    let mapping = |h: &mut Pair| {
        (0..=3)
            .map(|sub| read_u32(h, VALVE, 0x1600, sub))
            .collect::<Vec<_>>()
    };
    let before = mapping(&mut h);
    assert_eq!(before, vec![3, 0x6040_0010, 0x2000_0020, 0x2001_0008]);
    let abort = |h: &mut Pair, index, sub, bytes: &[u8]| {
        write(h, VALVE, index, sub, bytes).unwrap_err().code()
    };
    // Entries only while the count is 0.
    assert_eq!(
        abort(&mut h, 0x1600, 1, &0x6300_0110u32.to_le_bytes()),
        0x0601_0000
    );
    write(&mut h, VALVE, 0x1600, 0, &[0]).unwrap();
    // A non-mappable object; a mappable one of the wrong length.
    assert_eq!(
        abort(&mut h, 0x1600, 1, &0x1017_0010u32.to_le_bytes()),
        0x0604_0041
    );
    assert_eq!(
        abort(&mut h, 0x1600, 1, &0x2000_0010u32.to_le_bytes()),
        0x0604_0041
    );
    // Disabled: commands are not applied.
    let counter = h.inject_sync();
    h.inject_command(counter, ControlWord::ACTIVE, 0.01);
    assert_eq!(h.nodes.state().valve.state, DeviceState::Disabled);
    // Three 32-bit objects exceed the 64-bit frame.
    for sub in 1..=3 {
        write(&mut h, VALVE, 0x1600, sub, &0x2000_0020u32.to_le_bytes()).unwrap();
    }
    assert_eq!(abort(&mut h, 0x1600, 0, &[3]), 0x0604_0042);
    // Mappable and short enough, but not the codec's valve_command.
    write(&mut h, VALVE, 0x1600, 1, &0x6300_0110u32.to_le_bytes()).unwrap();
    write(&mut h, VALVE, 0x1600, 2, &0x6040_0010u32.to_le_bytes()).unwrap();
    write(&mut h, VALVE, 0x1600, 3, &0x2001_0008u32.to_le_bytes()).unwrap();
    assert_eq!(abort(&mut h, 0x1600, 0, &[3]), 0x0604_0041);
    assert_eq!(abort(&mut h, 0x1600, 0, &[2]), 0x0604_0041);
    assert_eq!(
        read_u32(&mut h, VALVE, 0x1600, 0),
        0,
        "the refused count is not stored"
    );
    // The codec's layout enables it again.
    for (sub, entry) in (1..=3).zip(&before[1..]) {
        write(&mut h, VALVE, 0x1600, sub, &entry.to_le_bytes()).unwrap();
    }
    write(&mut h, VALVE, 0x1600, 0, &[3]).unwrap();
    assert_eq!(mapping(&mut h), before);
    let counter = h.inject_sync();
    h.inject_command(counter, ControlWord::ACTIVE, 0.01);
    assert_eq!(h.nodes.state().valve.state, DeviceState::Active);
    // Another COB-ID; RPDO objects and the spool setpoint; no such object.
    assert_eq!(
        abort(&mut h, 0x1400, 1, &0x211u32.to_le_bytes()),
        0x0609_0030
    );
    assert_eq!(abort(&mut h, 0x6040, 0, &0u16.to_le_bytes()), 0x0800_0022);
    assert_eq!(abort(&mut h, 0x6300, 1, &0i16.to_le_bytes()), 0x0800_0022);
    assert_eq!(abort(&mut h, 0x3000, 0, &[1]), 0x0602_0000);
    assert_eq!(abort(&mut h, 0x6042, 0, &[2]), 0x0609_0031);
    assert_eq!(read_u32(&mut h, VALVE, 0x1400, 1), 0x210);
    assert_eq!(read_u32(&mut h, VALVE, 0x6042, 0), 1);
    // The TPDO's valid bit: set, the valve's status is not sent.
    write(&mut h, VALVE, 0x1800, 1, &0xC000_0190u32.to_le_bytes()).unwrap();
    assert_eq!(sync_answer_ids(&mut h), vec![0x1A0, 0x290]);
    write(&mut h, VALVE, 0x1800, 1, &0x4000_0190u32.to_le_bytes()).unwrap();
    assert_eq!(sync_answer_ids(&mut h), SYNC_ANSWER);
}

#[test]
fn the_device_objects_reflect_the_state() {
    let mut h = pair(NmtStartup::AutoStart, sync_clock());
    let name = read(&mut h, VALVE, 0x1008, 0).unwrap();
    assert_eq!(
        String::from_utf8(name).unwrap(),
        "servo-can valve (hil-sim)"
    );
    assert_eq!(
        read_u32(&mut h, VALVE, 0x6041, 0),
        u32::from(StatusWord::READY)
    );
    assert_eq!(read_u32(&mut h, VALVE, 0x6042, 0), 1);
    assert_eq!(read_u32(&mut h, VALVE, 0x6043, 0), 0xFF, "-1 as INTEGER8");
    let counter = h.open_loop_cycle(Some((ControlWord::ACTIVE, 0.0125)), MS);
    h.open_loop_cycle(Some((ControlWord::ACTIVE, 0.0125)), MS);
    assert_eq!(
        read_u32(&mut h, VALVE, 0x6040, 0),
        u32::from(ControlWord::ACTIVE.0)
    );
    assert_eq!(read_u32(&mut h, VALVE, 0x2000, 0) as i32, 12_500, "µA");
    assert_eq!(
        read_u32(&mut h, VALVE, 0x2001, 0),
        u32::from(counter.next().get())
    );
    let status = read_u32(&mut h, VALVE, 0x6041, 0) as u16;
    let active =
        StatusWord::ENABLED | StatusWord::HOLD_BIT | StatusWord::ACTIVE_BIT | StatusWord::READY;
    assert_eq!(status & !StatusWord::LIMIT, active);
    // The actual values are those the last SYNC answer carried.
    let sent = h.messages_from(Sender::Nodes);
    let Some(Message::ValveStatus(last_status)) = sent
        .iter()
        .rev()
        .map(|(_, m)| *m)
        .find(|m| matches!(m, Message::ValveStatus(_)))
    else {
        panic!("a valve_status was sent");
    };
    let spool = read_u32(&mut h, VALVE, 0x2010, 0) as i32;
    assert!((f64::from(spool) * 1e-7 - last_status.spool_position_m).abs() < 1e-7);
    let Some(Message::ActuatorPosition(last_position)) = sent
        .iter()
        .rev()
        .map(|(_, m)| *m)
        .find(|m| matches!(m, Message::ActuatorPosition(_)))
    else {
        panic!("an actuator_position was sent");
    };
    let position = read_u32(&mut h, SENSOR, 0x6004, 0) as i32;
    assert!((f64::from(position) * 1e-7 - last_position.position_m).abs() < 1e-7);
    assert_ne!(position, 0, "the piston moved");
    assert_eq!(read_u32(&mut h, SENSOR, 0x6005, 1), 100, "nm per count");
}
