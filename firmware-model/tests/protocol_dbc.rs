//! `protocol/servo.dbc` against the Rust layout table, and the frame table of
//! `docs/protocol.md` against the DBC.
//!
//! The DBC is the source of truth; `firmware_model::protocol::layout` is
//! the only Rust statement of the layouts. This test proves they agree on
//! every message and signal (id, length, transmitter, start bit, size, byte
//! order, sign, factor, offset, minimum, maximum, unit), on the value tables
//! and on the default node ids, and that neither side has anything the other
//! lacks.
//!
//! Regenerate the tables of `docs/protocol.md` after changing the DBC:
//!
//! ```text
//! UPDATE_PROTOCOL_DOC=1 cargo test -p firmware-model --test protocol_dbc
//! ```

use can_dbc::{
    AttributeValue, AttributeValuedForObjectType, ByteOrder, Comment, Dbc, MessageId,
    MultiplexIndicator, Transmitter, ValueDescription, ValueType,
};
use firmware_model::protocol::bus_load::BusLoadParams;
use firmware_model::protocol::layout::{self, CobId, Sender};
use firmware_model::protocol::{
    is_valid_len, Codec, ControllerState, EmcyCode, FrameFormat, MessageLayout, NmtState, NodeIds,
    NodeRole,
};
use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::PathBuf;

fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn dbc_text() -> String {
    let path = manifest_dir().join("protocol/servo.dbc");
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()))
}

fn load() -> Dbc {
    let text = dbc_text();
    // `Dbc` borrows the error from the text; turn it into a String at once.
    match Dbc::try_from(text.as_str()) {
        Ok(dbc) => dbc,
        Err(e) => panic!("servo.dbc does not parse: {e:?}"),
    }
}

fn std_id(id: &MessageId) -> u16 {
    match id {
        MessageId::Standard(id) => *id,
        MessageId::Extended(id) => panic!("extended id {id:#x} in servo.dbc"),
    }
}

/// Every (layout, node) instance the Rust table defines, with its DBC name.
fn rust_instances() -> Vec<(String, &'static MessageLayout, NodeRole)> {
    let mut v = Vec::new();
    for m in layout::MESSAGES {
        match m.cob_id {
            CobId::Fixed(_) => v.push((m.name.to_string(), m, NodeRole::Controller)),
            CobId::Node { node, .. } => v.push((m.name.to_string(), m, node)),
            CobId::EveryNode { .. } => {
                for node in NodeRole::ALL {
                    v.push((format!("{}_{}", m.name, node.dbc_name()), m, node));
                }
            }
        }
    }
    v
}

fn sender_name(m: &MessageLayout, node: NodeRole) -> &'static str {
    match m.sender {
        Sender::Node(role) => role.dbc_name(),
        Sender::AddressedNode => node.dbc_name(),
        Sender::TestAutomation => "automation",
    }
}

