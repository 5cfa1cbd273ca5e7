//! The `[canopen]` section of servod.toml: whether `servod run` is the NMT
//! master, and per node what it expects (device type, identity), writes at
//! boot (heartbeat time, extra `index:sub = value` writes), how it watches
//! the heartbeat and what NMT state it leaves the node in at shutdown.
//! Defaults match hil-sim's nodes (the tables of
//! `firmware_model::canopen::devices`), and managing is on by default:
//! hil-sim's nodes boot pre-operational and wait for servod's NMT start, as
//! the bench's CiA 301 devices do, so `servod run` against `hil-sim` works
//! with no file.

use std::collections::BTreeMap;

use anyhow::{bail, Context, Result};
use firmware_model::canopen::devices::{self, sensor, valve};
use firmware_model::canopen::master::{
    device_configuration, valve_configuration, NodeConfig, Write,
};
use firmware_model::canopen::od::{DataType, Object, ObjectAddress, Value};
use firmware_model::canopen::NodeId;
use serde::Deserialize;

use crate::canopen::{parse_address, TypeName};

/// `[canopen]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CanopenConfig {
    /// Boot, configure and watch the nodes (NMT master; the default). Off:
    /// servod only exchanges the PDOs, for nodes that start themselves
    /// (`hil-sim --nmt auto-start`) or ignore NMT and SDO.
    pub manage: bool,
    /// How long a node may take to answer each SDO request, ms.
    pub sdo_timeout_ms: u64,
    /// The valve.
    pub valve: NodeSettings,
    /// The position sensor.
    pub sensor: NodeSettings,
}

impl Default for CanopenConfig {
    fn default() -> Self {
        CanopenConfig {
            manage: true,
            sdo_timeout_ms: 500,
            valve: NodeSettings::default(),
            sensor: NodeSettings::default(),
        }
    }
}

/// The NMT state a node is left in when servod stops.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OnShutdown {
    /// Leave it operational (its own command timeout then takes it safe).
    Operational,
    /// NMT stop.
    Stopped,
    /// NMT enter pre-operational.
    PreOperational,
}

impl OnShutdown {
    /// As written in the file.
    pub fn name(self) -> &'static str {
        match self {
            OnShutdown::Operational => "operational",
            OnShutdown::Stopped => "stopped",
            OnShutdown::PreOperational => "pre-operational",
        }
    }
}

/// An extra write: a number whose type the node's table gives, or a
/// number with its type for objects the table does not have.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum ExtraValue {
    /// `"0x6300:1" = 100`.
    Number(f64),
    /// `"0x3000:1" = { value = 5, type = "u16" }`.
    Typed {
        /// The number.
        value: f64,
        /// Its CiA 301 type: u8, u16, u32, i8, i16, i32, f32, bool.
        #[serde(rename = "type")]
        type_name: TypeName,
    },
}

/// `[canopen.valve]` and `[canopen.sensor]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NodeSettings {
    /// Expected 0x1000, all 32 bits (default: hil-sim's node, 0x00000198
    /// for the valve, 0x00080196 for the sensor).
    pub device_type: Option<u32>,
    /// Expected 0x1018:01 (not checked when absent).
    pub vendor_id: Option<u32>,
    /// Expected 0x1018:02 (not checked when absent).
    pub product_code: Option<u32>,
    /// Producer heartbeat time written to 0x1017, ms (1..=65535).
    pub heartbeat_ms: u16,
    /// Heartbeat consumer time while running, ms (more than heartbeat_ms).
    pub heartbeat_timeout_ms: u16,
    /// How long to wait for the node's boot-up or heartbeat at start, ms.
    pub boot_timeout_ms: u64,
    /// The valve's receive (command) timeout 0x1400:05, ms (the valve
    /// only; 0 = off).
    pub command_timeout_ms: Option<u16>,
    /// What NMT state to leave the node in when servod stops.
    pub on_shutdown: OnShutdown,
    /// More writes at boot, after servod's own: `"index:sub" = value`.
    pub writes: BTreeMap<String, ExtraValue>,
}

impl Default for NodeSettings {
    fn default() -> Self {
        NodeSettings {
            device_type: None,
            vendor_id: None,
            product_code: None,
            heartbeat_ms: devices::HEARTBEAT_TIME_MS,
            heartbeat_timeout_ms: 3 * devices::HEARTBEAT_TIME_MS,
            boot_timeout_ms: 5000,
            command_timeout_ms: None,
            on_shutdown: OnShutdown::PreOperational,
            writes: BTreeMap::new(),
        }
    }
}

/// Which of the two nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The valve (CiA 408).
    Valve,
    /// The position sensor (CiA 406).
    Sensor,
}

impl Role {
    /// The section name.
    pub fn key(self) -> &'static str {
        match self {
            Role::Valve => "valve",
            Role::Sensor => "sensor",
        }
    }

    /// hil-sim's device type for this node.
    pub fn device_type(self) -> u32 {
        match self {
            Role::Valve => valve::DEVICE_TYPE,
            Role::Sensor => sensor::DEVICE_TYPE,
        }
    }

    /// Its device table (the PDO layouts the codec uses, the extra
    /// writes' types).
    pub fn objects(self) -> &'static [Object] {
        match self {
            Role::Valve => valve::OBJECTS,
            Role::Sensor => sensor::OBJECTS,
        }
    }
}

