//! The bus-load figures: classic and FD frame bits, the worst cycle, the
//! floored highest rate and the axes per bus of docs/protocol.md.

use super::*;

#[test]
fn frame_bits_formula() {
    assert_eq!(frame_bits(0), 55);
    assert_eq!(frame_bits(1), 65);
    assert_eq!(frame_bits(4), 95);
    assert_eq!(frame_bits(5), 105);
    assert_eq!(frame_bits(6), 115);
    assert_eq!(frame_bits(7), 125);
    assert_eq!(frame_bits(8), 135);
    assert_eq!(frame_bits(200), 135);
}

#[test]
fn one_khz_one_mbit() {
    let b = bus_load(&BusLoadParams::new(1000.0, 1_000_000.0)).expect("valid");
    let bits: [u32; 6] = [65, 125, 125, 105, 115, 135];
    assert_eq!(b.frames().count(), 6);
    for (f, want) in b.frames().zip(bits) {
        assert_eq!(f.bits, want, "{}", f.name);
    }
    assert_eq!(b.bits_per_cycle, 670);
    assert!((b.mean_bits_per_cycle - 548.5).abs() < 1e-9);
    assert!((b.load_fraction - 0.670).abs() < 1e-12);
    assert!((b.mean_load_fraction - 0.5485).abs() < 1e-12);
    // 700 000 / 670 = 1044.78: 1044 Hz fits, 1045 Hz does not.
    assert_eq!(b.max_loop_hz, 1044.0);
    assert!(b.within_limit);
}

/// Linux's `can_frame_bits(is_fd = true, is_eff = false, bitstuffing =
/// true, intermission = true, len)` (include/linux/can/length.h, 2023),
/// written as the kernel does: the stuffed header and data, then the
/// CRC field, the footer and the intermission.
fn linux_can_fd_frame_bits(len: u32) -> u32 {
    let bitstuffing_len = |destuffed: u32| destuffed + (destuffed - 1) / 4;
    let header_sff = 22;
    let crc_field = if len <= 16 { 28 } else { 33 };
    let footer = 9;
    let intermission = 3;
    bitstuffing_len(header_sff + 8 * len) + crc_field + footer + intermission
}

#[test]
fn fd_frame_bits_are_linuxs_and_the_published_figure() {
    // "CAN-FD SFF bitstuffing 712" (64 bytes), and without dynamic
    // stuffing 579.
    let b = fd_frame_bits(64);
    assert_eq!(b.total(), 712);
    assert_eq!(b.total() - (22 + 8 * 64 - 1) / 4, 579);
    for len in [0u8, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64] {
        assert_eq!(
            fd_frame_bits(len).total(),
            linux_can_fd_frame_bits(u32::from(len)),
            "{len}"
        );
    }
    // Lengths between the FD lengths are sent padded.
    assert_eq!(fd_frame_bits(13), fd_frame_bits(16));
    assert_eq!(fd_frame_bits(9), fd_frame_bits(12));
    assert_eq!(fd_frame_bits(200), fd_frame_bits(64));
    // The phases: 17 arbitration bits, 3 stuff bits before BRS and
    // the 12-bit trailer at the nominal rate, whatever the length.
    for len in [0u8, 8, 16, 64] {
        assert_eq!(fd_frame_bits(len).nominal, 32, "{len}");
    }
    assert_eq!(fd_frame_bits(1).data, 45);
    assert_eq!(fd_frame_bits(5).data, 85);
    assert_eq!(fd_frame_bits(8).data, 115);
    assert_eq!(fd_frame_bits(12).data, 155);
    assert_eq!(fd_frame_bits(16).data, 195);
    assert_eq!(fd_frame_bits(20).data, 240);
}

