//! The node-reset fault (`[[faults.node_resets]]`, `--node-reset`), in
//! process on the open-loop Pair with the SYNC clock: at its plant time
//! the valve resets as a device whose supply dipped (boot-up, DISABLED,
//! pre-operational, power-on values), without an NMT frame on the bus;
//! an NMT start brings its PDOs back.

use std::time::Duration;

use firmware_model::plant::SensorConfig;
use firmware_model::protocol::ControlWord;
use firmware_model::rig_file::{KeyError, RigFile};
use hil_sim::fault_config::{FaultConfig, FaultConfigError, FaultsSection, NodeReset, SilentNodes};
use hil_sim::faults::WireFrame;
use hil_sim::node::{Clock, DeviceState, NodeConfig};
use hil_sim::pair::{Pair, Sender};

const MS: Duration = Duration::from_millis(1);

fn pair(resets: Vec<NodeReset>) -> Pair {
    let mut file = RigFile::FIG11;
    file.sensors = SensorConfig::IDEAL;
    let faults = FaultConfig {
        node_resets: resets,
        ..FaultConfig::NONE
    };
    faults.validate().unwrap();
    let config = NodeConfig {
        clock: Clock::Sync { period_s: 1e-3 },
        ..NodeConfig::default()
    };
    Pair::open_loop_rig(config, &file, faults).unwrap()
}

fn cycles(h: &mut Pair, n: usize) {
    for _ in 0..n {
        h.open_loop_cycle(Some((ControlWord::ACTIVE, 0.001)), MS);
    }
}

/// (id, data) of the nodes' frames
/// from log index `from` on.
fn node_frames(h: &Pair, from: usize) -> Vec<(u16, Vec<u8>)> {
    h.log[from..]
        .iter()
        .filter(|t| t.from == Sender::Nodes)
        .filter_map(|t| match t.frame {
            WireFrame::Data(f) => Some((f.id(), f.data().to_vec())),
            WireFrame::Error(_) => None,
        })
        .collect()
}

fn count(frames: &[(u16, Vec<u8>)], id: u16) -> usize {
    frames.iter().filter(|(i, _)| *i == id).count()
}

#[test]
fn the_valve_resets_itself_at_its_plant_time() {
    // Between SYNC 249 and 250.
    let mut h = pair(vec![NodeReset {
        node: SilentNodes::Valve,
        at_s: 0.2495,
    }]);
    cycles(&mut h, 249);
    assert_eq!(h.nodes.state().valve.state, DeviceState::Active);
    assert_eq!(h.faults.counters().node_resets, 0);
    let mark = h.log.len();
    cycles(&mut h, 1);
    let at_reset = node_frames(&h, mark);
    assert_eq!(
        at_reset
            .iter()
            .filter(|(id, _)| *id == 0x710)
            .collect::<Vec<_>>(),
        vec![&(0x710, vec![0])],
        "one boot-up of the valve at the SYNC that reached 0.2495 s"
    );
    assert_eq!(count(&at_reset, 0x720), 0, "the sensor did not reset");
    assert!(
        !h.log[mark..]
            .iter()
            .any(|t| matches!(t.frame, WireFrame::Data(f) if f.id() == 0x000)),
        "no NMT frame on the bus: the device reset itself"
    );
    assert_eq!(h.faults.counters().node_resets, 1);
    assert_ne!(h.nodes.state().valve.state, DeviceState::Active);
    // Pre-operational: no valve PDOs; the sensor answers on; the valve's
    // heartbeat says pre-operational (0x7F) at the power-on 100 ms.
    let mark = h.log.len();
    cycles(&mut h, 200);
    let after = node_frames(&h, mark);
    assert_eq!(count(&after, 0x190), 0);
    assert_eq!(count(&after, 0x290), 0);
    assert_eq!(count(&after, 0x1A0), 200);
    let valve_heartbeats: Vec<u8> = after
        .iter()
        .filter(|(id, _)| *id == 0x710)
        .map(|(_, d)| d[0])
        .collect();
    assert_eq!(valve_heartbeats, vec![0x7F, 0x7F]);
    assert_eq!(h.nodes.state().valve.state, DeviceState::Disabled);
    assert_eq!(h.faults.counters().node_resets, 1, "each reset once");
    // An NMT start (what servod's re-configuration ends with): PDOs again.
    h.inject(firmware_model::protocol::Frame::new(0x000, &[0x01, 0x10]).unwrap());
    let mark = h.log.len();
    cycles(&mut h, 10);
    let started = node_frames(&h, mark);
    assert_eq!(count(&started, 0x190), 10);
    assert_eq!(count(&started, 0x290), 10);
}

#[test]
fn all_resets_both_nodes_and_resets_come_in_order_of_time() {
    let mut h = pair(vec![
        NodeReset {
            node: SilentNodes::Sensor,
            at_s: 0.0505,
        },
        NodeReset {
            node: SilentNodes::All,
            at_s: 0.0105,
        },
    ]);
    let mark = h.log.len();
    cycles(&mut h, 100);
    let boots: Vec<u16> = node_frames(&h, mark)
        .into_iter()
        .filter(|(id, d)| (*id == 0x710 || *id == 0x720) && d[..] == [0])
        .map(|(id, _)| id)
        .collect();
    // (The power-on boot-ups went out when the pair was built.) The `all`
    // reset at 11 ms of plant time, then the sensor's at 51 ms.
    assert_eq!(boots, vec![0x710, 0x720, 0x720]);
    assert_eq!(h.faults.counters().node_resets, 2);
}

#[test]
fn the_rig_file_and_the_command_line_spell_it_alike() {
    let text = r#"
        [[faults.node_resets]]
        node = "valve"
        at_s = 3.0
        [[faults.node_resets]]
        node = "all"
        at_s = 4.5
    "#;
    let faults = toml::from_str::<FaultsSection>(text).unwrap().faults;
    faults.validate().unwrap();
    assert!(faults.any());
    let flags: Vec<NodeReset> = ["valve@3.0", "all@4.5"]
        .iter()
        .map(|t| t.parse().unwrap())
        .collect();
    assert_eq!(faults.node_resets, flags);
    let bad = FaultConfig {
        node_resets: vec![NodeReset {
            node: SilentNodes::Valve,
            at_s: -1.0,
        }],
        ..FaultConfig::NONE
    };
    assert!(matches!(
        bad.validate(),
        Err(FaultConfigError::Key(KeyError::Negative {
            key: "faults.node_resets.at_s",
            ..
        }))
    ));
    let e = "pump@1".parse::<NodeReset>().unwrap_err();
    assert!(e.contains("pump") && e.contains("valve"), "{e}");
    let e = "valve@-1".parse::<NodeReset>().unwrap_err();
    assert!(e.contains("-1"), "{e}");
    assert!(toml::from_str::<FaultsSection>(
        "[[faults.node_resets]]\nnode = \"valve\"\nat = 1.0\n"
    )
    .is_err());
}
