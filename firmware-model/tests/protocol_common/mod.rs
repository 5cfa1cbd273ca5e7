//! What the protocol tests share: random node ids.

use firmware_model::protocol::NodeIds;
use proptest::prelude::*;

/// Three distinct node ids from indices into the shrinking set of free ids
/// (no rejection, so a million cases never hit proptest's reject limit).
fn distinct_node_ids((c, v, s): (u8, u8, u8)) -> NodeIds {
    let v = if v >= c { v + 1 } else { v };
    let (lo, hi) = if c < v { (c, v) } else { (v, c) };
    let s = if s >= lo { s + 1 } else { s };
    let s = if s >= hi { s + 1 } else { s };
    NodeIds::new(c, v, s).expect("distinct ids in 1..=127")
}

/// The default ids with weight `default`, any three distinct ids with
/// weight `other`.
pub fn node_ids(default: u32, other: u32) -> impl Strategy<Value = NodeIds> {
    prop_oneof![
        default => Just(NodeIds::DEFAULT),
        other => (1u8..=127, 1u8..=126, 1u8..=125).prop_map(distinct_node_ids),
    ]
}
