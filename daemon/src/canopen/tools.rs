//! `servod canopen sdo read|write` and `servod canopen nmt`.

use std::time::Duration;

use anyhow::{bail, Result};
use clap::{Args as ClapArgs, ValueEnum};
use firmware_model::canopen::nmt::{NmtCommand, NmtFrame, NmtState, NmtTarget};
use firmware_model::canopen::od::ObjectAddress;
use firmware_model::canopen::{function_code, node_of, NodeId};
use serde_json::json;

use super::link::{Link, Received};
use super::{check_iface, parse_address, parse_node, transfer, value, BusArgs, TypeName};
use crate::output::print_json;

/// The object a tool reads or writes, and where.
#[derive(Debug, ClapArgs)]
struct Target {
    #[command(flatten)]
    bus: BusArgs,
    /// The node id (1..=127; 16 or 0x10).
    #[arg(value_parser = parse_node)]
    node: NodeId,
    /// The object, INDEX[:SUB] in hex as CANopen documents write it
    /// (0x1018:1, 1018:01; sub-index 0 when omitted).
    #[arg(value_parser = parse_address)]
    address: ObjectAddress,
}

/// `servod canopen sdo read`.
#[derive(Debug, ClapArgs)]
pub struct ReadArgs {
    #[command(flatten)]
    target: Target,
    /// How to show the value; without it the bytes are shown, with the
    /// number or text they most likely are.
    #[arg(long = "type", value_enum)]
    ty: Option<TypeName>,
}

/// `servod canopen sdo write`.
#[derive(Debug, ClapArgs)]
pub struct WriteArgs {
    #[command(flatten)]
    target: Target,
    /// The value, in the notation of --type (integers also as 0x…).
    value: String,
    /// The object's data type: it decides the bytes written.
    #[arg(long = "type", value_enum)]
    ty: TypeName,
}

/// `servod canopen nmt`.
#[derive(Debug, ClapArgs)]
pub struct NmtArgs {
    /// What to do.
    #[arg(value_enum)]
    command: NmtName,
    /// One node id (1..=127) or `all`.
    #[arg(value_parser = parse_target)]
    target: NmtTarget,
    #[command(flatten)]
    bus: BusArgs,
    /// How long to watch the heartbeats after the command, ms (0: do not
    /// watch).
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(0..=60_000))]
    wait_ms: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum NmtName {
    /// Start remote node: operational.
    Start,
    /// Stop remote node: stopped.
    Stop,
    /// Enter pre-operational.
    Preop,
    /// Reset node (application and communication).
    Reset,
    /// Reset communication.
    ResetComm,
}

impl NmtName {
    fn command(self) -> NmtCommand {
        match self {
            NmtName::Start => NmtCommand::Start,
            NmtName::Stop => NmtCommand::Stop,
            NmtName::Preop => NmtCommand::EnterPreOperational,
            NmtName::Reset => NmtCommand::ResetNode,
            NmtName::ResetComm => NmtCommand::ResetCommunication,
        }
    }
}

fn parse_target(text: &str) -> Result<NmtTarget, String> {
    if text == "all" {
        Ok(NmtTarget::All)
    } else {
        parse_node(text).map(NmtTarget::Node)
    }
}

/// Runs `servod canopen sdo read`.
pub fn read(args: ReadArgs) -> Result<()> {
    let ReadArgs {
        target: Target { bus, node, address },
        ty,
    } = args;
    check_iface(&bus.iface)?;
    let mut link = Link::open(&bus.iface)?;
    let bytes = match transfer::upload(&mut link, node, address, bus.sdo_timeout())? {
        Ok(bytes) => bytes,
        Err(abort) => {
            link.check_acknowledged()?;
            bail!("{abort}");
        }
    };
    if bus.json {
        let mut out = value::json(&bytes, ty)?;
        out["node"] = json!(node.get());
        out["object"] = json!(address.to_string());
        print_json(&out)
    } else {
        println!(
            "node {} {}: {}",
            node,
            address,
            value::describe(&bytes, ty)?
        );
        Ok(())
    }
}

