//! The CANopen side of both nodes: each a `Slave` (NMT, heartbeat, SDO
//! server, EMCY, dictionary) over its table, booted on the first call;
//! NMT and SDO frames to them; what NMT changes in the devices.
//!
//! ```text
//! first call      boot-up 0x700+n [00] of each → pre-operational
//!                 (NmtStartup::AutoStart: → operational at once)
//! NMT 0x000       start / stop / pre-operational: PDOs on or off; leaving
//!                 operational disables the valve (spool to centre)
//! NMT reset node  valve device reset (DISABLED, setpoint 0, fault cleared),
//!                 dictionary to defaults, boot-up again, pre-operational
//! NMT reset comm  0x1000..=0x1FFF to defaults, boot-up again
//! SDO 0x600+n     the slave's server, the live objects and effects of
//!                 `objects`; response on 0x580+n
//! on_tick         heartbeats every 0x1017 ms, SDO server timeout aborts
//! ```
//!
//! After a reset the stored values of this simulator's command line
//! (`--heartbeat-ms` for 0x1017, `--command-timeout-ms` for 0x1400:05) are
//! the power-on values, as parameters stored in a real device's
//! non-volatile memory are.

use std::time::Duration;

use firmware_model::canopen::function_code;
use firmware_model::canopen::nmt::{NmtAction, NmtCommand, NmtFrame, NmtTarget, SlaveState};
use firmware_model::canopen::od::{ObjectAddress, Value};
use firmware_model::canopen::{standard_frame, NodeId};
use firmware_model::protocol::{Frame, NodeRole};

use super::objects::{Objects, PDOS_SENSOR, PDOS_VALVE};
use super::{DeviceState, LastPdos, NmtStartup, Node, Output, PdoState, Valve};

/// 0x1017.
const HEARTBEAT_TIME: ObjectAddress = ObjectAddress {
    index: 0x1017,
    sub: 0,
};

/// 0x1400:05, the valve's receive timeout.
pub(super) const COMMAND_TIMEOUT: ObjectAddress = ObjectAddress {
    index: 0x1400,
    sub: 5,
};

/// A node id of `NodeIds`, which keeps them in 1..=127.
pub(super) fn node_id(id: u8) -> NodeId {
    // Invariant: `NodeIds::new` refuses ids outside 1..=127.
    NodeId::new(id).expect("NodeIds holds ids in 1..=127")
}

/// `ms` as 0x1017 / 0x1400:05 hold it: whole ms, saturated to 16 bits.
fn ms_u16(duration_s: f64) -> u16 {
    (duration_s * 1e3).round().clamp(0.0, f64::from(u16::MAX)) as u16
}

impl Node {
    /// An NMT or SDO request for one of the nodes, as the stacks' frame.
    pub(super) fn canopen_frame<F: embedded_can::Frame>(&self, frame: &F) -> Option<Frame> {
        let embedded_can::Id::Standard(id) = frame.id() else {
            return None;
        };
        let nodes = self.config.nodes;
        let id = id.as_raw();
        let ours = id == function_code::NMT
            || id == function_code::SDO_RX + u16::from(nodes.valve())
            || id == function_code::SDO_RX + u16::from(nodes.sensor());
        if !ours {
            return None;
        }
        // A remote frame on these ids is no request: the codec counts it.
        standard_frame(frame)
    }

    /// The boot-up messages on the first call; with
    /// [`NmtStartup::AutoStart`] both nodes then start themselves.
    pub(super) fn boot(&mut self, now: Duration, out: &mut Output) {
        if self.state.booted {
            return;
        }
        self.state.booted = true;
        out.push_some(self.state.valve_slave.boot(now));
        out.push_some(self.state.sensor_slave.boot(now));
        if self.config.nmt == NmtStartup::AutoStart {
            let start = NmtFrame {
                command: NmtCommand::Start,
                target: NmtTarget::All,
            }
            .emit();
            // A start changes state only; there is no frame to send.
            let _ = self.state.valve_slave.on_frame(now, &start, &mut ());
            let _ = self.state.sensor_slave.on_frame(now, &start, &mut ());
            tracing::info!("NMT auto-start: both nodes operational after their boot-up");
        }
    }

    /// Heartbeats and SDO server timeouts due at `now`.
    pub(super) fn poll_stacks(&mut self, now: Duration, out: &mut Output) {
        while let Some(f) = self.state.valve_slave.poll(now) {
            out.push(f);
        }
        while let Some(f) = self.state.sensor_slave.poll(now) {
            out.push(f);
        }
    }

    /// An NMT command (to both stacks) or an SDO request (to its node).
    pub(super) fn on_canopen(&mut self, now: Duration, frame: &Frame, out: &mut Output) {
        self.counters.canopen_frames += 1;
        self.pass_to_stacks(now, frame, out);
    }

    /// `role`'s stack and device as after a dip of its supply: the path of
    /// an NMT reset node addressed to it (boot-up, pre-operational,
    /// defaults), taken inside the node, so nothing of it is on the bus but
    /// the boot-up message.
    pub(super) fn reset_from_inside(&mut self, now: Duration, role: NodeRole, out: &mut Output) {
        let nodes = self.config.nodes;
        let id = match role {
            NodeRole::Valve => nodes.valve(),
            _ => nodes.sensor(),
        };
        let reset = NmtFrame {
            command: NmtCommand::ResetNode,
            target: NmtTarget::Node(node_id(id)),
        }
        .emit();
        self.pass_to_stacks(now, &reset, out);
    }