fn close(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

#[test]
fn dbc_matches_layout_table() {
    let dbc = load();
    let instances = rust_instances();
    let mut seen = BTreeSet::new();
    for msg in dbc.messages() {
        let name = msg.name().as_str();
        let (_, m, node) = instances
            .iter()
            .find(|(n, _, _)| n == name)
            .unwrap_or_else(|| panic!("DBC message `{name}` has no Rust layout"));
        assert!(seen.insert(name.to_string()), "DBC message `{name}` twice");
        let id = std_id(msg.id());
        assert_eq!(id, m.id(&NodeIds::DEFAULT, *node), "{name}: id");
        assert_eq!(*msg.size(), u64::from(m.len), "{name}: length");
        match msg.transmitter() {
            Transmitter::NodeName(t) => assert_eq!(t, sender_name(m, *node), "{name}: sender"),
            Transmitter::VectorXXX => panic!("{name}: no transmitter"),
        }
        // The codec resolves the DBC id to this very layout.
        let codec = Codec::new(NodeIds::DEFAULT);
        let (found, found_node) = codec.lookup(id).expect("codec knows the id");
        assert_eq!(found.kind, m.kind, "{name}: codec lookup");
        assert_eq!(found_node, *node, "{name}: codec node");

        assert_eq!(msg.signals().len(), m.signals.len(), "{name}: signal count");
        // The frame format: VFrameFormat 14 (StandardCAN_FD) exactly for the
        // FD messages, the default (StandardCAN) for the others.
        let format = message_attr(&dbc, "VFrameFormat", id);
        match m.format {
            FrameFormat::Fd => assert_eq!(format, Some(14.0), "{name}: VFrameFormat"),
            FrameFormat::Classic => assert_eq!(format, None, "{name}: VFrameFormat"),
        }
        assert!(
            is_valid_len(usize::from(m.len)),
            "{name}: {} bytes is no frame length",
            m.len
        );
        assert!(
            m.len <= 8 || m.format == FrameFormat::Fd,
            "{name}: only FD messages are longer than 8 bytes"
        );
        let mut bits = 0u128;
        for (sig, s) in msg.signals().iter().zip(m.signals) {
            let what = format!("{name}.{}", s.name);
            assert_eq!(sig.name(), s.name, "{what}: name / order");
            assert_eq!(
                *sig.multiplexer_indicator(),
                MultiplexIndicator::Plain,
                "{what}"
            );
            assert_eq!(sig.start_bit, u64::from(s.start_bit), "{what}: start bit");
            assert_eq!(sig.size, u64::from(s.size), "{what}: size");
            assert_eq!(
                *sig.byte_order(),
                ByteOrder::LittleEndian,
                "{what}: byte order"
            );
            let signed = *sig.value_type() == ValueType::Signed;
            assert_eq!(signed, s.signed, "{what}: sign");
            assert!(
                close(sig.factor, s.factor),
                "{what}: factor {} vs {}",
                sig.factor,
                s.factor
            );
            assert!(
                close(sig.offset, s.offset),
                "{what}: offset {} vs {}",
                sig.offset,
                s.offset
            );
            assert!(
                close(sig.min, s.min()),
                "{what}: min {} vs {}",
                sig.min,
                s.min()
            );
            assert!(
                close(sig.max, s.max()),
                "{what}: max {} vs {}",
                sig.max,
                s.max()
            );
            assert_eq!(sig.unit(), s.unit, "{what}: unit");
            // The raw limits fit the field.
            let (lo, hi) = if s.signed {
                (-(1i128 << (s.size - 1)), (1i128 << (s.size - 1)) - 1)
            } else {
                (0, (1i128 << s.size) - 1)
            };
            assert!(
                lo <= i128::from(s.raw_min) && i128::from(s.raw_max) <= hi,
                "{what}"
            );
            assert!(s.raw_min <= s.raw_max, "{what}");
            // Signals lie inside the frame and do not overlap.
            let field = ((1u128 << s.size) - 1) << s.start_bit;
            assert!(
                u32::from(s.start_bit) + u32::from(s.size) <= u32::from(m.len) * 8,
                "{what}"
            );
            assert_eq!(bits & field, 0, "{what} overlaps");
            bits |= field;
        }
    }
    let all: BTreeSet<String> = instances.iter().map(|(n, _, _)| n.clone()).collect();
    assert_eq!(seen, all, "Rust layouts without a DBC message");
}

/// A value table: (raw value, name) pairs.
type ValueTable = Vec<(u64, String)>;

fn values_for(dbc: &Dbc, id: u16, signal: &str) -> ValueTable {
    dbc.value_descriptions_for_signal(MessageId::Standard(id), signal)
        .unwrap_or_else(|| panic!("no VAL_ for {id:#x} {signal}"))
        .iter()
        .map(|v| (*v.id() as u64, v.description().clone()))
        .collect()
}

#[test]
fn value_tables_match_rust_enums() {
    let dbc = load();
    let n = NodeIds::DEFAULT;
    let emcy: Vec<(u64, String)> = EmcyCode::KNOWN
        .iter()
        .map(|(c, s)| (u64::from(c.0), s.to_string()))
        .collect();
    let nmt: Vec<(u64, String)> = NmtState::ALL
        .iter()
        .map(|(c, s)| (u64::from(c.raw()), s.to_string()))
        .collect();
    let state: Vec<(u64, String)> = ControllerState::ALL
        .iter()
        .map(|(c, s)| (u64::from(c.raw()), s.to_string()))
        .collect();
    let mut expected: Vec<(u16, &str, &ValueTable)> = Vec::new();
    for node in NodeRole::ALL {
        expected.push((layout::emcy::MESSAGE.id(&n, node), "error_code", &emcy));
        expected.push((layout::heartbeat::MESSAGE.id(&n, node), "nmt_state", &nmt));
    }
    let cs = layout::controller_status::MESSAGE.id(&n, NodeRole::Controller);
    expected.push((cs, "fault_code", &emcy));
    expected.push((cs, "state", &state));
    for (id, sig, want) in &expected {
        assert_eq!(&values_for(&dbc, *id, sig), *want, "VAL_ {id:#x} {sig}");
    }
    // No value table the Rust side does not check.
    let mut count = 0;
    for vd in dbc.value_descriptions() {
        if let ValueDescription::Signal {
            message_id, name, ..
        } = vd
        {
            let id = std_id(message_id);
            assert!(
                expected.iter().any(|(i, s, _)| *i == id && s == name),
                "unchecked VAL_ {id:#x} {name}"
            );
            count += 1;
        }
    }
    assert_eq!(count, expected.len());
    // Every product code is a CiA-301-plausible code: a standard class or
    // the device-specific 0xFFxx range.
    for (c, name) in EmcyCode::KNOWN {
        let class = c.0 >> 12;
        assert!(
            c.0 == 0 || matches!(class, 0x1..=0x9) || c.0 >> 8 == 0xFF,
            "{name} {:#06x}",
            c.0
        );
    }
}

fn message_attr(dbc: &Dbc, attr: &str, id: u16) -> Option<f64> {
    dbc.attribute_values().iter().find_map(|a| match a.value() {
        AttributeValuedForObjectType::MessageDefinition(mid, Some(v))
            if a.name() == attr && std_id(mid) == id =>
        {
            Some(attr_f64(v))
        }
        _ => None,
    })
}

fn attr_f64(v: &AttributeValue) -> f64 {
    match v {
        AttributeValue::U64(x) => *x as f64,
        AttributeValue::I64(x) => *x as f64,
        AttributeValue::Double(x) => *x,
        AttributeValue::String(s) => panic!("string attribute {s}"),
    }
}

fn node_id_attr(dbc: &Dbc, node: &str) -> Option<f64> {
    dbc.attribute_values().iter().find_map(|a| match a.value() {
        AttributeValuedForObjectType::NetworkNode(n, v) if a.name() == "NodeId" && n == node => {
            Some(attr_f64(v))
        }
        _ => None,
    })
}

#[test]
fn frame_format_is_vectors_enum_with_classic_as_default() {
    let text = dbc_text();
    // The definition as Vector and cantools write it: index 14 is
    // StandardCAN_FD, the default StandardCAN.
    let definition = "BA_DEF_ BO_  \"VFrameFormat\" ENUM  \"StandardCAN\",\"ExtendedCAN\",\"reserved\",\"J1939PG\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"StandardCAN_FD\",\"ExtendedCAN_FD\";";
    assert!(text.contains(definition), "VFrameFormat definition");
    assert!(text.contains("BA_DEF_DEF_  \"VFrameFormat\" \"StandardCAN\";"));
    let fd: Vec<&str> = layout::MESSAGES
        .iter()
        .filter(|m| m.format == FrameFormat::Fd)
        .map(|m| m.name)
        .collect();
    assert_eq!(fd, ["valve_command_fd", "valve_feedback_fd"]);
}

#[test]
fn default_node_ids_and_cycle_times() {
    let dbc = load();
    for role in NodeRole::ALL {
        assert_eq!(
            node_id_attr(&dbc, role.dbc_name()),
            Some(f64::from(NodeIds::DEFAULT.get(role))),
            "NodeId of {}",
            role.dbc_name()
        );
    }
    let n = NodeIds::DEFAULT;
    let sync = message_attr(&dbc, "GenMsgCycleTime", 0x080).expect("sync cycle time");
    let status = message_attr(
        &dbc,
        "GenMsgCycleTime",
        layout::controller_status::MESSAGE.id(&n, NodeRole::Controller),
    )
    .expect("controller_status cycle time");
    assert_eq!(
        status,
        sync * f64::from(BusLoadParams::DEFAULT_CONTROLLER_STATUS_EVERY),
        "controller_status period = divider × loop period"
    );
    // Every SYNC-driven frame runs at the loop period.
    for m in [
        &layout::valve_command::MESSAGE,
        &layout::valve_status::MESSAGE,
        &layout::actuator_position::MESSAGE,
        &layout::valve_pressures::MESSAGE,
        &layout::valve_command_fd::MESSAGE,
        &layout::valve_feedback_fd::MESSAGE,
    ] {
        let node = match m.cob_id {
            CobId::Node { node, .. } => node,
            _ => unreachable!("PDO"),
        };
        assert_eq!(
            message_attr(&dbc, "GenMsgCycleTime", m.id(&n, node)),
            Some(sync),
            "{}",
            m.name
        );
    }
}

// ---------------------------------------------------------------------------
// docs/protocol.md

const BEGIN: &str = "<!-- BEGIN GENERATED FROM servo.dbc: do not edit, see below -->";
const END: &str = "<!-- END GENERATED FROM servo.dbc -->";

fn num(x: f64) -> String {
    if x != 0.0 && x.abs() < 1e-3 {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

fn message_comment(dbc: &Dbc, id: &MessageId) -> String {
    dbc.message_comment(*id).unwrap_or("").to_string()
}

fn signal_comment(dbc: &Dbc, id: &MessageId, name: &str) -> String {
    dbc.comments()
        .iter()
        .find_map(|c| match c {
            Comment::Signal {
                message_id,
                name: n,
                comment,
            } if message_id == id && n == name => Some(comment.clone()),
            _ => None,
        })
        .unwrap_or_default()
}

/// The generated part of docs/protocol.md, from the DBC alone.
fn generated_tables(dbc: &Dbc) -> String {
    let mut messages: Vec<_> = dbc.messages().iter().collect();
    messages.sort_by_key(|m| std_id(m.id()));
    let mut out = String::new();
    out.push_str(BEGIN);
    out.push_str("\n\n### Frames\n\n");
    out.push_str(
        "| ID | message | sender | receivers | period | bytes | signals (unit) | description |\n",
    );
    out.push_str("|---|---|---|---|---|---|---|---|\n");
    for m in &messages {
        let id = std_id(m.id());
        let sender = match m.transmitter() {
            Transmitter::NodeName(n) => n.clone(),
            Transmitter::VectorXXX => "-".into(),
        };
        let mut receivers: Vec<String> = Vec::new();
        for s in m.signals() {
            for r in s.receivers() {
                if !receivers.contains(r) {
                    receivers.push(r.clone());
                }
            }
        }
        let period = match message_attr(dbc, "GenMsgCycleTime", id) {
            Some(ms) if ms > 0.0 => format!("{} ms", num(ms)),
            _ => "event".to_string(),
        };
        let signals: Vec<String> = m
            .signals()
            .iter()
            .map(|s| {
                if s.unit().is_empty() {
                    format!("`{}`", s.name())
                } else {
                    format!("`{}` ({})", s.name(), s.unit())
                }
            })
            .collect();
        let bytes = match message_attr(dbc, "VFrameFormat", id) {
            Some(14.0) => format!("{} (FD)", m.size()),
            _ => m.size().to_string(),
        };
        let _ = writeln!(
            out,
            "| 0x{id:03X} | `{}` | {sender} | {} | {period} | {bytes} | {} | {} |",
            m.name(),
            receivers.join(", "),
            signals.join(", "),
            message_comment(dbc, m.id()),
        );
    }
    out.push_str("\n### Signals\n\n");
    out.push_str(
        "Physical value = raw × factor + offset. All signals are little-endian (Intel).\n\n",
    );
    out.push_str("| message | signal | start bit | bits | type | factor | offset | min | max | unit | description |\n");
    out.push_str("|---|---|---|---|---|---|---|---|---|---|---|\n");
    for m in &messages {
        for s in m.signals() {
            let ty = match s.value_type() {
                ValueType::Signed => format!("i{}", s.size),
                ValueType::Unsigned => format!("u{}", s.size),
            };
            let _ = writeln!(
                out,
                "| `{}` | `{}` | {} | {} | {ty} | {} | {} | {} | {} | {} | {} |",
                m.name(),
                s.name(),
                s.start_bit,
                s.size,
                num(s.factor),
                num(s.offset),
                num(s.min),
                num(s.max),
                s.unit(),
                signal_comment(dbc, m.id(), s.name()),
            );
        }
    }
    // Value tables, each distinct table once with the signals that use it.
    // (values, signals using them, print values in hex)
    let mut tables: Vec<(ValueTable, Vec<String>, bool)> = Vec::new();
    for m in &messages {
        for s in m.signals() {
            if let Some(v) = dbc.value_descriptions_for_signal(*m.id(), s.name()) {
                let v: Vec<(u64, String)> = v
                    .iter()
                    .map(|d| (*d.id() as u64, d.description().clone()))
                    .collect();
                let user = format!("`{}.{}`", m.name(), s.name());
                match tables.iter_mut().find(|(t, _, _)| *t == v) {
                    Some((_, users, _)) => users.push(user),
                    None => tables.push((v, vec![user], s.size >= 16)),
                }
            }
        }
    }
    out.push_str("\n### Value tables\n");
    for (values, users, hex) in &tables {
        let _ = write!(
            out,
            "\n{}:\n\n| value | name |\n|---|---|\n",
            users.join(", ")
        );
        for (v, name) in values {
            if *hex {
                let _ = writeln!(out, "| 0x{v:04X} | `{name}` |");
            } else {
                let _ = writeln!(out, "| {v} | `{name}` |");
            }
        }
    }
    out.push('\n');
    out.push_str(END);
    out
}

#[test]
fn docs_protocol_md_matches_dbc() {
    let dbc = load();
    let tables = generated_tables(&dbc);
    let path = manifest_dir().join("../docs/protocol.md");
    let doc =
        std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    let (start, end) = match (doc.find(BEGIN), doc.find(END)) {
        (Some(s), Some(e)) if s < e => (s, e + END.len()),
        _ => panic!("docs/protocol.md lacks the markers {BEGIN:?} … {END:?}"),
    };
    let current = &doc[start..end];
    if current == tables {
        return;
    }
    if std::env::var_os("UPDATE_PROTOCOL_DOC").is_some() {
        let updated = format!("{}{}{}", &doc[..start], tables, &doc[end..]);
        std::fs::write(&path, updated).expect("write docs/protocol.md");
        eprintln!("updated {}", path.display());
        return;
    }
    panic!(
        "docs/protocol.md is out of date with protocol/servo.dbc; regenerate it with\n\
         UPDATE_PROTOCOL_DOC=1 cargo test -p firmware-model --test protocol_dbc"
    );
}
