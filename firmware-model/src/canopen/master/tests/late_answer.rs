//! A slow device's answer to a request of an earlier, timed-out attempt
//! (servod's watcher tries a failed re-configuration again): no second
//! device, once ([`NodeBoot::expect_late_answer`]); a real second device
//! is still found out.

use super::*;

/// 0x1000 as the valve answers it, coming late.
fn late_device_type() -> Frame {
    Frame::new(0x590, &[0x43, 0x00, 0x10, 0x00, 0x98, 0x01, 0x00, 0x00]).unwrap()
}

/// Puts the late 0x1000 answer on the bus right after the master's
/// request for 0x1018:01 (before the valve answers it), if `late_frame`.
fn late_after_identity(late_frame: bool) -> Inject {
    Box::new(move |f, _| {
        let d = f.data();
        let request = f.id() == 0x610 && d.len() == 8 && d[..4] == [0x40, 0x18, 0x10, 0x01];
        (late_frame && request).then(late_device_type)
    })
}

/// The boot with `valves` devices on the valve's node id.
fn boot(
    valves: usize,
    late_frame: bool,
    late: Option<ObjectAddress>,
) -> (Option<Result<Booted, BootError>>, Vec<[u8; 2]>) {
    let writes = valve_writes();
    let stations = (0..valves).map(|_| valve_station(VALVE, 1)).collect();
    let mut sim = Sim::new(config(&writes), stations);
    sim.inject = late_after_identity(late_frame);
    if let Some(a) = late {
        sim.master.expect_late_answer(a);
    }
    let r = sim.run(MS * 1000);
    (r, sim.nmt_frames())
}

#[test]
fn a_late_answer_to_an_earlier_attempt_is_no_second_device() {
    let device_type = at(0x1000, 0);
    // Without the allowance, a second answer to 0x1000 is a second device.
    let (r, nmt) = boot(1, true, None);
    let e = boot_error(r);
    assert!(
        matches!(e, BootError::AnsweredTwice { address, .. } if address == device_type),
        "{e:?}"
    );
    assert!(nmt.is_empty());
    // After an attempt whose 0x1000 timed out: that one answer is let go.
    let (r, nmt) = boot(1, true, Some(device_type));
    let booted = r.expect("a result").expect("booted");
    assert_eq!(booted.device_type, valve::DEVICE_TYPE);
    assert_eq!(nmt, vec![[0x01, VALVE]]);
    // With the allowance a real second device is still found out: it
    // uses the allowance up with one of its answers, the next gives it
    // away.
    let (r, nmt) = boot(2, false, Some(device_type));
    let e = boot_error(r);
    assert!(matches!(e, BootError::AnsweredTwice { .. }), "{e:?}");
    assert!(nmt.is_empty());
}
