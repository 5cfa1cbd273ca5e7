//! The CANopen section of `docs/protocol.md` is generated: the object
//! tables of both devices from their `devices::*::OBJECTS`, and the boot
//! sequence as the frames servod's NMT master (`canopen::master`, with the
//! configuration servod writes by default) and the valve's `slave::Slave`
//! really exchange. The test fails when the document
//! differs; regenerate it with
//!
//! ```text
//! UPDATE_PROTOCOL_DOC=1 cargo test -p firmware-model --test canopen_doc
//! ```

use firmware_model::canopen::devices::{sensor, valve, ERROR_HISTORY_LEN};
use firmware_model::canopen::master::{valve_configuration, NodeBoot, NodeConfig};
use firmware_model::canopen::od::{Object, ObjectAddress, Value};
use firmware_model::canopen::slave::Slave;
use firmware_model::canopen::{Duration, Frame, NodeId};
use std::fmt::Write as _;
use std::path::PathBuf;

const BEGIN: &str =
    "<!-- BEGIN GENERATED FROM the canopen object tables: do not edit, see above -->\n";
const END: &str = "<!-- END GENERATED FROM the canopen object tables -->";

/// CiA 306's spelling, strings quoted.
fn value(v: &Value) -> String {
    match v {
        Value::Str(s) => format!("\"{s}\""),
        v => v.to_string(),
    }
}

fn table(out: &mut String, title: &str, objects: &[Object]) {
    writeln!(out, "#### {title}\n").unwrap();
    writeln!(
        out,
        "| object | name | type | access | PDO | default | limits |"
    )
    .unwrap();
    writeln!(out, "|---|---|---|---|---|---|---|").unwrap();
    for o in objects {
        for s in o.subs {
            let name = if o.subs.len() == 1 {
                o.name.to_string()
            } else {
                format!("{}: {}", o.name, s.name)
            };
            let default = if s.node_relative {
                format!("{} + node id", value(&s.default))
            } else {
                value(&s.default)
            };
            let limits = match (s.low, s.high) {
                (Some(l), Some(h)) => format!("{} ..= {}", value(&l), value(&h)),
                _ => String::new(),
            };
            let access = s.access.eds();
            writeln!(
                out,
                "| {} | {name} | {} | {access} | {} | {default} | {limits} |",
                ObjectAddress {
                    index: o.index,
                    sub: s.sub
                },
                s.data_type().name(),
                if s.pdo_mappable { "yes" } else { "" },
            )
            .unwrap();
        }
    }
    writeln!(out).unwrap();
}

fn hex(f: &Frame) -> String {
    f.data()
        .iter()
        .map(|b| format!("{b:02X}"))
        .collect::<Vec<_>>()
        .join(" ")
}

type Valve = Slave<{ valve::LEN }, ERROR_HISTORY_LEN>;

/// What an SDO or NMT frame does, for the table's step column.
fn step(f: &Frame) -> String {
    let d = f.data();
    if f.id() == 0 {
        return format!("NMT command {:#04x} to node {:#04x}", d[0], d[1]);
    }
    if f.id() == 0x710 {
        return match d {
            [0] => "boot-up: pre-operational".into(),
            [0x05] => "heartbeat: operational".into(),
            _ => "heartbeat".into(),
        };
    }
    let a = ObjectAddress {
        index: u16::from_le_bytes([d[1], d[2]]),
        sub: d[3],
    };
    match (f.id() & 0x780, d[0] >> 5) {
        (0x600, 1) => {
            // Expedited: bits 3..2 of byte 0 count the unused bytes.
            let len = 4 - usize::from((d[0] >> 2) & 0x03);
            let mut word = [0u8; 4];
            word[..len].copy_from_slice(&d[4..4 + len]);
            format!("write {a} = {:#x}", u32::from_le_bytes(word))
        }
        (0x600, 2) => format!("read {a}"),
        (0x580, 3) => format!("{a} written"),
        (0x580, 2) => format!("{a} read"),
        _ => "SDO".into(),
    }
}

/// The valve's boot as servod's NMT master runs it
/// (`canopen::master::NodeBoot` with servod's default configuration of the
/// valve) against the valve's `Slave`: every frame both send, in order.
fn boot_sequence(out: &mut String) {
    let node = NodeId::new(0x10).unwrap();
    let mut writes = Vec::new();
    valve_configuration(node, 100, valve::COMMAND_TIMEOUT_MS, |w| writes.push(w));
    let config = NodeConfig {
        node,
        device_type: valve::DEVICE_TYPE,
        vendor_id: None,
        product_code: None,
        boot_timeout: Duration::from_secs(5),
        sdo_timeout: Duration::from_millis(200),
        writes: &writes,
    };
    let mut master = NodeBoot::new(config, NOW);
    let mut slave = Valve::new(valve::OBJECTS, node).unwrap();
    writeln!(out, "| step | from | COB-ID | data |").unwrap();
    writeln!(out, "|---|---|---|---|").unwrap();
    let mut row = |from: &str, f: &Frame| {
        writeln!(
            out,
            "| {} | {from} | {:#05x} | `{}` |",
            step(f),
            f.id(),
            hex(f)
        )
        .unwrap();
    };
    let mut to_master = vec![slave.boot(NOW).unwrap()];
    while let Some(f) = to_master.pop() {
        row("valve", &f);
        let out = master.on_frame(NOW, &f);
        for m in out.frames() {
            row("master", m);
            to_master.extend(slave.on_frame(NOW, m, &mut ()).frame);
        }
        if let Some(result) = out.result {
            result.expect("the valve boots");
        }
    }
    assert!(master.done());
    let hb = slave.poll(Duration::from_millis(100)).unwrap();
    row("valve", &hb);
}

const NOW: Duration = Duration::ZERO;

fn generated() -> String {
    let mut out = String::from(BEGIN);
    out.push('\n');
    table(
        &mut out,
        "Valve (node 0x10 by default, CiA 408)",
        valve::OBJECTS,
    );
    table(
        &mut out,
        "Position sensor (node 0x20 by default, CiA 406)",
        sensor::OBJECTS,
    );
    writeln!(out, "#### Boot sequence of the valve (node 0x10)\n").unwrap();
    boot_sequence(&mut out);
    writeln!(out).unwrap();
    out.push_str(END);
    out
}

#[test]
fn protocol_doc_has_the_tables_and_the_boot_sequence() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../docs/protocol.md");
    let doc = std::fs::read_to_string(&path).expect("read docs/protocol.md");
    let block = generated();
    let (start, end) = match (doc.find(BEGIN), doc.find(END)) {
        (Some(s), Some(e)) => (s, e + END.len()),
        _ => (doc.len(), doc.len()),
    };
    if doc[start..end] == block {
        return;
    }
    if std::env::var_os("UPDATE_PROTOCOL_DOC").is_some() {
        let sep = if start == doc.len() { "\n" } else { "" };
        let updated = format!("{}{sep}{block}{}", &doc[..start], &doc[end..]);
        std::fs::write(&path, updated).expect("write docs/protocol.md");
        return;
    }
    panic!(
        "docs/protocol.md is out of date with the canopen object tables; regenerate it with\n\
         UPDATE_PROTOCOL_DOC=1 cargo test -p firmware-model --test canopen_doc"
    );
}
