//! servod's NMT master while the loop runs, sans-IO and in simulated time,
//! as `daemon/src/canopen/master.rs` wires it: the valve's `Slave`, a
//! heartbeat `Consumer`, `BusHealth`'s policy and the loop's `Supervisor`
//! (through `Observations::node_fault` / `nodes_pending`), and the boot
//! sequence `NodeBoot` to configure the node again. A node that resets or
//! falls silent faults the loop, and the loop never goes active again with
//! a device that failed its configuration.

use firmware_model::bus_health::{BusHealth, Input, Phase, PolicyConfig};
use firmware_model::canopen::devices::{sensor, valve, ERROR_HISTORY_LEN};
use firmware_model::canopen::heartbeat::{Consumer, HeartbeatEvent};
use firmware_model::canopen::master::{
    valve_configuration, BootError, Booted, NodeBoot, NodeConfig, Write,
};
use firmware_model::canopen::nmt::{NmtCommand, NmtFrame, NmtTarget};
use firmware_model::canopen::od::{ObjectAddress, ObjectHooks, Value};
use firmware_model::canopen::slave::Slave;
use firmware_model::canopen::{Duration, Frame, NodeId};
use firmware_model::control::config::ControlConfig;
use firmware_model::control::supervisor::{Observations, State, Supervisor};
use firmware_model::protocol::EmcyCode;

const MS: Duration = Duration::from_millis(1);
const NODE: u8 = 0x10;

/// The device behind the node id: what it reports as its device type.
struct Device {
    device_type: u32,
}

impl ObjectHooks for Device {
    fn on_read(&self, address: ObjectAddress) -> Option<Value> {
        (address
            == ObjectAddress {
                index: 0x1000,
                sub: 0,
            })
        .then_some(Value::U32(self.device_type))
    }
}

struct Rig {
    now: Duration,
    node: NodeId,
    slave: Slave<{ valve::LEN }, ERROR_HISTORY_LEN>,
    device: Device,
    silent: bool,
    consumer: Consumer<1>,
    health: BusHealth,
    supervisor: Supervisor,
    config: ControlConfig,
    writes: Vec<Write>,
    reset: bool,
    /// A fault of the policy for the loop's next cycle.
    pending_fault: Option<EmcyCode>,
}

impl Rig {
    fn new() -> Rig {
        let node = NodeId::new(NODE).unwrap();
        let mut writes = Vec::new();
        valve_configuration(node, 50, 20, |w| writes.push(w));
        let mut consumer = Consumer::new();
        consumer.watch(node, 150).unwrap();
        let mut slave = Slave::new(valve::OBJECTS, node).unwrap();
        let _ = slave.boot(Duration::ZERO);
        Rig {
            now: Duration::ZERO,
            node,
            slave,
            device: Device {
                device_type: valve::DEVICE_TYPE,
            },
            silent: false,
            consumer,
            health: BusHealth::new(PolicyConfig::DEFAULT, &[NODE]),
            supervisor: Supervisor::new(),
            config: ControlConfig::DEFAULT,
            writes,
            reset: false,
            pending_fault: None,
        }
    }

    /// The boot sequence for the node, as the watcher runs it (the
    /// consumer sees the frames meanwhile); `NodeConfigured` on success.
    fn configure(&mut self) -> Result<Booted, BootError> {
        let config = NodeConfig {
            node: self.node,
            device_type: valve::DEVICE_TYPE,
            vendor_id: None,
            product_code: Some(valve::PRODUCT_CODE),
            boot_timeout: MS * 1000,
            sdo_timeout: MS * 100,
            writes: &self.writes,
        };
        let mut boot = NodeBoot::new(config, self.now);
        loop {
            self.now += MS;
            let mut to_master: Vec<Frame> = Vec::new();
            while let Some(f) = self.slave.poll(self.now) {
                to_master.push(f);
            }
            let mut out = boot.poll(self.now);
            loop {
                for m in out.frames() {
                    to_master.extend(self.slave.on_frame(self.now, m, &mut self.device).frame);
                }
                if let Some(result) = out.result {
                    if result.is_ok() {
                        let _ = self
                            .health
                            .on_input(Phase::Running, Input::NodeConfigured { node: NODE });
                    }
                    return result;
                }
                let Some(f) = to_master.pop() else { break };
                let _ = self.consumer.on_frame(self.now, &f);
                out = boot.on_frame(self.now, &f);
            }
        }
    }