#[test]
fn fd_two_khz_at_one_and_five_mbit_is_within_seventy_percent() {
    let b = bus_load(&BusLoadParams::fd(2000.0, 1_000_000.0, 5_000_000.0)).expect("valid");
    assert!(b.is_fd());
    let names: Vec<&str> = b.frames().map(|f| f.name).collect();
    assert_eq!(
        names,
        [
            "sync",
            "valve_command_fd",
            "valve_feedback_fd",
            "actuator_position",
            "controller_status"
        ]
    );
    let phases: Vec<(u8, u32, u32)> = b
        .frames()
        .map(|f| (f.data_len, f.bits, f.data_bits))
        .collect();
    assert_eq!(
        phases,
        [
            (1, 32, 45),
            (12, 32, 155),
            (16, 32, 195),
            (5, 32, 85),
            (8, 32, 115)
        ]
    );
    assert_eq!(b.bits_per_cycle, 160);
    assert_eq!(b.data_bits_per_cycle, 595);
    // 160 + 595 / 5 = 279 µs of the 500 µs cycle.
    assert!((b.equivalent_bits_per_cycle - 279.0).abs() < 1e-9);
    assert!((b.load_fraction - 0.558).abs() < 1e-12);
    assert!((b.mean_bits_per_cycle - 229.5).abs() < 1e-9);
    assert!(b.within_limit);
    // 700 000 / 279 = 2508.96.
    assert_eq!(b.max_loop_hz, 2508.0);
    // The classic cycle at the same rate is far over.
    let c = bus_load(&BusLoadParams::new(2000.0, 1_000_000.0)).expect("valid");
    assert!(!c.within_limit);
    assert_eq!(c.max_loop_hz, 1044.0);
}

#[test]
fn fd_rate_is_floored_and_the_data_rate_checked() {
    for data in [
        1_000_000.0,
        2_000_000.0,
        5_000_000.0,
        8_000_000.0,
        3_333_333.3,
    ] {
        let p = BusLoadParams::fd(1000.0, 1_000_000.0, data);
        let top = bus_load(&p).expect("valid").max_loop_hz;
        assert_eq!(top, libm::floor(top), "{data}");
        let at = |hz: f64| bus_load(&BusLoadParams { loop_hz: hz, ..p }).expect("valid");
        assert!(at(top).within_limit, "{data}: {top}");
        assert!(!at(top + 1.0).within_limit, "{data}: {top}");
    }
    // FD without a faster data phase still beats classic CAN: one frame
    // fewer per cycle.
    let same = bus_load(&BusLoadParams::fd(1000.0, 1_000_000.0, 1_000_000.0)).expect("valid");
    assert_eq!(same.equivalent_bits_per_cycle, 160.0 + 595.0);
    for data in [f64::NAN, 999_999.0, f64::INFINITY, -1.0] {
        let p = BusLoadParams::fd(1000.0, 1_000_000.0, data);
        assert!(
            matches!(bus_load(&p), Err(BusLoadError::DataBitrate { .. })),
            "{data}"
        );
    }
    let e = bus_load(&BusLoadParams::fd(1000.0, 1_000_000.0, 5e5)).expect_err("slower");
    assert_eq!(
        e.to_string(),
        "data bit rate must be a finite number at least the nominal 1e6 bit/s, got 500000"
    );
}

/// docs/protocol.md's "Axes per bus": the axes that fit within 70 %
/// when every further axis adds its command and answers and the SYNC
/// and one `controller_status` are shared.
#[test]
fn axes_per_bus() {
    let axes = |p: BusLoadParams, loop_hz: f64| -> (f64, f64, f64) {
        let b = bus_load(&BusLoadParams { loop_hz, ..p }).expect("valid");
        let us = |f: &FrameLoad| f.equivalent_bits / p.bitrate_bps * 1e6;
        let shared: f64 = b
            .frames()
            .filter(|f| f.name == "sync" || f.name == "controller_status")
            .map(us)
            .sum();
        let per_axis: f64 = b.frames().map(us).sum::<f64>() - shared;
        let budget_us = p.load_limit / loop_hz * 1e6;
        (
            shared,
            per_axis,
            libm::floor((budget_us - shared) / per_axis).max(0.0),
        )
    };
    let classic = BusLoadParams::new(1000.0, 1_000_000.0);
    let fd = BusLoadParams::fd(1000.0, 1_000_000.0, 5_000_000.0);
    for (p, shared, per_axis, counts) in [
        (classic, 200.0, 470.0, [2.0, 1.0, 0.0]),
        (fd, 96.0, 183.0, [7.0, 3.0, 1.0]),
    ] {
        for (hz, want) in [500.0, 1000.0, 2000.0].into_iter().zip(counts) {
            let (s, a, n) = axes(p, hz);
            assert!((s - shared).abs() < 1e-9, "{s}");
            assert!((a - per_axis).abs() < 1e-9, "{a}");
            assert_eq!(n, want, "{hz} Hz, fd {}", p.data_bitrate_bps.is_some());
        }
    }
}

