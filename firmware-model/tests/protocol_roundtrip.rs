//! Round trips through the codec and the error variant of every kind of bad
//! input.

use firmware_model::protocol::layout::{self, SignalLayout};
use firmware_model::protocol::*;
use proptest::prelude::*;

// ---------------------------------------------------------------------------
// strategies

fn phys(s: &'static SignalLayout) -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => s.min()..=s.max(),
        1 => Just(s.min()),
        1 => Just(s.max()),
        1 => Just(0.0f64.clamp(s.min(), s.max())),
    ]
}

fn counter() -> impl Strategy<Value = SyncCounter> {
    (1u8..=240).prop_map(|v| SyncCounter::new(v).expect("1..=240"))
}

fn role() -> impl Strategy<Value = NodeRole> {
    prop_oneof![
        Just(NodeRole::Controller),
        Just(NodeRole::Valve),
        Just(NodeRole::Sensor)
    ]
}

/// Three distinct node ids from indices into the shrinking set of free ids
/// (no rejection, so a million cases never hit proptest's reject limit).
fn distinct_node_ids((c, v, s): (u8, u8, u8)) -> NodeIds {
    let v = if v >= c { v + 1 } else { v };
    let (lo, hi) = if c < v { (c, v) } else { (v, c) };
    let s = if s >= lo { s + 1 } else { s };
    let s = if s >= hi { s + 1 } else { s };
    NodeIds::new(c, v, s).expect("distinct ids in 1..=127")
}

fn node_ids() -> impl Strategy<Value = NodeIds> {
    prop_oneof![
        1 => Just(NodeIds::DEFAULT),
        3 => (1u8..=127, 1u8..=126, 1u8..=125).prop_map(distinct_node_ids),
    ]
}

fn nmt() -> impl Strategy<Value = NmtState> {
    proptest::sample::select(NmtState::ALL.map(|(s, _)| s).to_vec())
}

fn controller_state() -> impl Strategy<Value = ControllerState> {
    proptest::sample::select(ControllerState::ALL.map(|(s, _)| s).to_vec())
}

fn message() -> impl Strategy<Value = Message> {
    use layout::*;
    prop_oneof![
        counter().prop_map(|counter| Message::Sync(SyncObject { counter })),
        (
            0u16..=0xF,
            phys(&valve_command::CURRENT_SETPOINT),
            counter()
        )
            .prop_map(|(w, i, c)| {
                Message::ValveCommand(ValveCommand {
                    control_word: ControlWord(w),
                    current_setpoint_a: i,
                    sync_counter: c,
                })
            }),
        (0u16..=0x3F, phys(&valve_status::SPOOL_POSITION), counter()).prop_map(|(w, y, c)| {
            Message::ValveStatus(ValveStatus {
                status_word: StatusWord(w),
                spool_position_m: y,
                sync_counter: c,
            })
        }),
        (phys(&actuator_position::POSITION), counter()).prop_map(|(x, c)| {
            Message::ActuatorPosition(ActuatorPosition {
                position_m: x,
                sync_counter: c,
            })
        }),
        (
            phys(&valve_pressures::SUPPLY_PRESSURE),
            phys(&valve_pressures::PRESSURE_A),
            phys(&valve_pressures::PRESSURE_B)
        )
            .prop_map(|(s, a, b)| Message::ValvePressures(ValvePressures {
                supply_pressure_pa: s,
                pressure_a_pa: a,
                pressure_b_pa: b,
            })),
        phys(&position_setpoint::POSITION)
            .prop_map(|x| Message::PositionSetpoint(PositionSetpoint { position_m: x })),
        (
            controller_state(),
            any::<u16>(),
            phys(&controller_status::SCHEDULED_GAIN),
            phys(&controller_status::DITHER_M_OMEGA),
            any::<u8>()
        )
            .prop_map(
                |(state, f, g, m, o)| Message::ControllerStatus(ControllerStatus {
                    state,
                    fault_code: EmcyCode(f),
                    scheduled_gain_a_per_m: g,
                    dither_m_omega: m,
                    loop_overruns: o,
                })
            ),
        (role(), nmt()).prop_map(|(node, state)| Message::Heartbeat(Heartbeat { node, state })),
        (role(), any::<u16>(), any::<u8>(), any::<[u8; 5]>()).prop_map(|(node, c, r, v)| {
            Message::Emcy(Emcy {
                node,
                error_code: EmcyCode(c),
                error_register: ErrorRegister(r & !ErrorRegister::RESERVED_MASK),
                vendor_data: v,
            })
        }),
    ]
}

