//! The CANopen section of `docs/protocol.md` is generated: the object
//! tables of both devices from their `devices::*::OBJECTS`, and the boot
//! sequence as the frames an in-process master (SDO client, NMT) and the
//! valve's `slave::Slave` really exchange. The test fails when the document
//! differs; regenerate it with
//!
//! ```text
//! UPDATE_PROTOCOL_DOC=1 cargo test -p firmware-model --test canopen_doc
//! ```

use firmware_model::canopen::devices::{sensor, valve, ERROR_HISTORY_LEN};
use firmware_model::canopen::nmt::{NmtCommand, NmtFrame, NmtTarget};
use firmware_model::canopen::od::{Object, ObjectAddress, Value};
use firmware_model::canopen::sdo::{DownloadMode, SdoClient};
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

/// A master talking to the valve, writing each frame as a table row.
struct Trace {
    node: NodeId,
    slave: Valve,
    client: SdoClient<1, 64>,
    rows: String,
}

const NOW: Duration = Duration::ZERO;

impl Trace {
    fn row(&mut self, step: &str, from: &str, f: &Frame) {
        writeln!(
            self.rows,
            "| {step} | {from} | {:#05x} | `{}` |",
            f.id(),
            hex(f)
        )
        .unwrap();
    }

    fn exchange(&mut self, step: &str, first: Frame) {
        let mut f = first;
        loop {
            self.row(step, "master", &f);
            let r = self
                .slave
                .on_frame(NOW, &f, &mut ())
                .frame
                .expect("an answer");
            self.row(step, "valve", &r);
            let o = self.client.on_frame(NOW, &r);
            if let Some(done) = o.completed {
                done.result.expect("accepted");
                return;
            }
            f = o.frame.expect("next request");
        }
    }

    fn read(&mut self, step: &str, a: ObjectAddress) {
        let f = self.client.start_upload(NOW, self.node, a).unwrap();
        self.exchange(step, f);
    }

    fn write(&mut self, step: &str, a: ObjectAddress, data: &[u8]) {
        let f = self
            .client
            .start_download(NOW, self.node, a, data, DownloadMode::Auto)
            .unwrap();
        self.exchange(step, f);
    }
}

/// The valve's boot as a master runs it: boot-up, identity, configuration,
/// read-back, start.
fn boot_sequence(out: &mut String) {
    let node = NodeId::new(0x10).unwrap();
    let mut t = Trace {
        node,
        slave: Valve::new(valve::OBJECTS, node).unwrap(),
        client: SdoClient::new(Duration::from_millis(100)),
        rows: String::new(),
    };
    let at = |index, sub| ObjectAddress { index, sub };
    let boot = t.slave.boot(NOW).unwrap();
    t.row("boot-up: pre-operational", "valve", &boot);
    t.read("read 0x1000 device type", at(0x1000, 0));
    t.read("read 0x1018:01 vendor id", at(0x1018, 1));
    t.read("read 0x1018:02 product code", at(0x1018, 2));
    t.read("read 0x1008 device name (segmented)", at(0x1008, 0));
    let writes: [(&str, ObjectAddress, &[u8]); 4] = [
        (
            "write 0x1017 heartbeat 100 ms",
            at(0x1017, 0),
            &100u16.to_le_bytes(),
        ),
        (
            "write 0x1400:05 command timeout 20 ms",
            at(0x1400, 5),
            &20u16.to_le_bytes(),
        ),
        ("write 0x6042 device mode 1 (bus)", at(0x6042, 0), &[1]),
        (
            "write 0x6043 control mode -1 (current)",
            at(0x6043, 0),
            &[0xFF],
        ),
    ];
    for (step, a, data) in writes {
        t.write(step, a, data);
        t.read(&format!("read back {a}"), a);
    }
    let start = NmtFrame {
        command: NmtCommand::Start,
        target: NmtTarget::All,
    }
    .emit();
    t.row("NMT start all nodes", "master", &start);
    let _ = t.slave.on_frame(NOW, &start, &mut ());
    let hb = t.slave.poll(Duration::from_millis(100)).unwrap();
    t.row("heartbeat: operational", "valve", &hb);
    writeln!(out, "| step | from | COB-ID | data |").unwrap();
    writeln!(out, "|---|---|---|---|").unwrap();
    out.push_str(&t.rows);
}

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
