//! `servod canopen …` as a user types it, on this host (whose kernel may
//! have no CAN: then the tools must say so). The tools against a real
//! CANopen device are in tests/canopen (python canopen on vcan).

mod common;

use common::{fails_with, servod, stderr_of_failure, words};

#[test]
fn bad_node_ids_and_objects_name_the_value_and_the_range() {
    fails_with(
        &[
            "canopen", "sdo", "read", "--iface", "vcan0", "300", "0x1000",
        ],
        "node id 300 is outside 1..=127",
    );
    fails_with(
        &["canopen", "sdo", "read", "--iface", "vcan0", "0", "0x1000"],
        "node id 0 is outside 1..=127",
    );
    fails_with(
        &[
            "canopen", "sdo", "read", "--iface", "vcan0", "16", "0x10000",
        ],
        "not a 16-bit hexadecimal number",
    );
    fails_with(
        &[
            "canopen",
            "sdo",
            "read",
            "--iface",
            "vcan0",
            "16",
            "0x1018:300",
        ],
        "sub-index `300`",
    );
    fails_with(
        &["canopen", "nmt", "start", "everyone", "--iface", "vcan0"],
        "node id `everyone` is not a number",
    );
}

#[test]
fn a_value_that_does_not_fit_its_type_never_reaches_the_bus() {
    fails_with(
        &[
            "canopen", "sdo", "write", "--iface", "vcan0", "16", "0x1017", "70000", "--type", "u16",
        ],
        "value `70000` does not fit --type u16",
    );
    fails_with(
        &[
            "canopen", "sdo", "write", "--iface", "vcan0", "16", "0x1017", "-1", "--type", "u16",
        ],
        "value `-1` does not fit --type u16",
    );
    fails_with(
        &["canopen", "scan", "--iface", "a-name-longer-than-ifnamsiz"],
        "not an interface name",
    );
}

#[test]
fn without_socketcan_or_the_interface_the_tools_say_which() {
    let stderr = stderr_of_failure(&words("canopen scan --iface vcan0 --listen-ms 10"));
    // This machine's kernel either lacks SocketCAN, or has it without a
    // vcan0 here: each is named, with what to do.
    assert!(
        stderr.contains("this kernel has no SocketCAN")
            || stderr.contains("no CAN interface named vcan0"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn help_explains_each_tool() {
    let out = servod()
        .args(["canopen", "--help"])
        .assert()
        .success()
        .get_output()
        .clone();
    let help = String::from_utf8_lossy(&out.stdout);
    for word in ["scan", "sdo", "nmt", "heartbeat", "CiA 301"] {
        assert!(
            help.contains(word),
            "`servod canopen --help` lacks {word}: {help}"
        );
    }
}