/// One node's plan: the boot sequence's configuration and the watch.
#[derive(Debug, Clone, PartialEq)]
pub struct NodePlan {
    /// Which node.
    pub role: Role,
    /// Its id.
    pub node: NodeId,
    /// Its settings.
    pub settings: NodeSettings,
    /// What the boot sequence writes, in order.
    pub writes: Vec<Write>,
}

impl NodePlan {
    /// The sans-IO boot sequence's configuration.
    pub fn boot_config(&self, sdo_timeout_ms: u64) -> NodeConfig<'_> {
        let s = &self.settings;
        NodeConfig {
            node: self.node,
            device_type: s.device_type.unwrap_or(self.role.device_type()),
            vendor_id: s.vendor_id,
            product_code: s.product_code,
            boot_timeout: std::time::Duration::from_millis(s.boot_timeout_ms),
            sdo_timeout: std::time::Duration::from_millis(sdo_timeout_ms),
            writes: &self.writes,
        }
    }
}

impl CanopenConfig {
    /// Checks every key and builds each node's plan (what it writes).
    pub fn plans(&self, valve_id: u8, sensor_id: u8) -> Result<Vec<NodePlan>> {
        if !(1..=60_000).contains(&self.sdo_timeout_ms) {
            bail!(
                "`canopen.sdo_timeout_ms` = {} is out of range: 1..=60000",
                self.sdo_timeout_ms
            );
        }
        [
            (Role::Valve, valve_id, &self.valve),
            (Role::Sensor, sensor_id, &self.sensor),
        ]
        .into_iter()
        .map(|(role, id, settings)| plan(role, id, settings))
        .collect()
    }
}

fn plan(role: Role, id: u8, s: &NodeSettings) -> Result<NodePlan> {
    let key = |k: &str| format!("canopen.{}.{k}", role.key());
    // Invariant: NodeIds::validate has checked the ids (1..=127).
    let node = NodeId::new(id).with_context(|| format!("nodes.{}", role.key()))?;
    if s.heartbeat_ms == 0 {
        bail!(
            "`{}` = 0 is out of range: the master watches the heartbeat; 1..=65535 ms",
            key("heartbeat_ms")
        );
    }
    if s.heartbeat_timeout_ms <= s.heartbeat_ms {
        bail!(
            "`{}` = {} must be more than `{}` = {} (a heartbeat on time would count as lost)",
            key("heartbeat_timeout_ms"),
            s.heartbeat_timeout_ms,
            key("heartbeat_ms"),
            s.heartbeat_ms
        );
    }
    if !(1..=600_000).contains(&s.boot_timeout_ms) {
        bail!(
            "`{}` = {} is out of range: 1..=600000 ms",
            key("boot_timeout_ms"),
            s.boot_timeout_ms
        );
    }
    if role == Role::Sensor && s.command_timeout_ms.is_some() {
        bail!(
            "`{}`: the sensor receives no command; only canopen.valve has a command timeout",
            key("command_timeout_ms")
        );
    }
    let mut writes = Vec::new();
    match role {
        Role::Valve => valve_configuration(
            node,
            s.heartbeat_ms,
            s.command_timeout_ms.unwrap_or(valve::COMMAND_TIMEOUT_MS),
            |w| writes.push(w),
        ),
        Role::Sensor => {
            device_configuration(role.objects(), node, s.heartbeat_ms, |w| writes.push(w))
        }
    }
    for (text, value) in &s.writes {
        let address = parse_address(text)
            .map_err(|e| anyhow::anyhow!("`{}.\"{text}\"`: {e}", key("writes")))?;
        let value = extra_value(role, address, *value)
            .with_context(|| format!("`{}.\"{text}\"`", key("writes")))?;
        writes.push(Write { address, value });
    }
    Ok(NodePlan {
        role,
        node,
        settings: s.clone(),
        writes,
    })
}

fn extra_value(role: Role, address: ObjectAddress, value: ExtraValue) -> Result<Value> {
    let in_table = role
        .objects()
        .iter()
        .find(|o| o.index == address.index)
        .and_then(|o| o.subs.iter().find(|s| s.sub == address.sub))
        .map(|s| s.data_type());
    let (number, data_type) = match (value, in_table) {
        (ExtraValue::Typed { value, type_name }, _) => (value, data_type_of(type_name)?),
        (ExtraValue::Number(value), Some(t)) => (value, t),
        (ExtraValue::Number(_), None) => bail!(
            "{address} is not in the {} table, so its type is unknown: write {{ value = …, type = \"u16\" }}",
            role.key()
        ),
    };
    number_as(number, data_type)
}

