//! A node reset from inside, as a real device resets when its supply dips
//! (hil-sim's `[[faults.node_resets]]`, `--node-reset`): the NMT reset node
//! path of its CANopen stack (`canopen`), without the NMT frame on the bus;
//! and the rig changing under the running plant (`[[faults.rig_changes]]`).

use std::time::Duration;

use crate::fault_config::{NodeReset, RigChange};

use super::{Node, Output};

impl Node {
    /// The node(s) of `reset` reset at wall time `now`: each sends its
    /// boot-up message and stays pre-operational until an NMT start; the
    /// valve is DISABLED with setpoint 0, the dictionaries hold their
    /// power-on values. The plant (the actuator, the oil) is untouched.
    #[must_use = "the frames must be sent"]
    pub fn power_reset(&mut self, now: Duration, reset: &NodeReset) -> Output {
        let mut out = Output::new();
        self.boot(now, &mut out);
        for &role in reset.roles() {
            tracing::warn!(node = ?role, "node reset from inside (supply dip)");
            self.reset_from_inside(now, role, &mut out);
        }
        out
    }
}

impl Node {
    /// The rig changes under the running plant (`[[faults.rig_changes]]`,
    /// `--rig-change`): the plant keeps its motion, only the parameter is
    /// new. Nothing is sent.
    pub fn change_rig(&mut self, change: &RigChange) {
        let rig = change.applied_to(self.state.plant.rig());
        tracing::warn!(
            key = change.key.name(),
            value = change.value,
            "the rig changes"
        );
        let config = self.plant_config;
        self.state.plant.change_rig(&rig, &config);
    }
}
