//! The three CANopen nodes of the product and their configurable node ids.

use thiserror::Error;

/// The three CANopen nodes of the product.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NodeRole {
    /// servod: SYNC producer and position controller.
    Controller,
    /// The servo valve.
    Valve,
    /// The actuator position sensor.
    Sensor,
}

impl NodeRole {
    /// Every role.
    pub const ALL: [NodeRole; 3] = [NodeRole::Controller, NodeRole::Valve, NodeRole::Sensor];

    /// The node's name in the DBC (`BU_`), also the suffix of its heartbeat
    /// and EMCY messages.
    pub const fn dbc_name(self) -> &'static str {
        match self {
            NodeRole::Controller => "controller",
            NodeRole::Valve => "valve",
            NodeRole::Sensor => "sensor",
        }
    }
}

/// CANopen node ids (1..=127, pairwise distinct) of the three nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct NodeIds {
    #[cfg_attr(feature = "serde", serde(deserialize_with = "node_id"))]
    controller: u8,
    #[cfg_attr(feature = "serde", serde(deserialize_with = "node_id"))]
    valve: u8,
    #[cfg_attr(feature = "serde", serde(deserialize_with = "node_id"))]
    sensor: u8,
}

/// A node id as a file gives it: any integer, refused with CANopen's range
/// (rather than serde's "expected u8") when it is not in 1..=127.
#[cfg(feature = "serde")]
fn node_id<'de, D: serde::Deserializer<'de>>(d: D) -> Result<u8, D::Error> {
    let v = <i64 as serde::Deserialize>::deserialize(d)?;
    u8::try_from(v)
        .ok()
        .filter(|id| (1..=127).contains(id))
        .ok_or_else(|| serde::de::Error::custom(format_args!("node id {v} is outside 1..=127")))
}

/// Why a [`NodeIds`] was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum NodeIdError {
    /// A node id outside CANopen's 1..=127.
    #[error("{} node id {id} is outside 1..=127", role.dbc_name())]
    OutOfRange {
        /// Whose id.
        role: NodeRole,
        /// The rejected id.
        id: u8,
    },
    /// Two nodes share an id, so their PDOs, EMCYs and heartbeats collide.
    #[error("{} and {} share node id {id}", a.dbc_name(), b.dbc_name())]
    Duplicate {
        /// One node.
        a: NodeRole,
        /// The other.
        b: NodeRole,
        /// The shared id.
        id: u8,
    },
}

impl NodeIds {
    /// The defaults, shared by servod and hil-sim so that they work together
    /// unconfigured, and used for the ids in `servo.dbc`: controller 0x01,
    /// valve 0x10, sensor 0x20.
    pub const DEFAULT: NodeIds = NodeIds {
        controller: 0x01,
        valve: 0x10,
        sensor: 0x20,
    };

    /// Checks and bundles the three node ids.
    pub const fn new(controller: u8, valve: u8, sensor: u8) -> Result<NodeIds, NodeIdError> {
        let ids = NodeIds {
            controller,
            valve,
            sensor,
        };
        match ids.validate() {
            Ok(()) => Ok(ids),
            Err(e) => Err(e),
        }
    }

    /// Checks the invariants (for a deserialized value).
    pub const fn validate(&self) -> Result<(), NodeIdError> {
        let all = [
            (NodeRole::Controller, self.controller),
            (NodeRole::Valve, self.valve),
            (NodeRole::Sensor, self.sensor),
        ];
        let mut i = 0;
        while i < all.len() {
            let (role, id) = all[i];
            if id == 0 || id > 127 {
                return Err(NodeIdError::OutOfRange { role, id });
            }
            let mut j = 0;
            while j < i {
                if all[j].1 == id {
                    return Err(NodeIdError::Duplicate {
                        a: all[j].0,
                        b: role,
                        id,
                    });
                }
                j += 1;
            }
            i += 1;
        }
        Ok(())
    }

    /// The id of `role`.
    pub const fn get(&self, role: NodeRole) -> u8 {
        match role {
            NodeRole::Controller => self.controller,
            NodeRole::Valve => self.valve,
            NodeRole::Sensor => self.sensor,
        }
    }

    /// The controller's node id.
    pub const fn controller(&self) -> u8 {
        self.controller
    }

    /// The valve's node id.
    pub const fn valve(&self) -> u8 {
        self.valve
    }

    /// The position sensor's node id.
    pub const fn sensor(&self) -> u8 {
        self.sensor
    }

    /// The role whose node id is `id`, if any.
    pub fn role_of(&self, id: u8) -> Option<NodeRole> {
        NodeRole::ALL.into_iter().find(|r| self.get(*r) == id)
    }
}

impl Default for NodeIds {
    fn default() -> Self {
        NodeIds::DEFAULT
    }
}