// ---------------------------------------------------------------------------
// comparison within one LSB

fn lsb_close(what: &str, s: &SignalLayout, sent: f64, got: f64) -> Result<(), TestCaseError> {
    let tol = s.factor * 0.5 + 1e-12 * sent.abs().max(1.0);
    prop_assert!(
        (sent - got).abs() <= tol,
        "{what}: sent {sent}, got {got}, off by {} > {tol}",
        (sent - got).abs()
    );
    Ok(())
}

fn same(sent: &Message, got: &Message) -> Result<(), TestCaseError> {
    use layout::*;
    match (sent, got) {
        (Message::ValveCommand(a), Message::ValveCommand(b)) => {
            prop_assert_eq!(a.control_word, b.control_word);
            prop_assert_eq!(a.sync_counter, b.sync_counter);
            lsb_close(
                "current",
                &valve_command::CURRENT_SETPOINT,
                a.current_setpoint_a,
                b.current_setpoint_a,
            )
        }
        (Message::ValveStatus(a), Message::ValveStatus(b)) => {
            prop_assert_eq!(a.status_word, b.status_word);
            prop_assert_eq!(a.sync_counter, b.sync_counter);
            lsb_close(
                "spool",
                &valve_status::SPOOL_POSITION,
                a.spool_position_m,
                b.spool_position_m,
            )
        }
        (Message::ActuatorPosition(a), Message::ActuatorPosition(b)) => {
            prop_assert_eq!(a.sync_counter, b.sync_counter);
            lsb_close(
                "position",
                &actuator_position::POSITION,
                a.position_m,
                b.position_m,
            )
        }
        (Message::ValvePressures(a), Message::ValvePressures(b)) => {
            lsb_close(
                "p_s",
                &valve_pressures::SUPPLY_PRESSURE,
                a.supply_pressure_pa,
                b.supply_pressure_pa,
            )?;
            lsb_close(
                "p_a",
                &valve_pressures::PRESSURE_A,
                a.pressure_a_pa,
                b.pressure_a_pa,
            )?;
            lsb_close(
                "p_b",
                &valve_pressures::PRESSURE_B,
                a.pressure_b_pa,
                b.pressure_b_pa,
            )
        }
        (Message::PositionSetpoint(a), Message::PositionSetpoint(b)) => lsb_close(
            "setpoint",
            &position_setpoint::POSITION,
            a.position_m,
            b.position_m,
        ),
        (Message::ControllerStatus(a), Message::ControllerStatus(b)) => {
            prop_assert_eq!(a.state, b.state);
            prop_assert_eq!(a.fault_code, b.fault_code);
            prop_assert_eq!(a.loop_overruns, b.loop_overruns);
            lsb_close(
                "gain",
                &controller_status::SCHEDULED_GAIN,
                a.scheduled_gain_a_per_m,
                b.scheduled_gain_a_per_m,
            )?;
            lsb_close(
                "mΩ",
                &controller_status::DITHER_M_OMEGA,
                a.dither_m_omega,
                b.dither_m_omega,
            )
        }
        // Integer-only messages come back exactly.
        (a, b) => {
            prop_assert_eq!(a, b);
            Ok(())
        }
    }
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

    /// emit → parse gives back the same values, within one LSB.
    #[test]
    fn emit_then_parse_round_trips(nodes in node_ids(), msg in message()) {
        let codec = Codec::new(nodes);
        let frame = codec.emit(&msg).expect("in-range message emits");
        let (layout, _) = codec.lookup(frame.id()).expect("emitted id is known");
        prop_assert_eq!(usize::from(frame.len()), frame.data().len());
        prop_assert_eq!(frame.len(), layout.len);
        let back = codec.parse(frame.id(), frame.data()).expect("emitted frame parses");
        same(&msg, &back)?;
        // And once more: the parsed message re-emits the identical frame.
        prop_assert_eq!(codec.emit(&back).expect("re-emit"), frame);
        // Through a foreign embedded-can frame type.
        let foreign: ForeignFrame = embedded_can::Frame::new(
            embedded_can::StandardId::new(frame.id()).expect("11-bit"),
            frame.data(),
        ).expect("foreign frame");
        prop_assert_eq!(codec.parse_frame(&foreign).expect("parse foreign"), back);
        // Through our own Frame via the trait.
        prop_assert_eq!(codec.parse_frame(&frame).expect("parse own"), back);
    }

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