    fn pass_to_stacks(&mut self, now: Duration, frame: &Frame, out: &mut Output) {
        let nodes = self.config.nodes;
        let nmt = frame.id() == function_code::NMT;
        for role in [NodeRole::Valve, NodeRole::Sensor] {
            let id = match role {
                NodeRole::Valve => nodes.valve(),
                _ => nodes.sensor(),
            };
            if !nmt && frame.id() != function_code::SDO_RX + u16::from(id) {
                continue;
            }
            let before = self.slave_state(role);
            let st = &mut self.state;
            let (pdos, last) = (&mut st.pdos, &st.last_pdos);
            let reply = match role {
                NodeRole::Valve => {
                    let mut hooks = Objects::new(
                        role,
                        st.valve_slave.dictionary(),
                        &PDOS_VALVE,
                        pdos,
                        &st.valve,
                        last,
                        self.stroke_m,
                        &mut st.command_timeout_s,
                    );
                    st.valve_slave.on_frame(now, frame, &mut hooks)
                }
                _ => {
                    let mut unused_timeout = None;
                    let mut hooks = Objects::new(
                        role,
                        st.sensor_slave.dictionary(),
                        &PDOS_SENSOR,
                        pdos,
                        &st.valve,
                        last,
                        self.stroke_m,
                        &mut unused_timeout,
                    );
                    st.sensor_slave.on_frame(now, frame, &mut hooks)
                }
            };
            out.push_some(reply.frame);
            self.after_nmt(role, before, reply.nmt, now, out);
        }
    }

    fn slave_state(&self, role: NodeRole) -> SlaveState {
        match role {
            NodeRole::Valve => self.state.valve_slave.state(),
            _ => self.state.sensor_slave.state(),
        }
    }

    /// What an NMT command changes in the device behind `role`'s stack.
    fn after_nmt(
        &mut self,
        role: NodeRole,
        before: SlaveState,
        action: NmtAction,
        now: Duration,
        out: &mut Output,
    ) {
        if action == NmtAction::None {
            return;
        }
        tracing::info!(node = ?role, from = ?before, to = ?self.slave_state(role), ?action, "NMT");
        let left_operational =
            before == SlaveState::Operational && self.slave_state(role) != SlaveState::Operational;
        let specs = match role {
            NodeRole::Valve => &PDOS_VALVE[..],
            _ => &PDOS_SENSOR[..],
        };
        let reset = matches!(action, NmtAction::ResetNode | NmtAction::ResetCommunication);
        if reset {
            for spec in specs {
                self.state.pdos[spec.pdo as usize] = PdoState::DEFAULT;
            }
            self.restore_stored(Some((role, now)));
        }
        if role != NodeRole::Valve {
            if action == NmtAction::ResetNode {
                self.state.last_pdos.position = None;
            }
            return;
        }
        if action == NmtAction::ResetNode {
            self.hold_until(now, out);
            self.state.valve = Valve::new();
            self.state.last_pdos = LastPdos {
                position: self.state.last_pdos.position,
                ..LastPdos::default()
            };
            tracing::info!("valve: device reset: DISABLED, setpoint 0");
        } else if left_operational && self.state.valve.enabled() {
            // Without its RPDO the valve cannot be commanded: fail safe.
            self.hold_until(now, out);
            self.state.valve.state = DeviceState::Disabled;
            tracing::info!("valve: not operational any more: DISABLED, spool to centre");
        }
    }

    /// The values of the command line as the power-on values of 0x1017 and
    /// 0x1400:05 (and the receive timeout they set), in the dictionary of
    /// `role` (both at construction, `None`). After a reset the running
    /// heartbeat producer is restarted with the stored period through the
    /// stack's own 0x1017 write.
    pub(super) fn restore_stored(&mut self, after_reset: Option<(NodeRole, Duration)>) {
        let heartbeat_ms = ms_u16(self.config.heartbeat_period.as_secs_f64());
        let timeout_ms = ms_u16(self.config.command_timeout_s).max(1);
        let valve = after_reset.is_none_or(|(r, _)| r == NodeRole::Valve);
        let sensor = after_reset.is_none_or(|(r, _)| r != NodeRole::Valve);
        let st = &mut self.state;
        if valve {
            st.command_timeout_s = Some(self.config.command_timeout_s);
            let d = st.valve_slave.dictionary_mut();
            // Invariant: both objects are UNSIGNED16 in the valve's table.
            let _ = d.set(COMMAND_TIMEOUT, Value::U16(timeout_ms));
            let _ = d.set(HEARTBEAT_TIME, Value::U16(heartbeat_ms));
        }
        if sensor {
            let _ = st
                .sensor_slave
                .dictionary_mut()
                .set(HEARTBEAT_TIME, Value::U16(heartbeat_ms));
        }
        let Some((role, now)) = after_reset else {
            return;
        };
        let nodes = self.config.nodes;
        let [lo, hi] = heartbeat_ms.to_le_bytes();
        let slave_id = match role {
            NodeRole::Valve => nodes.valve(),
            _ => nodes.sensor(),
        };
        // An expedited download of 0x1017 (CiA 301: 2B 17 10 00 lo hi).
        let Some(write) = Frame::new(
            function_code::SDO_RX + u16::from(slave_id),
            &[0x2B, 0x17, 0x10, 0x00, lo, hi, 0, 0],
        ) else {
            return;
        };
        // The response stays inside the node: nobody asked.
        match role {
            NodeRole::Valve => {
                let _ = st.valve_slave.on_frame(now, &write, &mut ());
            }
            _ => {
                let _ = st.sensor_slave.on_frame(now, &write, &mut ());
            }
        }
    }
}
