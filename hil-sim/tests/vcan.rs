//! The SocketCAN shell on a real vcan0: runs `tests/vcan-smoke.sh`, which
//! boots a QEMU guest through `tests/vm/run-on-vcan` where the host kernel
//! has no CAN (about 30 s; needs root for the packages it installs).
//! Ignored by default so that `cargo test` stays fast and needs no VM:
//!
//! ```sh
//! cargo test -p hil-sim --test vcan -- --ignored
//! ```

use std::process::Command;

#[test]
#[ignore = "boots a QEMU guest (tests/vm/run-on-vcan); run with --ignored"]
fn shell_on_real_vcan() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/vcan-smoke.sh");
    let status = Command::new("bash").arg(script).status().unwrap();
    assert!(status.success(), "{script} failed: {status}");
}
