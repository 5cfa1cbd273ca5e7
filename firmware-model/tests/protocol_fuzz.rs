//! The parser never panics, whatever the id and bytes, and whatever it
//! accepts it re-emits byte for byte.
//!
//! The normal run uses proptest's default case count (256, or
//! `PROPTEST_CASES`). The million-case run is an ignored test:
//!
//! ```text
//! cargo test -p firmware-model --release --test protocol_fuzz -- --ignored
//! ```
//!
//! (it runs `PROPTEST_CASES` cases if that is set, else 1 000 000).

mod protocol_common;

use firmware_model::protocol::layout::{self, CobId};
use firmware_model::protocol::*;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use protocol_common::node_ids;

/// Every id a codec with `nodes` knows.
fn known_ids(nodes: &NodeIds) -> Vec<u16> {
    let mut ids = Vec::new();
    for m in layout::MESSAGES {
        match m.cob_id {
            CobId::Fixed(id) => ids.push(id),
            CobId::Node { node, .. } => ids.push(m.id(nodes, node)),
            CobId::EveryNode { .. } => {
                for n in NodeRole::ALL {
                    ids.push(m.id(nodes, n));
                }
            }
        }
    }
    ids
}

/// (node ids, id, data): ids are mostly ones the codec knows so that the
/// decoders, not only the id lookup, get exercised; data is 0..=12 bytes,
/// mostly of the right length.
fn input() -> impl Strategy<Value = (NodeIds, u16, Vec<u8>)> {
    node_ids(3, 1).prop_flat_map(|nodes| {
        let known = known_ids(&nodes);
        let id = prop_oneof![
            3 => proptest::sample::select(known),
            1 => any::<u16>(),
            1 => 0u16..=0x7FF,
        ];
        (Just(nodes), id).prop_flat_map(|(nodes, id)| {
            let len = Codec::new(nodes)
                .lookup(id)
                .map_or(8, |(m, _)| usize::from(m.len));
            let data = prop_oneof![
                4 => proptest::collection::vec(any::<u8>(), len),
                1 => proptest::collection::vec(any::<u8>(), 0..=12),
            ];
            (Just(nodes), Just(id), data)
        })
    })
}

fn check(nodes: NodeIds, id: u16, data: &[u8]) -> Result<(), TestCaseError> {
    let codec = Codec::new(nodes);
    match codec.parse(id, data) {
        Ok(msg) => {
            let frame = codec
                .emit(&msg)
                .map_err(|e| TestCaseError::fail(format!("re-emit of {msg:?}: {e}")))?;
            prop_assert_eq!(frame.id(), id);
            prop_assert_eq!(frame.data(), data);
        }
        Err(e) => {
            // Each error says something true about the input.
            match e {
                ParseError::UnknownId { id: got } => {
                    prop_assert_eq!(got, id);
                    prop_assert!(codec.lookup(id).is_none());
                }
                ParseError::WrongLength {
                    expected, actual, ..
                } => {
                    prop_assert_eq!(actual, data.len());
                    prop_assert_ne!(usize::from(expected), actual);
                }
                ParseError::OutOfRange { .. } | ParseError::ReservedBits { .. } => {
                    let (m, _) = codec.lookup(id).expect("known id");
                    prop_assert_eq!(usize::from(m.len), data.len());
                }
                ParseError::ExtendedId { .. } | ParseError::RemoteFrame { .. } => {
                    prop_assert!(false, "parse() cannot see extended or remote frames");
                }
            }
        }
    }
    Ok(())
}

proptest! {
    /// Default case count: part of every test run.
    #[test]
    fn parser_never_panics((nodes, id, data) in input()) {
        check(nodes, id, &data)?;
    }
}

/// At least a million cases; see the module doc for the command.
#[test]
#[ignore = "long: run with --release -- --ignored"]
fn parser_never_panics_million() {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000_000);
    let mut runner = TestRunner::new(Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    });
    runner
        .run(&input(), |(nodes, id, data)| check(nodes, id, &data))
        .unwrap_or_else(|e| panic!("{e}"));
    eprintln!("{cases} cases passed");
}

/// Every length 0..=8 at every 11-bit id, zero and all-ones payloads:
/// deterministic, no panic.
#[test]
fn every_id_and_length() {
    let codec = Codec::new(NodeIds::DEFAULT);
    for id in 0..=0x7FFu16 {
        for len in 0..=8 {
            for fill in [0x00u8, 0xFF, 0x55] {
                let data = [fill; 8];
                check(NodeIds::DEFAULT, id, &data[..len]).expect("consistent");
                let _ = codec.parse(id, &data[..len]);
            }
        }
    }
}
