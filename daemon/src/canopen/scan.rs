//! `servod canopen scan`: which nodes are on the bus, and what they are.
//!
//! Listens for heartbeats and boot-up messages (CiA 301 error control),
//! optionally probes every node id with an SDO read of 0x1000, then reads
//! each node's device type (0x1000), identity (0x1018:1..4) and name
//! (0x1008) over SDO, all nodes at once (one transfer in flight per node).
//! A node id that answers one request twice is reported: two devices share
//! it.

use std::collections::BTreeMap;
use std::time::Duration;

use anyhow::{bail, Result};
use clap::Args as ClapArgs;
use firmware_model::canopen::nmt::NmtState;
use firmware_model::canopen::od::ObjectAddress;
use firmware_model::canopen::sdo::Response;
use firmware_model::canopen::{function_code, node_of, NodeId};
use serde::Serialize;

use super::link::{Link, Received};
use super::transfer::{self, Tally};
use super::{check_iface, BusArgs};
use crate::output::{print_json, Table};

/// `servod canopen scan`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    #[command(flatten)]
    bus: BusArgs,
    /// How long to listen for heartbeats and boot-ups, ms (longer than the
    /// slowest node's heartbeat time 0x1017).
    #[arg(long, default_value_t = 1500, value_parser = clap::value_parser!(u64).range(1..=600_000))]
    listen_ms: u64,
    /// Also ask every node id 1..=127 for its device type, to find nodes
    /// whose heartbeat is off.
    #[arg(long)]
    probe: bool,
}

/// What the scan learned of one node.
#[derive(Debug, Clone, Default, Serialize)]
struct Node {
    node: u8,
    /// The NMT state of its last heartbeat, if one came.
    nmt_state: Option<&'static str>,
    /// A boot-up message came while listening.
    booted: bool,
    device_type: Option<u32>,
    /// The device profile (low 16 bits of 0x1000), e.g. 408.
    profile: Option<u16>,
    vendor_id: Option<u32>,
    product_code: Option<u32>,
    revision: Option<u32>,
    serial: Option<u32>,
    name: Option<String>,
    /// SDO errors, one per object that could not be read.
    errors: Vec<String>,
    /// Two devices answered for this node id.
    duplicate: bool,
}

const DEVICE_TYPE: ObjectAddress = ObjectAddress {
    index: 0x1000,
    sub: 0,
};
const NAME: ObjectAddress = ObjectAddress {
    index: 0x1008,
    sub: 0,
};

/// Runs the scan.
pub fn run(args: Args) -> Result<()> {
    check_iface(&args.bus.iface)?;
    let mut link = Link::open(&args.bus.iface)?;
    let mut nodes = listen(&mut link, Duration::from_millis(args.listen_ms))?;
    let mut tally = Tally::default();
    if args.probe {
        probe(&mut link, &args, &mut nodes, &mut tally)?;
    }
    identify(&mut link, &args, &mut nodes, &mut tally)?;
    let quiet = link.now() + Duration::from_millis(100);
    transfer::listen_for_strays(&mut link, quiet, &mut tally)?;
    for node in nodes.values_mut() {
        if let Ok(id) = NodeId::new(node.node) {
            node.duplicate = tally.answered_twice(id);
        }
    }
    if nodes.is_empty() {
        link.check_acknowledged()?;
    }
    report(&args, nodes.into_values().collect())
}

fn listen(link: &mut Link, window: Duration) -> Result<BTreeMap<u8, Node>> {
    let mut nodes = BTreeMap::new();
    let deadline = link.now() + window;
    while let Some(received) = link.recv_until(deadline)? {
        let Received::Frame(frame) = received else {
            continue;
        };
        let Some(id) = node_of(frame.id(), function_code::HEARTBEAT) else {
            continue;
        };
        let Some(state) = frame.data().first().and_then(|b| NmtState::from_raw(*b)) else {
            continue;
        };
        let node = nodes.entry(id.get()).or_insert_with(|| Node {
            node: id.get(),
            ..Node::default()
        });
        match state {
            NmtState::BootUp => node.booted = true,
            state => node.nmt_state = Some(state.name()),
        }
    }
    Ok(nodes)
}

fn probe(
    link: &mut Link,
    args: &Args,
    nodes: &mut BTreeMap<u8, Node>,
    tally: &mut Tally,
) -> Result<()> {
    let mut client = transfer::client(args.bus.sdo_timeout());
    for id in (1..=127u8).filter(|id| !nodes.contains_key(id)) {
        // Invariant: 1..=127 are node ids, and the client has a slot for each.
        let node = NodeId::new(id).expect("1..=127");
        let frame = client
            .start_upload(link.now(), node, DEVICE_TYPE)
            .expect("one transfer per node, 127 slots");
        tally.send(link, &frame)?;
    }
    for done in transfer::finish(link, &mut client, tally)? {
        if done.result.is_ok() {
            nodes.entry(done.node.get()).or_insert_with(|| Node {
                node: done.node.get(),
                ..Node::default()
            });
        }
    }
    Ok(())
}

