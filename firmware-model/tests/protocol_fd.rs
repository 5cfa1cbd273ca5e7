//! The CAN FD messages beside the classic ones: the classic bytes inside
//! them, padding, lengths and errors that name the FD message. (Their round
//! trips and the cantools check run with every message in
//! `protocol_roundtrip.rs` and `protocol_cantools.rs`.)

use firmware_model::protocol::*;

fn codec() -> Codec {
    Codec::new(NodeIds::DEFAULT)
}

/// `valve_feedback_fd` is `valve_status` followed by `valve_pressures`,
/// padded to 16 bytes; `valve_command_fd` begins with `valve_command`.
#[test]
fn fd_messages_carry_the_classic_bytes() {
    let c = codec();
    let status = ValveStatus {
        status_word: StatusWord(0x000F),
        spool_position_m: -1.234_5e-3,
        sync_counter: SyncCounter::new(77).expect("in range"),
    };
    let pressures = ValvePressures {
        supply_pressure_pa: 21e6,
        pressure_a_pa: 10.5e6,
        pressure_b_pa: -0.1e6,
    };
    let fb = c
        .emit_repr(&ValveFeedbackFd { status, pressures })
        .expect("in range");
    assert_eq!((fb.id(), fb.len()), (0x390, 16));
    assert!(fb.needs_fd());
    let s = c.emit_repr(&status).expect("in range");
    let p = c.emit_repr(&pressures).expect("in range");
    assert_eq!(&fb.data()[..7], s.data());
    assert_eq!(&fb.data()[7..13], p.data());
    assert_eq!(&fb.data()[13..], &[0, 0, 0]);
    // Padding is ignored on receipt.
    let mut padded = [0u8; 16];
    padded.copy_from_slice(fb.data());
    padded[15] = 0xFF;
    assert_eq!(
        c.parse(0x390, &padded),
        Ok(Message::ValveFeedbackFd(ValveFeedbackFd {
            status,
            pressures
        }))
    );

    let command = ValveCommand {
        control_word: ControlWord::ACTIVE,
        current_setpoint_a: 0.0125,
        sync_counter: SyncCounter::FIRST,
    };
    let fd = ValveCommandFd {
        command,
        dither_current_a: -0.002,
        dither_half_period_cycles: 3,
    };
    let f = c.emit_repr(&fd).expect("in range");
    assert_eq!((f.id(), f.len()), (0x410, 12));
    assert_eq!(
        &f.data()[..7],
        c.emit_repr(&command).expect("in range").data()
    );
    // −2000 µA as a 24-bit two's complement, then 3 as a u16.
    assert_eq!(&f.data()[7..], &[0x30, 0xF8, 0xFF, 3, 0]);
    assert_eq!(c.parse(0x410, f.data()), Ok(Message::ValveCommandFd(fd)));
}

#[test]
fn fd_messages_refuse_other_lengths_and_name_themselves() {
    let c = codec();
    for (id, name, expected) in [
        (0x390u16, "valve_feedback_fd", 16u8),
        (0x410, "valve_command_fd", 12),
    ] {
        for len in [0usize, 7, 8, 12, 13, 16, 20, 64] {
            if len == usize::from(expected) {
                continue;
            }
            assert_eq!(
                c.parse(id, &[0u8; 64][..len]),
                Err(ParseError::WrongLength {
                    message: name,
                    expected,
                    actual: len
                }),
                "{name} {len}"
            );
        }
    }
    let e = c
        .emit_repr(&ValveCommandFd {
            command: ValveCommand {
                control_word: ControlWord::ACTIVE,
                current_setpoint_a: 0.0,
                sync_counter: SyncCounter::FIRST,
            },
            dither_current_a: 1.5,
            dither_half_period_cycles: 1,
        })
        .expect_err("above 1 A");
    assert_eq!(
        e,
        EmitError::OutOfRange {
            message: "valve_command_fd",
            signal: "dither_current",
            value: 1.5
        }
    );
}