fn data_type_of(t: TypeName) -> Result<DataType> {
    match t.data_type() {
        DataType::VisibleString | DataType::Domain => {
            bail!("type \"str\": only numbers are written at boot")
        }
        numeric => Ok(numeric),
    }
}

/// `number` as a value of `data_type`, if it is one.
fn number_as(number: f64, data_type: DataType) -> Result<Value> {
    let int = |lo: f64, hi: f64| -> Result<i64> {
        if number.fract() != 0.0 || !(lo..=hi).contains(&number) {
            bail!(
                "{number} is not a {} (an integer in {lo}..={hi})",
                data_type.name()
            );
        }
        Ok(number as i64)
    };
    Ok(match data_type {
        DataType::Boolean => Value::Boolean(int(0.0, 1.0)? == 1),
        DataType::Unsigned8 => Value::U8(int(0.0, 255.0)? as u8),
        DataType::Unsigned16 => Value::U16(int(0.0, 65535.0)? as u16),
        DataType::Unsigned32 => Value::U32(int(0.0, 4_294_967_295.0)? as u32),
        DataType::Integer8 => Value::I8(int(-128.0, 127.0)? as i8),
        DataType::Integer16 => Value::I16(int(-32768.0, 32767.0)? as i16),
        DataType::Integer32 => Value::I32(int(-2_147_483_648.0, 2_147_483_647.0)? as i32),
        DataType::Real32 if number.is_finite() => Value::F32(number as f32),
        other => bail!("{number} cannot be written as a {}", other.name()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<CanopenConfig> {
        Ok(toml::from_str(text)?)
    }

    #[test]
    fn defaults_are_hil_sims_nodes_and_write_what_the_codec_uses() {
        let c = CanopenConfig::default();
        assert!(c.manage);
        let plans = c.plans(0x10, 0x11).unwrap();
        assert_eq!(plans[0].boot_config(200).device_type, 0x0000_0198);
        assert_eq!(plans[1].boot_config(200).device_type, 0x0008_0196);
        assert_eq!(plans[0].boot_config(200).product_code, None);
        let has = |p: &NodePlan, index: u16, sub: u8, v: Value| {
            p.writes
                .iter()
                .any(|w| w.address == ObjectAddress { index, sub } && w.value == v)
        };
        assert!(has(&plans[0], 0x1017, 0, Value::U16(100)));
        assert!(has(&plans[0], 0x1400, 5, Value::U16(20)));
        assert!(has(&plans[0], 0x6043, 0, Value::I8(-1)));
        assert!(has(&plans[0], 0x1600, 0, Value::U8(3)));
        assert!(has(&plans[1], 0x1A00, 1, Value::U32(0x6004_0020)));
        assert!(has(&plans[1], 0x1800, 1, Value::U32(0x4000_0191)));
    }

    #[test]
    fn extra_writes_take_the_tables_type_or_their_own() {
        let c = parse(
            r#"
            manage = true
            [valve]
            product_code = 1
            writes = { "0x6300:1" = -100, "0x3000:02" = { value = 7, type = "u32" } }
            [sensor]
            device_type = 0x00080196
            "#,
        )
        .unwrap();
        let plans = c.plans(0x10, 0x11).unwrap();
        let tail: Vec<_> = plans[0].writes.iter().rev().take(2).collect();
        assert!(tail.iter().any(|w| w.value == Value::I16(-100)));
        assert!(tail.iter().any(|w| w.value == Value::U32(7)
            && w.address
                == ObjectAddress {
                    index: 0x3000,
                    sub: 2
                }));
        assert_eq!(plans[0].boot_config(200).product_code, Some(1));
        assert_eq!(
            plans[0].boot_config(200).vendor_id,
            None,
            "unchecked when absent"
        );
    }

    #[test]
    fn bad_values_name_the_key() {
        let err = |text: &str| {
            let e = parse(text)
                .and_then(|c| c.plans(0x10, 0x11).map(|_| ()))
                .unwrap_err();
            format!("{e:#}")
        };
        let e = err("[valve]\ndevice_type = 0x198\nheartbeat_ms = 100\nheartbeat_timeout_ms = 100");
        assert!(e.contains("canopen.valve.heartbeat_timeout_ms"), "{e}");
        let e = err("[valve]\ndevice_type = 0x198\nwrites = { \"0x3000:1\" = 5 }");
        assert!(
            e.contains("canopen.valve.writes.\"0x3000:1\"") && e.contains("type"),
            "{e}"
        );
        let e = err("[valve]\ndevice_type = 0x198\nwrites = { \"0x6042:0\" = 300 }");
        assert!(e.contains("INTEGER8") || e.contains("-128"), "{e}");
        let e = err("[sensor]\ndevice_type = 1\ncommand_timeout_ms = 5");
        assert!(e.contains("canopen.sensor.command_timeout_ms"), "{e}");
        let e = err("sdo_timeout_ms = 0");
        assert!(e.contains("canopen.sdo_timeout_ms"), "{e}");
        assert!(parse("[valve]\ndevice_type = 0x198\nbogus = 1").is_err());
    }
}
