//! `[[faults.node_resets]]` and `--node-reset NODE@S`: a simulated node
//! resets at a plant time, as a real device does when its supply dips.

use firmware_model::protocol::NodeRole;
use firmware_model::rig_file::KeyError;

use super::{FaultConfigError, SilentNodes};

/// One node reset: `[[faults.node_resets]]` of the rig file, `--node-reset
/// NODE@S` on the command line. At `at_s` the node does what its CANopen
/// stack does on an NMT reset node (CiA 301): device and dictionary to
/// their power-on values, a boot-up message, pre-operational until an NMT
/// start.
///
/// ```toml
/// [[faults.node_resets]]
/// node = "valve"   # "valve", "sensor" or "all" (both)
/// at_s = 3.0       # simulated time
/// ```
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NodeReset {
    /// Which node resets (`all`: both, a dip of the rig's supply).
    pub node: SilentNodes,
    /// Simulated time of the reset, s.
    pub at_s: f64,
}

impl NodeReset {
    /// The nodes that reset, valve first.
    pub fn roles(&self) -> &'static [NodeRole] {
        match self.node {
            SilentNodes::Valve => &[NodeRole::Valve],
            SilentNodes::Sensor => &[NodeRole::Sensor],
            SilentNodes::All => &[NodeRole::Valve, NodeRole::Sensor],
        }
    }

    /// Checks the time.
    pub fn validate(&self) -> Result<(), FaultConfigError> {
        KeyError::non_negative("faults.node_resets.at_s", self.at_s)?;
        Ok(())
    }
}

impl std::str::FromStr for NodeReset {
    type Err = String;

    /// `NODE@S`: `valve@3.0`, `sensor@1`, `all@2.5`.
    fn from_str(text: &str) -> Result<Self, String> {
        let (node, at) = SilentNodes::split_at_time(text, "valve@3.0")?;
        let at_s: f64 = at
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite() && *t >= 0.0)
            .ok_or_else(|| format!("`{text}`: the time `{at}` is not a number of seconds >= 0"))?;
        Ok(NodeReset { node, at_s })
    }
}
