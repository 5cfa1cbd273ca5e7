//! `servod canopen …`: the bench tools a person at a test stand needs to
//! see and steer the CANopen devices on the bus: `scan`, `sdo read|write`,
//! `nmt`. Built on the sans-IO CANopen of `firmware_model::canopen` and a
//! blocking [`link::Link`].

pub mod config;
mod link;
pub mod master;
mod scan;
mod tools;
mod transfer;
mod value;

use std::time::Duration;

use anyhow::{bail, Result};
use clap::{Args as ClapArgs, Subcommand, ValueEnum};
use firmware_model::canopen::od::ObjectAddress;
use firmware_model::canopen::NodeId;

/// `servod canopen`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// List the nodes on the bus (by heartbeat and boot-up, or by probing
    /// every id with --probe) with their device type, identity and name,
    /// read over SDO.
    Scan(scan::Args),
    /// Read or write one object of a node's dictionary over SDO (expedited
    /// or segmented, as the length needs). An abort is shown with its
    /// CiA 301 meaning.
    Sdo(SdoArgs),
    /// Send an NMT command to one node or to all, and report the state the
    /// nodes' heartbeats show afterwards.
    Nmt(tools::NmtArgs),
}

#[derive(Debug, ClapArgs)]
struct SdoArgs {
    #[command(subcommand)]
    command: SdoCommand,
}

#[derive(Debug, Subcommand)]
enum SdoCommand {
    /// Read INDEX[:SUB] of NODE: `servod canopen sdo read --iface can0 0x10 0x1018:1 --type u32`.
    Read(tools::ReadArgs),
    /// Write VALUE to INDEX[:SUB] of NODE: `servod canopen sdo write --iface can0 0x10 0x1017 200 --type u16`.
    Write(tools::WriteArgs),
}

/// The bus and timing options every tool takes.
#[derive(Debug, ClapArgs)]
struct BusArgs {
    /// The CAN interface (e.g. can0, vcan0).
    #[arg(long)]
    iface: String,
    /// How long an SDO server may take to answer each request, ms.
    #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u64).range(1..=60_000))]
    sdo_timeout_ms: u64,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

impl BusArgs {
    fn sdo_timeout(&self) -> Duration {
        Duration::from_millis(self.sdo_timeout_ms)
    }
}

/// A data type of CiA 301 as the tools (and `[canopen]` writes) name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TypeName {
    /// BOOLEAN.
    Bool,
    /// UNSIGNED8.
    U8,
    /// UNSIGNED16.
    U16,
    /// UNSIGNED32.
    U32,
    /// INTEGER8.
    I8,
    /// INTEGER16.
    I16,
    /// INTEGER32.
    I32,
    /// REAL32.
    F32,
    /// VISIBLE_STRING.
    Str,
}

/// Runs `servod canopen …`.
pub fn run(args: Args) -> Result<()> {
    match args.command {
        Command::Scan(args) => scan::run(args),
        Command::Sdo(SdoArgs {
            command: SdoCommand::Read(args),
        }) => tools::read(args),
        Command::Sdo(SdoArgs {
            command: SdoCommand::Write(args),
        }) => tools::write(args),
        Command::Nmt(args) => tools::nmt(args),
    }
}

/// A node id as people write it: `16`, `0x10`.
fn parse_node(text: &str) -> Result<NodeId, String> {
    let value = parse_integer(text).ok_or_else(|| {
        format!("node id `{text}` is not a number (write it as 16 or 0x10; 1..=127)")
    })?;
    u8::try_from(value)
        .ok()
        .and_then(|n| NodeId::new(n).ok())
        .ok_or_else(|| format!("node id {text} is outside 1..=127"))
}

/// An object address as CANopen documents write it: `0x1018:1`,
/// `1018:01`, `0x1017` (sub-index 0). The index is hexadecimal whether or
/// not it has `0x`; the sub-index is decimal unless it has `0x` or two
/// hex digits with a leading zero (`01`, `0a`).
fn parse_address(text: &str) -> Result<ObjectAddress, String> {
    let (index, sub) = text.split_once(':').unwrap_or((text, "0"));
    let index_digits = index
        .strip_prefix("0x")
        .or_else(|| index.strip_prefix("0X"))
        .unwrap_or(index);
    let index = u16::from_str_radix(index_digits, 16).map_err(|_| {
        format!(
            "object index `{index}` in `{text}` is not a 16-bit hexadecimal number (e.g. 0x1018)"
        )
    })?;
    let sub_value = if let Some(hex) = sub.strip_prefix("0x").or_else(|| sub.strip_prefix("0X")) {
        u8::from_str_radix(hex, 16).ok()
    } else if sub.len() == 2 && sub.starts_with('0') {
        u8::from_str_radix(sub, 16).ok()
    } else {
        sub.parse::<u8>().ok()
    };
    let sub = sub_value.ok_or_else(|| {
        format!("sub-index `{sub}` in `{text}` is not in 0..=255 (e.g. 0x1018:1)")
    })?;
    Ok(ObjectAddress { index, sub })
}

fn parse_integer(text: &str) -> Option<u64> {
    match text.strip_prefix("0x").or_else(|| text.strip_prefix("0X")) {
        Some(hex) => u64::from_str_radix(hex, 16).ok(),
        None => text.parse().ok(),
    }
}

/// Fails when the interface name cannot be one (IFNAMSIZ).
fn check_iface(iface: &str) -> Result<()> {
    if iface.is_empty() || iface.len() > 15 {
        bail!("--iface `{iface}` is not an interface name (1 to 15 characters, e.g. can0)");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_as_canopen_documents_write_them() {
        let a = |index, sub| Ok(ObjectAddress { index, sub });
        assert_eq!(parse_address("0x1018:1"), a(0x1018, 1));
        assert_eq!(parse_address("1018:01"), a(0x1018, 1));
        assert_eq!(parse_address("0x1017"), a(0x1017, 0));
        assert_eq!(parse_address("6040:0x0a"), a(0x6040, 10));
        assert_eq!(parse_address("0x1003:10"), a(0x1003, 10));
        assert!(parse_address("0x10180:1").unwrap_err().contains("16-bit"));
        assert!(parse_address("0x1018:256").unwrap_err().contains("0..=255"));
        assert!(parse_address("zz").is_err());
    }

    #[test]
    fn node_ids_name_their_range() {
        assert_eq!(parse_node("0x10").map(NodeId::get), Ok(16));
        assert_eq!(parse_node("127").map(NodeId::get), Ok(127));
        assert!(parse_node("0").unwrap_err().contains("1..=127"));
        assert!(parse_node("300").unwrap_err().contains("1..=127"));
        assert!(parse_node("ten").unwrap_err().contains("not a number"));
    }
}
