//! Round trips through the codec, one generic test over every message (the
//! list is `protocol::visit_messages`), and the error variant of every kind
//! of bad input.

mod protocol_common;

use firmware_model::protocol::layout::SignalLayout;
use firmware_model::protocol::*;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use protocol_common::node_ids;
use std::cell::Cell;

// ---------------------------------------------------------------------------
// the generic round trip

/// A raw count of `s` inside its range: the ends, small counts (where the
/// bits of control words and the enumerated states are), anything.
fn raw(s: &SignalLayout) -> BoxedStrategy<i64> {
    let (lo, hi) = (s.raw_min, s.raw_max);
    prop_oneof![
        1 => Just(lo),
        1 => Just(hi),
        4 => (0i64..=0x3F).prop_map(move |v| v.clamp(lo, hi)),
        4 => lo..=hi,
    ]
    .boxed()
}

/// The payload with each signal of `layout` set to its raw count.
fn payload(layout: &MessageLayout, raws: &[i64]) -> Payload {
    let mut d = [0u8; MAX_DATA_LEN];
    for (s, r) in layout.signals.iter().zip(raws) {
        s.insert_raw(*r, &mut d);
    }
    d
}

/// The node on whose id `M` is received: the layout's, or any for the
/// messages every node sends.
fn role<M: MessageRepr>(any: NodeRole) -> NodeRole {
    match M::LAYOUT.cob_id {
        layout::CobId::EveryNode { .. } => any,
        _ => M::LAYOUT.addressed_node().unwrap_or(NodeRole::Controller),
    }
}

/// For every message: any in-range payload either decodes, re-encodes to
/// the same bytes, emits on the id the layout gives and parses back to the
/// same message (through `Codec::parse`, `parse_frame` of our and of a
/// foreign frame type, and the `Message` enum), or is refused naming this
/// message and one of its signals.
struct RoundTrip {
    messages: Vec<&'static str>,
}

impl MessageVisitor for RoundTrip {
    fn visit<M: MessageRepr>(&mut self) {
        let layout = M::LAYOUT;
        self.messages.push(layout.name);
        let raws: Vec<BoxedStrategy<i64>> = layout.signals.iter().map(raw).collect();
        let roles = proptest::sample::select(NodeRole::ALL.to_vec());
        let accepted = Cell::new(0u32);
        let cases = 2000;
        let mut runner = TestRunner::new(Config::with_cases(cases));
        runner
            .run(&(node_ids(1, 3), roles, raws), |(nodes, any, raws)| {
                let node = role::<M>(any);
                let data = payload(layout, &raws);
                let m = match M::decode(node, &data) {
                    Ok(m) => m,
                    Err(ParseError::OutOfRange {
                        message, signal, ..
                    })
                    | Err(ParseError::ReservedBits {
                        message, signal, ..
                    }) => {
                        prop_assert_eq!(message, layout.name);
                        prop_assert!(layout.signal(signal).is_some(), "{}", signal);
                        return Ok(());
                    }
                    Err(e) => return Err(TestCaseError::fail(format!("{e}"))),
                };
                accepted.set(accepted.get() + 1);
                let mut again = [0u8; MAX_DATA_LEN];
                prop_assert!(m.encode(&mut again).is_ok());
                prop_assert_eq!(again, data, "re-encoded payload");
                let codec = Codec::new(nodes);
                let frame = codec
                    .emit_repr(&m)
                    .map_err(|e| TestCaseError::fail(format!("emit {m:?}: {:?}", e)))?;
                prop_assert_eq!(frame.id(), layout.id(&nodes, node));
                prop_assert_eq!(codec.lookup(frame.id()), Some((layout, node)));
                prop_assert_eq!(frame.len(), layout.len);
                prop_assert_eq!(frame.data(), &data[..usize::from(layout.len)]);
                let message: Message = m.into();
                prop_assert_eq!(codec.emit(&message), Ok(frame));
                prop_assert_eq!(codec.parse(frame.id(), frame.data()), Ok(message));
                prop_assert_eq!(codec.parse_frame(&frame), Ok(message));
                let foreign: ForeignFrame = embedded_can::Frame::new(
                    embedded_can::StandardId::new(frame.id()).expect("11-bit"),
                    frame.data(),
                )
                .expect("foreign frame");
                prop_assert_eq!(codec.parse_frame(&foreign), Ok(message));
                Ok(())
            })
            .unwrap_or_else(|e| panic!("{}: {e}", layout.name));
        // Not vacuous: a good share of the payloads are valid messages.
        assert!(
            accepted.get() >= cases / 10,
            "{}: only {} of {cases} payloads decoded",
            layout.name,
            accepted.get()
        );
    }
}

