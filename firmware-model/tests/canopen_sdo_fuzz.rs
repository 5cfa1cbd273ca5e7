//! The SDO server fuzzed with arbitrary frames (no panic; the dictionary
//! changes only by a completed download the server confirmed, and never
//! leaves its limits), and client ↔ server round trips of every writable
//! object of the valve.

mod common_sdo;

use common_sdo::{abort_of, at, Od, Pair};
use firmware_model::canopen::devices::valve;
use firmware_model::canopen::od::{ObjectAddress, Value};
use firmware_model::canopen::sdo::DownloadMode;
use firmware_model::canopen::{Duration, Frame};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRunner};

/// Writable numeric objects of the valve and a value in their limits.
fn writable() -> impl Strategy<Value = (ObjectAddress, Vec<u8>)> {
    let candidates: Vec<_> = valve::OBJECTS
        .iter()
        .flat_map(|o| o.subs.iter().map(move |s| (o.index, s)))
        .filter(|(i, s)| s.access.writable() && !(0x1600..=0x1BFF).contains(i) && *i != 0x6300)
        .map(|(i, s)| (at(i, s.sub), *s))
        .collect();
    proptest::sample::select(candidates).prop_flat_map(|(address, s)| {
        let lo = s.low.and_then(|v| v.as_i64()).unwrap_or(match s.default {
            Value::I8(_) => i64::from(i8::MIN),
            Value::I16(_) => i64::from(i16::MIN),
            Value::I32(_) => i64::from(i32::MIN),
            _ => 0,
        });
        let hi = s.high.and_then(|v| v.as_i64()).unwrap_or(match s.default {
            Value::U8(_) => 0xFF,
            Value::U16(_) => 0xFFFF,
            Value::U32(_) => 0xFFFF_FFFF,
            Value::I8(_) => i64::from(i8::MAX),
            Value::I16(_) => i64::from(i16::MAX),
            _ => i64::from(i32::MAX),
        });
        let size = s.data_type().size().unwrap();
        (lo..=hi).prop_map(move |v| (address, v.to_le_bytes()[..size].to_vec()))
    })
}

/// Requests biased towards the valve's SDO id and real command specifiers.
fn request() -> impl Strategy<Value = Frame> {
    let id = prop_oneof![8 => Just(0x610u16), 1 => 0u16..0x800];
    let byte0 = prop_oneof![
        any::<u8>(),
        (0u8..8, 0u8..32).prop_map(|(cs, low)| (cs << 5) | low)
    ];
    let index = prop_oneof![
        proptest::sample::select(valve::OBJECTS.iter().map(|o| o.index).collect::<Vec<_>>()),
        any::<u16>()
    ];
    let len = prop_oneof![8 => Just(8usize), 1 => 0usize..8];
    let arbitrary = (id, byte0, index, 0u8..10, any::<[u8; 4]>(), len).prop_map(
        |(id, b0, index, sub, tail, len)| {
            let [lo, hi] = index.to_le_bytes();
            let d = [b0, lo, hi, sub, tail[0], tail[1], tail[2], tail[3]];
            Frame::new(id, &d[..len]).unwrap()
        },
    );
    // Well-formed expedited downloads of in-range values, so that accepted
    // writes happen between the arbitrary frames.
    let valid = writable().prop_map(|(address, data)| {
        let [lo, hi] = address.index.to_le_bytes();
        let mut d = [
            0x23 | (((4 - data.len()) as u8) << 2),
            lo,
            hi,
            address.sub,
            0,
            0,
            0,
            0,
        ];
        d[4..4 + data.len()].copy_from_slice(&data);
        Frame::new(0x610, &d).unwrap()
    });
    prop_oneof![4 => arbitrary, 1 => valid]
}

fn within_limits(od: &Od) -> bool {
    od.objects().iter().all(|o| {
        o.subs.iter().all(|s| {
            let v = od.get(at(o.index, s.sub)).unwrap().as_i64();
            let lo = s.low.and_then(|l| l.as_i64());
            let hi = s.high.and_then(|h| h.as_i64());
            match v {
                Some(v) => lo.map_or(true, |l| v >= l) && hi.map_or(true, |h| v <= h),
                None => true,
            }
        })
    })
}

proptest! {
    /// What the client downloads (either way) it uploads back unchanged.
    #[test]
    fn download_then_upload_round_trips((address, data) in writable(), segmented: bool) {
        let mut p = Pair::new();
        let mode = if segmented { DownloadMode::Segmented } else { DownloadMode::Auto };
        p.download(address, &data, mode).unwrap();
        prop_assert_eq!(p.upload(address).unwrap(), data);
    }
}

/// One fuzz case: arbitrary frames into the server. No panic; the
/// dictionary changes only by a completed download the server confirmed,
/// never on an abort, and stays within its limits. Returns how many frames
/// changed it.
fn fuzz_case(frames: &[Frame]) -> Result<usize, TestCaseError> {
    let mut p = Pair::new();
    let mut changed = 0;
    for f in frames {
        let before = p.od.clone();
        p.now += Duration::from_millis(7);
        let answer = p.server.on_frame(p.now, f, &mut p.od, &mut p.hooks);
        if let Some(a) = answer {
            prop_assert_eq!(a.id(), 0x590);
            prop_assert_eq!(a.len(), 8);
        }
        if p.od != before {
            changed += 1;
            let d = f.data();
            let completes =
                (d[0] >> 5 == 1 && d[0] & 0x02 != 0) || (d[0] >> 5 == 0 && d[0] & 0x01 != 0);
            prop_assert!(completes, "changed by {:02x?}", d);
            prop_assert!(answer.is_some_and(|a| abort_of(&a).is_none()));
        }
        if answer.is_some_and(|a| abort_of(&a).is_some()) {
            prop_assert_eq!(&p.od, &before);
        }
        prop_assert!(within_limits(&p.od));
        let _ = p.server.poll(p.now);
    }
    Ok(changed)
}

/// Runs `cases` fuzz cases; the number of frames that changed the
/// dictionary.
fn fuzz(cases: u32) -> usize {
    let mut runner = TestRunner::new(Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    });
    let changed = std::cell::Cell::new(0);
    runner
        .run(&proptest::collection::vec(request(), 1..40), |frames| {
            changed.set(changed.get() + fuzz_case(&frames)?);
            Ok(())
        })
        .unwrap();
    changed.get()
}

/// The normal run; it also proves the generator reaches accepted writes,
/// so that the "changed only by" property is not vacuous.
#[test]
fn server_fuzz() {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|c| c.parse().ok())
        .unwrap_or(256);
    let changed = fuzz(cases);
    assert!(
        changed > 0,
        "no fuzz frame ever wrote the dictionary in {cases} cases"
    );
}

/// A million cases: `cargo test -p firmware-model --release --test
/// canopen_sdo_fuzz -- --ignored` (`PROPTEST_CASES` overrides the count).
#[test]
#[ignore]
fn server_fuzz_long() {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|c| c.parse().ok())
        .unwrap_or(1_000_000);
    let changed = fuzz(cases);
    println!("{cases} cases, {changed} frames changed the dictionary");
}