/// Reads the device type, identity and name of every node, one object per
/// node per round (one transfer in flight per node).
fn identify(
    link: &mut Link,
    args: &Args,
    nodes: &mut BTreeMap<u8, Node>,
    tally: &mut Tally,
) -> Result<()> {
    let objects = [
        DEVICE_TYPE,
        ObjectAddress {
            index: 0x1018,
            sub: 1,
        },
        ObjectAddress {
            index: 0x1018,
            sub: 2,
        },
        ObjectAddress {
            index: 0x1018,
            sub: 3,
        },
        ObjectAddress {
            index: 0x1018,
            sub: 4,
        },
        NAME,
    ];
    for address in objects {
        let mut client = transfer::client(args.bus.sdo_timeout());
        for id in nodes.keys() {
            let node = NodeId::new(*id).expect("ids in the map come from NodeIds");
            let frame = client
                .start_upload(link.now(), node, address)
                .expect("one transfer per node, 127 slots");
            tally.send(link, &frame)?;
        }
        for done in transfer::finish(link, &mut client, tally)? {
            let Some(node) = nodes.get_mut(&done.node.get()) else {
                continue;
            };
            match done.result {
                Ok(Response::Uploaded(data)) => record(node, address, data.as_bytes()),
                Ok(Response::Downloaded) => {}
                Err(e) => node.errors.push(format!("{}: {}", address, e.abort)),
            }
        }
    }
    Ok(())
}

fn record(node: &mut Node, address: ObjectAddress, bytes: &[u8]) {
    let u32_of = |b: &[u8]| <[u8; 4]>::try_from(b).ok().map(u32::from_le_bytes);
    match (address.index, address.sub) {
        (0x1000, _) => {
            node.device_type = u32_of(bytes);
            node.profile = node.device_type.map(|t| (t & 0xFFFF) as u16);
        }
        (0x1018, 1) => node.vendor_id = u32_of(bytes),
        (0x1018, 2) => node.product_code = u32_of(bytes),
        (0x1018, 3) => node.revision = u32_of(bytes),
        (0x1018, 4) => node.serial = u32_of(bytes),
        (0x1008, _) => node.name = Some(String::from_utf8_lossy(bytes).into_owned()),
        _ => {}
    }
}

/// A name for the device profiles a servo bus is likely to carry.
fn profile_name(profile: u16) -> &'static str {
    match profile {
        401 => "CiA 401 I/O",
        402 => "CiA 402 drive",
        404 => "CiA 404 measuring device",
        406 => "CiA 406 encoder",
        408 => "CiA 408 fluid power",
        0 => "no profile",
        _ => "other profile",
    }
}

fn report(args: &Args, nodes: Vec<Node>) -> Result<()> {
    if args.bus.json {
        return print_json(&nodes);
    }
    if nodes.is_empty() {
        bail!(
            "no CANopen node on {}: no heartbeat or boot-up within {} ms{}",
            args.bus.iface,
            args.listen_ms,
            if args.probe {
                " and no answer to an SDO read of 0x1000 at any node id"
            } else {
                " (try --probe for nodes whose heartbeat is off)"
            }
        );
    }
    let hex = |v: Option<u32>| v.map_or("-".to_string(), |v| format!("{v:#010x}"));
    let mut table = Table::new(&[
        "node",
        "NMT state",
        "device type",
        "profile",
        "vendor",
        "product",
        "revision",
        "serial",
        "name",
    ]);
    for n in &nodes {
        let state = match (n.nmt_state, n.booted) {
            (Some(s), true) => format!("{s} (booted)"),
            (Some(s), false) => s.to_string(),
            (None, true) => "boot-up".to_string(),
            (None, false) => "no heartbeat".to_string(),
        };
        table.row(vec![
            format!("{:#04x}", n.node),
            state,
            hex(n.device_type),
            n.profile
                .map_or("-".into(), |p| profile_name(p).to_string()),
            hex(n.vendor_id),
            hex(n.product_code),
            hex(n.revision),
            hex(n.serial),
            n.name.clone().unwrap_or_else(|| "-".into()),
        ]);
    }
    print!("{}", table.render());
    for n in &nodes {
        if n.duplicate {
            println!(
                "warning: node {:#04x} answered SDO requests more than once: two devices share this node id",
                n.node
            );
        }
        for e in &n.errors {
            println!("node {:#04x}: {e}", n.node);
        }
    }
    Ok(())
}