#[test]
fn every_message_round_trips() {
    let mut v = RoundTrip {
        messages: Vec::new(),
    };
    visit_messages(&mut v);
    let table: Vec<&str> = layout::MESSAGES.iter().map(|m| m.name).collect();
    assert_eq!(v.messages, table, "visit_messages covers the layout table");
}

/// A frame type from "another HAL", to show `parse_frame` takes any
/// `embedded_can::Frame`.
#[derive(Debug, Clone)]
struct ForeignFrame {
    id: embedded_can::Id,
    remote: bool,
    dlc: usize,
    data: Vec<u8>,
}

impl embedded_can::Frame for ForeignFrame {
    fn new(id: impl Into<embedded_can::Id>, data: &[u8]) -> Option<Self> {
        Some(ForeignFrame {
            id: id.into(),
            remote: false,
            dlc: data.len(),
            data: data.to_vec(),
        })
    }
    fn new_remote(id: impl Into<embedded_can::Id>, dlc: usize) -> Option<Self> {
        Some(ForeignFrame {
            id: id.into(),
            remote: true,
            dlc,
            data: Vec::new(),
        })
    }
    fn is_extended(&self) -> bool {
        matches!(self.id, embedded_can::Id::Extended(_))
    }
    fn is_remote_frame(&self) -> bool {
        self.remote
    }
    fn id(&self) -> embedded_can::Id {
        self.id
    }
    fn dlc(&self) -> usize {
        self.dlc
    }
    fn data(&self) -> &[u8] {
        &self.data
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// Out-of-range physical values are refused, naming the signal.
    #[test]
    fn out_of_range_values_are_refused(excess in 1.0f64..1e6, below in any::<bool>()) {
        let s = &layout::valve_command::CURRENT_SETPOINT;
        let v = if below { s.min() - excess * s.factor } else { s.max() + excess * s.factor };
        let msg = Message::ValveCommand(ValveCommand {
            control_word: ControlWord::ACTIVE,
            current_setpoint_a: v,
            sync_counter: SyncCounter::FIRST,
        });
        let e = Codec::default().emit(&msg).expect_err("out of range");
        prop_assert_eq!(e, EmitError::OutOfRange { message: "valve_command", signal: "current_setpoint", value: v });
    }
}

// ---------------------------------------------------------------------------
// error variants, one by one

fn codec() -> Codec {
    Codec::new(NodeIds::DEFAULT)
}

#[test]
fn unknown_id() {
    for id in [
        0x000, 0x07F, 0x082, 0x180, 0x182, 0x211, 0x705, 0x7FF, 0x800, 0xFFFF,
    ] {
        assert_eq!(
            codec().parse(id, &[0; 8]),
            Err(ParseError::UnknownId { id }),
            "{id:#x}"
        );
    }
}

#[test]
fn wrong_length() {
    assert_eq!(
        codec().parse(0x080, &[]),
        Err(ParseError::WrongLength {
            message: "sync",
            expected: 1,
            actual: 0
        })
    );
    assert_eq!(
        codec().parse(0x210, &[0; 8]),
        Err(ParseError::WrongLength {
            message: "valve_command",
            expected: 7,
            actual: 8
        })
    );
    assert_eq!(
        codec().parse(0x1A0, &[0; 12]),
        Err(ParseError::WrongLength {
            message: "actuator_position",
            expected: 5,
            actual: 12
        })
    );
}

#[test]
fn out_of_range_raw_values() {
    // SYNC counter 0 and 241.
    for raw in [0u8, 241, 255] {
        assert_eq!(
            codec().parse(0x080, &[raw]),
            Err(ParseError::OutOfRange {
                message: "sync",
                signal: "sync_counter",
                raw: i64::from(raw)
            })
        );
    }
    // Current beyond ±1 A: raw 1_000_001 µA.
    let mut d = [0u8; 7];
    d[0] = 0x07;
    d[2..6].copy_from_slice(&1_000_001i32.to_le_bytes());
    d[6] = 1;
    assert_eq!(
        codec().parse(0x210, &d),
        Err(ParseError::OutOfRange {
            message: "valve_command",
            signal: "current_setpoint",
            raw: 1_000_001
        })
    );
    // Spool beyond ±10 mm.
    let mut d = [0u8; 7];
    d[2..6].copy_from_slice(&(-100_001i32).to_le_bytes());
    d[6] = 9;
    assert_eq!(
        codec().parse(0x190, &d),
        Err(ParseError::OutOfRange {
            message: "valve_status",
            signal: "spool_position",
            raw: -100_001
        })
    );
    // Controller state 5, NMT state 1.
    assert_eq!(
        codec().parse(0x181, &[5, 0, 0, 0, 0, 0, 0, 0]),
        Err(ParseError::OutOfRange {
            message: "controller_status",
            signal: "state",
            raw: 5
        })
    );
    assert_eq!(
        codec().parse(0x710, &[1]),
        Err(ParseError::OutOfRange {
            message: "heartbeat",
            signal: "nmt_state",
            raw: 1
        })
    );
    assert_eq!(
        codec().parse(0x710, &[0x85]),
        Err(ParseError::OutOfRange {
            message: "heartbeat",
            signal: "nmt_state",
            raw: 0x85
        })
    );
}

#[test]
fn reserved_bits() {
    assert_eq!(
        codec().parse(0x210, &[0x17, 0, 0, 0, 0, 0, 1]),
        Err(ParseError::ReservedBits {
            message: "valve_command",
            signal: "control_word",
            bits: 0x10
        })
    );
    assert_eq!(
        codec().parse(0x210, &[0x07, 0x80, 0, 0, 0, 0, 1]),
        Err(ParseError::ReservedBits {
            message: "valve_command",
            signal: "control_word",
            bits: 0x8000
        })
    );
    assert_eq!(
        codec().parse(0x190, &[0x40, 0, 0, 0, 0, 0, 1]),
        Err(ParseError::ReservedBits {
            message: "valve_status",
            signal: "status_word",
            bits: 0x40
        })
    );
    assert_eq!(
        codec().parse(0x090, &[0x10, 0x81, 0x41, 0, 0, 0, 0, 0]),
        Err(ParseError::ReservedBits {
            message: "emcy",
            signal: "error_register",
            bits: 0x40
        })
    );
    // And on the emit side.
    let msg = Message::ValveCommand(ValveCommand {
        control_word: ControlWord(0x0107),
        current_setpoint_a: 0.0,
        sync_counter: SyncCounter::FIRST,
    });
    assert_eq!(
        codec().emit(&msg),
        Err(EmitError::ReservedBits {
            message: "valve_command",
            signal: "control_word",
            bits: 0x100
        })
    );
}

#[test]
fn extended_and_remote_frames() {
    let ext: ForeignFrame = embedded_can::Frame::new(
        embedded_can::ExtendedId::new(0x210).expect("29-bit"),
        &[0; 7],
    )
    .expect("frame");
    assert_eq!(
        codec().parse_frame(&ext),
        Err(ParseError::ExtendedId { id: 0x210 })
    );
    let rtr: ForeignFrame =
        embedded_can::Frame::new_remote(embedded_can::StandardId::new(0x190).expect("11-bit"), 7)
            .expect("frame");
    assert_eq!(
        codec().parse_frame(&rtr),
        Err(ParseError::RemoteFrame { id: 0x190 })
    );
}

#[test]
fn nan_and_infinity_are_refused() {
    for v in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let msg = Message::ValvePressures(ValvePressures {
            supply_pressure_pa: 2e6,
            pressure_a_pa: v,
            pressure_b_pa: 1e6,
        });
        assert_eq!(
            codec().emit(&msg),
            Err(EmitError::NotFinite {
                message: "valve_pressures",
                signal: "pressure_a"
            })
        );
    }
    let msg = Message::ValvePressures(ValvePressures {
        supply_pressure_pa: 2e6,
        pressure_a_pa: 1e6,
        pressure_b_pa: -2e5,
    });
    assert_eq!(
        codec().emit(&msg),
        Err(EmitError::OutOfRange {
            message: "valve_pressures",
            signal: "pressure_b",
            value: -2e5
        })
    );
    let msg = Message::ControllerStatus(ControllerStatus {
        state: ControllerState::Active,
        fault_code: EmcyCode::NO_ERROR,
        scheduled_gain_a_per_m: 1e9,
        dither_m_omega: 1.0,
        loop_overruns: 0,
    });
    assert!(matches!(
        codec().emit(&msg),
        Err(EmitError::OutOfRange {
            signal: "scheduled_gain",
            ..
        })
    ));
}