/// Runs `servod canopen sdo write`.
pub fn write(args: WriteArgs) -> Result<()> {
    let WriteArgs {
        target: Target { bus, node, address },
        value: text,
        ty,
    } = args;
    check_iface(&bus.iface)?;
    let bytes = value::encode(&text, ty)?;
    let mut link = Link::open(&bus.iface)?;
    if let Err(abort) = transfer::download(&mut link, node, address, &bytes, bus.sdo_timeout())? {
        link.check_acknowledged()?;
        bail!("{abort}");
    }
    if bus.json {
        print_json(&json!({
            "node": node.get(),
            "object": address.to_string(),
            "written": text,
            "bytes": bytes.len(),
        }))
    } else {
        println!(
            "node {} {}: wrote {} ({} bytes)",
            node,
            address,
            text,
            bytes.len()
        );
        Ok(())
    }
}

/// What one node's heartbeats showed after an NMT command.
#[derive(Debug, Clone, Copy)]
struct Seen {
    node: NodeId,
    boot_up_after: Option<Duration>,
    state: Option<(NmtState, Duration)>,
}

/// Runs `servod canopen nmt`.
pub fn nmt(args: NmtArgs) -> Result<()> {
    check_iface(&args.bus.iface)?;
    let mut link = Link::open(&args.bus.iface)?;
    let frame = NmtFrame {
        command: args.command.command(),
        target: args.target,
    };
    let sent_at = link.now();
    link.send(&frame.emit())?;
    let mut seen: Vec<Seen> = Vec::new();
    let deadline = sent_at + Duration::from_millis(args.wait_ms);
    while let Some(received) = link.recv_until(deadline)? {
        let Received::Frame(f) = received else {
            continue;
        };
        let Some(node) = node_of(f.id(), function_code::HEARTBEAT) else {
            continue;
        };
        if !args.target.addresses(node) {
            continue;
        }
        let Some(state) = f.data().first().and_then(|b| NmtState::from_raw(*b)) else {
            continue;
        };
        let after = link.now() - sent_at;
        let entry = match seen.iter_mut().find(|s| s.node == node) {
            Some(entry) => entry,
            None => {
                seen.push(Seen {
                    node,
                    boot_up_after: None,
                    state: None,
                });
                seen.last_mut().expect("just pushed")
            }
        };
        match state {
            NmtState::BootUp => entry.boot_up_after = Some(after),
            // When the state was first shown, not its latest repetition.
            state if entry.state.map(|(s, _)| s) != Some(state) => {
                entry.state = Some((state, after))
            }
            _ => {}
        }
    }
    seen.sort_by_key(|s| s.node);
    report_nmt(&args, &seen)?;
    if args.wait_ms > 0 && seen.is_empty() {
        link.check_acknowledged()?;
        let whom = match args.target {
            NmtTarget::All => "no node".to_string(),
            NmtTarget::Node(n) => format!("node {n}"),
        };
        bail!(
            "NMT {:?} sent, but {whom} sent a heartbeat within {} ms (is its heartbeat \
             time 0x1017 zero? then use --wait-ms 0)",
            args.command,
            args.wait_ms
        );
    }
    Ok(())
}

fn report_nmt(args: &NmtArgs, seen: &[Seen]) -> Result<()> {
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    if args.bus.json {
        let nodes: Vec<_> = seen
            .iter()
            .map(|s| {
                json!({
                    "node": s.node.get(),
                    "boot_up_after_ms": s.boot_up_after.map(ms),
                    "state": s.state.map(|(st, _)| st.name()),
                    "state_after_ms": s.state.map(|(_, d)| ms(d)),
                })
            })
            .collect();
        return print_json(&json!({ "command": format!("{:?}", args.command), "nodes": nodes }));
    }
    println!("NMT {:?} sent on {}", args.command, args.bus.iface);
    for s in seen {
        let boot = s
            .boot_up_after
            .map(|d| format!("boot-up after {:.0} ms, ", ms(d)))
            .unwrap_or_default();
        let state = s
            .state
            .map(|(st, d)| {
                format!(
                    "{} (heartbeat {:.0} ms after the command)",
                    st.name(),
                    ms(d)
                )
            })
            .unwrap_or_else(|| "no heartbeat state yet".to_string());
        println!("  node {}: {boot}{state}", s.node);
    }
    Ok(())
}