    /// One 1 ms cycle of the loop with good feedback: the node's
    /// heartbeats through the consumer and the policy, then the
    /// supervisor. The state after it.
    fn cycle(&mut self) -> State {
        self.now += MS;
        let mut events = Vec::new();
        while let Some(f) = self.slave.poll(self.now) {
            if !self.silent {
                events.extend(self.consumer.on_frame(self.now, &f));
            }
        }
        events.extend(self.consumer.poll(self.now));
        let mut node_fault = self.pending_fault.take();
        for e in events {
            let input = match e {
                HeartbeatEvent::BootUp { node } => Input::NodeBootUp { node: node.get() },
                HeartbeatEvent::Lost { node, .. } => Input::HeartbeatLost { node: node.get() },
                _ => continue,
            };
            let r = self.health.on_input(Phase::Running, input);
            node_fault = node_fault.or(r.fault.map(|f| f.code()));
        }
        let obs = Observations {
            feedback_complete: true,
            position_m: Some(0.0),
            node_fault,
            nodes_pending: self.health.needs_configuration(NODE),
            reset: core::mem::take(&mut self.reset),
            ..Observations::default()
        };
        self.supervisor.step(&obs, &self.config).state
    }

    fn run(&mut self, cycles: u32) -> Vec<State> {
        (0..cycles).map(|_| self.cycle()).collect()
    }

    /// A third party resets the node (or its supply dipped): boot-up.
    fn reset_node(&mut self) {
        let reset = NmtFrame {
            command: NmtCommand::ResetNode,
            target: NmtTarget::Node(self.node),
        }
        .emit();
        let out = self.slave.on_frame(self.now, &reset, &mut self.device);
        let boot_up = out.frame.expect("boot-up after a reset");
        assert_eq!(boot_up.data(), &[0]);
        let e = self.consumer.on_frame(self.now, &boot_up);
        let r = self.health.on_input(
            Phase::Running,
            match e {
                Some(HeartbeatEvent::BootUp { node }) => Input::NodeBootUp { node: node.get() },
                other => panic!("{other:?}"),
            },
        );
        self.pending_fault = r.fault.map(|f| f.code());
    }
}

/// The EMCY code of a node's heartbeat loss or reset (CiA 301 0x8130).
const NODE_LOST: EmcyCode = EmcyCode(0x8130);

fn active(rig: &mut Rig) {
    let states = rig.run(rig.config.ready_cycles + 2);
    assert_eq!(states.last(), Some(&State::Active), "{states:?}");
}

#[test]
fn a_node_that_resets_is_configured_again_before_the_loop_may_go_active() {
    let mut rig = Rig::new();
    rig.configure().expect("the valve boots");
    assert_eq!(
        rig.slave.state(),
        firmware_model::canopen::nmt::SlaveState::Operational
    );
    active(&mut rig);

    // The valve resets mid-run: its boot-up is a fault naming it.
    rig.reset_node();
    assert_eq!(rig.pending_fault, Some(NODE_LOST));
    assert_eq!(
        rig.slave.state(),
        firmware_model::canopen::nmt::SlaveState::PreOperational
    );
    assert!(rig.health.needs_configuration(NODE));
    let states = rig.run(5);
    assert!(states.iter().all(|s| *s == State::Fault), "{states:?}");
    assert_eq!(rig.supervisor.fault(), NODE_LOST);

    // What answers now is another device: its configuration fails, and an
    // operator reset only brings the loop back to init, where it stays.
    rig.device.device_type = sensor::DEVICE_TYPE;
    let e = rig.configure().unwrap_err();
    assert!(matches!(e, BootError::DeviceType { .. }), "{e:?}");
    rig.reset = true;
    let states = rig.run(10 * rig.config.ready_cycles);
    assert!(states.iter().all(|s| *s == State::Init), "{states:?}");
    assert_ne!(
        rig.slave.state(),
        firmware_model::canopen::nmt::SlaveState::Operational,
        "a node that failed is not started"
    );

    // The valve again: configured, started, and the loop goes active.
    rig.device.device_type = valve::DEVICE_TYPE;
    rig.configure().expect("the valve boots again");
    assert!(!rig.health.needs_configuration(NODE));
    let states = rig.run(rig.config.ready_cycles + 2);
    assert_eq!(states[0], State::Ready);
    assert_eq!(states.last(), Some(&State::Active));
}

#[test]
fn heartbeat_loss_faults_the_loop_and_holds_it_until_the_node_is_back() {
    let mut rig = Rig::new();
    rig.configure().expect("the valve boots");
    active(&mut rig);
    // 0x1017 was written: heartbeats every 50 ms; the consumer waits 150.
    rig.silent = true;
    // The last heartbeat came at most 50 ms ago: 100 ms of silence are
    // still within the consumer time, 150 + 50 are not.
    let states = rig.run(100);
    assert!(
        states.iter().all(|s| *s == State::Active),
        "within the consumer time"
    );
    let states = rig.run(101);
    assert_eq!(states.last(), Some(&State::Fault));
    assert_eq!(rig.supervisor.fault(), NODE_LOST);
    assert!(rig.health.needs_configuration(NODE));
    // A reset while the node is still silent: init, not ready.
    rig.reset = true;
    let states = rig.run(100);
    assert!(states.iter().all(|s| *s == State::Init), "{states:?}");
    // It is heard again and configured: active after the ready cycles.
    rig.silent = false;
    rig.configure().expect("the valve is configured again");
    active(&mut rig);
}