#[test]
fn known_frames_byte_for_byte() {
    let c = codec();
    let f = c
        .emit(&Message::ValveCommand(ValveCommand {
            control_word: ControlWord::ACTIVE,
            current_setpoint_a: 0.0125,
            sync_counter: SyncCounter::new(42).expect("in range"),
        }))
        .expect("emit");
    assert_eq!(f.id(), 0x210);
    // 12 500 µA = 0x000030D4.
    assert_eq!(f.data(), &[0x07, 0x00, 0xD4, 0x30, 0x00, 0x00, 42]);
    let f = c
        .emit(&Message::ValvePressures(ValvePressures {
            supply_pressure_pa: 1.96133e6,
            pressure_a_pa: -100_000.0,
            pressure_b_pa: 0.0,
        }))
        .expect("emit");
    assert_eq!(f.id(), 0x290);
    // (1 961 330 + 100 000) / 1000 = 2061 = 0x080D; 0 Pa = raw 100 = 0x64.
    assert_eq!(f.data(), &[0x0D, 0x08, 0x00, 0x00, 0x64, 0x00]);
    let f = c
        .emit(&Message::Emcy(Emcy {
            node: NodeRole::Valve,
            error_code: EmcyCode::FEEDBACK_TIMEOUT,
            error_register: ErrorRegister(ErrorRegister::GENERIC | ErrorRegister::COMMUNICATION),
            vendor_data: [1, 2, 3, 4, 5],
        }))
        .expect("emit");
    assert_eq!(f.id(), 0x090);
    assert_eq!(f.data(), &[0x30, 0x81, 0x11, 1, 2, 3, 4, 5]);
    let f = c
        .emit(&Message::Heartbeat(Heartbeat {
            node: NodeRole::Sensor,
            state: NmtState::Operational,
        }))
        .expect("emit");
    assert_eq!((f.id(), f.data()), (0x720, &[5u8][..]));
    let f = c
        .emit(&Message::ActuatorPosition(ActuatorPosition {
            position_m: -0.5,
            sync_counter: SyncCounter::new(240).expect("in range"),
        }))
        .expect("emit");
    assert_eq!(f.id(), 0x1A0);
    assert_eq!(f.data(), &[0xC0, 0xB4, 0xB3, 0xFF, 240]);
    let f = c
        .emit(&Message::ControllerStatus(ControllerStatus {
            state: ControllerState::Active,
            fault_code: EmcyCode::POSITION_LIMIT,
            scheduled_gain_a_per_m: 123.45,
            dither_m_omega: 2.5,
            loop_overruns: 7,
        }))
        .expect("emit");
    assert_eq!(f.id(), 0x181);
    // state 3; 0xFF02; 12 345 = 0x3039 (0.01 A/m); 2 500 = 0x09C4 (0.001); 7.
    assert_eq!(f.data(), &[3, 0x02, 0xFF, 0x39, 0x30, 0xC4, 0x09, 7]);
    // Another valve node id moves valve frames only.
    let c = Codec::new(NodeIds::new(0x05, 0x11, 0x22).expect("valid"));
    let f = c
        .emit(&Message::Sync(SyncObject {
            counter: SyncCounter::FIRST,
        }))
        .expect("emit");
    assert_eq!((f.id(), f.data()), (0x080, &[1u8][..]));
    assert_eq!(
        c.emit(&Message::PositionSetpoint(PositionSetpoint {
            position_m: 0.0
        }))
        .expect("emit")
        .id(),
        0x305
    );
    assert_eq!(
        c.emit(&Message::ValveStatus(ValveStatus {
            status_word: StatusWord(0xF),
            spool_position_m: 0.0,
            sync_counter: SyncCounter::FIRST,
        }))
        .expect("emit")
        .id(),
        0x191
    );
}

#[test]
fn status_word_state() {
    assert_eq!(StatusWord(0).state(), ValveState::Disabled);
    assert_eq!(StatusWord(0b1001).state(), ValveState::Disabled);
    assert_eq!(StatusWord(0b1011).state(), ValveState::Hold);
    assert_eq!(StatusWord(0b1111).state(), ValveState::Active);
    assert_eq!(StatusWord(0b1_0111).state(), ValveState::Fault);
    assert_eq!(ControlWord::ACTIVE.0, 0x7);
    assert_eq!(ControlWord::HOLD.with_reset_fault().0, 0xB);
    assert_eq!(EmcyCode(0x8130).name(), Some("feedback_timeout"));
    assert_eq!(EmcyCode(0x1234).name(), None);
}