#[test]
fn one_khz_500k_is_over_budget() {
    let b = bus_load(&BusLoadParams::new(1000.0, 500_000.0)).expect("valid");
    assert!((b.load_fraction - 1.34).abs() < 1e-12);
    assert!(!b.within_limit);
    // 350 000 / 670 = 522.39.
    assert_eq!(b.max_loop_hz, 522.0);
}

#[test]
fn the_highest_rate_is_floored_and_is_the_one_the_check_accepts() {
    for (bitrate, limit) in [
        (1_000_000.0, 0.7),
        (125_000.5, 0.7),
        (500_000.0, 0.7),
        // 670 bits at 670 kbit/s and a full bus: exactly 1000 Hz.
        (670_000.0, 1.0),
        (250_000.0, 0.335),
        (100.0, 0.7),
    ] {
        let p = BusLoadParams {
            load_limit: limit,
            ..BusLoadParams::new(1000.0, bitrate)
        };
        let top = bus_load(&p).expect("valid").max_loop_hz;
        assert_eq!(top, libm::floor(top), "{bitrate}");
        let at = |hz: f64| bus_load(&BusLoadParams { loop_hz: hz, ..p });
        if top >= 1.0 {
            assert!(at(top).expect("valid").within_limit, "{bitrate}: {top}");
        }
        assert!(
            !at(top + 1.0).expect("valid").within_limit,
            "{bitrate}: {top}"
        );
    }
    let p = BusLoadParams::new(1000.0, 125_000.5);
    assert_eq!(bus_load(&p).expect("valid").max_loop_hz, 130.0);
    let p = BusLoadParams {
        load_limit: 1.0,
        ..BusLoadParams::new(1000.0, 670_000.0)
    };
    assert_eq!(bus_load(&p).expect("valid").max_loop_hz, 1000.0);
}

#[test]
fn divider_parameter() {
    let p = BusLoadParams {
        controller_status_every: 0,
        ..BusLoadParams::default()
    };
    let b = bus_load(&p).expect("valid");
    assert_eq!(b.bits_per_cycle, 535);
    assert_eq!(b.mean_bits_per_cycle, 535.0);
    let p = BusLoadParams {
        controller_status_every: 1,
        ..BusLoadParams::default()
    };
    let b = bus_load(&p).expect("valid");
    assert_eq!(b.bits_per_cycle, 670);
    assert_eq!(b.mean_bits_per_cycle, 670.0);
}

#[test]
fn huge_values_in_errors_are_in_scientific_notation() {
    let p = BusLoadParams {
        load_limit: 1e300,
        ..BusLoadParams::default()
    };
    let e = bus_load(&p).expect_err("limit above 1");
    assert_eq!(e.to_string(), "load limit must be in (0, 1], got 1e300");
    let p = BusLoadParams {
        load_limit: 1.5,
        ..BusLoadParams::default()
    };
    let e = bus_load(&p).expect_err("limit above 1");
    assert_eq!(e.to_string(), "load limit must be in (0, 1], got 1.5");
}

#[test]
fn bad_params() {
    let d = BusLoadParams::default();
    let p = BusLoadParams { loop_hz: 0.0, ..d };
    assert_eq!(bus_load(&p), Err(BusLoadError::LoopHz(0.0)));
    let p = BusLoadParams {
        bitrate_bps: f64::INFINITY,
        ..d
    };
    assert!(matches!(bus_load(&p), Err(BusLoadError::Bitrate(_))));
    let p = BusLoadParams {
        load_limit: f64::NAN,
        ..d
    };
    assert!(matches!(bus_load(&p), Err(BusLoadError::LoadLimit(_))));
    let p = BusLoadParams {
        load_limit: 1.5,
        ..d
    };
    assert!(matches!(bus_load(&p), Err(BusLoadError::LoadLimit(_))));
}
