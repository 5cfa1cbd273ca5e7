//! The SocketCAN shell: what it says where there is no CAN, and (ignored
//! by default) on a real vcan0: runs `tests/vcan-smoke.sh`, which
//! boots a QEMU guest through `tests/vm/run-on-vcan` where the host kernel
//! has no CAN (about 30 s; needs root for the packages it installs).
//! Ignored by default so that `cargo test` stays fast and needs no VM:
//!
//! ```sh
//! cargo test -p hil-sim --test vcan -- --ignored
//! ```

use std::process::Command;

use assert_cmd::cargo::CommandCargoExt;

#[test]
#[ignore = "boots a QEMU guest (tests/vm/run-on-vcan); run with --ignored"]
fn shell_on_real_vcan() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/vcan-smoke.sh");
    let status = Command::new("bash").arg(script).status().unwrap();
    assert!(status.success(), "{script} failed: {status}");
}

/// Where the kernel has no SocketCAN (this build machine) hil-sim says so
/// and what to do, once; on a kernel with CAN a missing interface is named
/// with the commands that make it. Exit 1 either way, no panic.
#[test]
fn no_socketcan_or_no_interface_says_what_to_do() {
    let out = Command::cargo_bin("hil-sim")
        .unwrap()
        .args(["--iface", "nosuchcan7", "--duration-s", "1"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    // Checked after the run: socket(AF_CAN) loads the can module if the
    // kernel has it, which creates /proc/net/can.
    if std::path::Path::new("/proc/net/can").exists() {
        assert!(
            stderr.contains(
                "no interface nosuchcan7: ip link add dev nosuchcan7 type vcan \
                 && ip link set up nosuchcan7"
            ),
            "{stderr}"
        );
    } else {
        let advice = "this kernel has no SocketCAN: modprobe can vcan, or use tests/vm/run-on-vcan";
        assert_eq!(stderr.matches(advice).count(), 1, "{stderr}");
        assert_eq!(
            stderr.matches("SocketCAN").count(),
            1,
            "said once: {stderr}"
        );
        assert!(!stderr.contains("no interface"), "{stderr}");
    }
}
