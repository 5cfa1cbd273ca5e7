//! `servod analyze bus-load` and the bus-load row of `servod check-config`,
//! as a user runs them: one floored highest loop rate everywhere, and huge
//! values in scientific notation.

mod common;

use common::{json, servod, stdout_of, words};

/// The number after "at most " in the summary line.
fn at_most_hz(stdout: &str) -> String {
    let tail = stdout
        .split("at most ")
        .nth(1)
        .unwrap_or_else(|| panic!("no 'at most' in {stdout}"));
    tail.split(' ').next().unwrap_or_default().to_string()
}

/// The longest run of digits in `text`.
fn longest_digit_run(text: &str) -> usize {
    text.split(|c: char| !c.is_ascii_digit())
        .map(str::len)
        .max()
        .unwrap_or(0)
}

#[test]
fn the_highest_loop_rate_is_floored() {
    // 0.7 · 1 Mbit/s / 670 bits = 1044.78 Hz: 1045 Hz would be refused.
    let out = stdout_of(&["analyze", "bus-load"]);
    assert_eq!(at_most_hz(&out), "1044", "{out}");
    // 0.7 · 125 000.5 / 670 = 130.6.
    let out = stdout_of(&words("analyze bus-load --bitrate 125000.5"));
    assert_eq!(at_most_hz(&out), "130", "{out}");
    let v = json(&["analyze", "bus-load", "--json"]);
    assert_eq!(v["max_loop_hz"], 1044.0);
}

#[test]
fn the_advertised_rate_is_accepted_and_one_more_is_refused() {
    assert!(highest_rate_row(&check_with("1044.0", "fd = false")).ends_with(" 1044"));
    let refused = check_with("1045.0", "fd = false");
    assert!(!refused.status.success());
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(stderr.contains("at most 1044 Hz fits"), "{stderr}");
}

#[test]
fn huge_values_print_in_scientific_notation() {
    let out = stdout_of(&words("analyze bus-load --loop-hz 1e300"));
    assert!(out.contains("at 1e300 Hz"), "{out}");
    assert!(out.contains("OVER THE LIMIT"), "{out}");
    assert!(longest_digit_run(&out) < 20, "{out}");
    let out = stdout_of(&words("analyze bus-load --bitrate 1e300"));
    assert!(out.contains("1e300 bit/s"), "{out}");
    assert!(longest_digit_run(&out) < 20, "{out}");
    let err = servod()
        .args(["analyze", "bus-load", "--limit", "1e300"])
        .assert()
        .failure()
        .get_output()
        .stderr
        .clone();
    let err = String::from_utf8_lossy(&err);
    assert!(err.contains("got 1e300"), "{err}");
    assert!(longest_digit_run(&err) < 20, "{err}");
}

#[test]
fn fd_at_one_and_five_mbit_allows_two_khz() {
    // 0.7 · 1 Mbit/s / (160 + 595/5 bit times) = 2508.96 Hz.
    let out = stdout_of(&words(
        "analyze bus-load --fd --data-bitrate 5000000 --loop-hz 2000",
    ));
    assert_eq!(at_most_hz(&out), "2508", "{out}");
    assert!(out.contains("valve_feedback_fd"), "{out}");
    assert!(out.contains("279.0 µs = 55.8 % of the bus"), "{out}");
    assert!(!out.contains("OVER THE LIMIT"), "{out}");
    let v = json(&words(
        "analyze bus-load --fd --data-bitrate 5e6 --loop-hz 2000 --json",
    ));
    assert_eq!(v["fd"], true);
    assert_eq!(v["max_loop_hz"], 2508.0);
    assert_eq!(v["bits_per_cycle"], 160);
    assert_eq!(v["data_bits_per_cycle"], 595);
    let feedback = &v["frames"][2];
    assert_eq!(feedback["name"], "valve_feedback_fd");
    assert_eq!(feedback["data_bytes"], 16);
    assert_eq!(feedback["worst_case_bits"], 32);
    assert_eq!(feedback["worst_case_data_bits"], 195);
    // The classic cycle at 2 kHz is over the limit.
    let out = stdout_of(&words("analyze bus-load --loop-hz 2000"));
    assert!(out.contains("OVER THE LIMIT"), "{out}");
}

#[test]
fn fd_options_are_checked() {
    let err = servod()
        .args(["analyze", "bus-load", "--data-bitrate", "2000000"])
        .assert()
        .failure()
        .get_output()
        .stderr
        .clone();
    assert!(String::from_utf8_lossy(&err).contains("--fd"));
    let err = servod()
        .args(["analyze", "bus-load", "--fd", "--data-bitrate", "500000"])
        .assert()
        .failure()
        .get_output()
        .stderr
        .clone();
    let err = String::from_utf8_lossy(&err);
    assert!(
        err.contains(
            "data bit rate must be a finite number at least the nominal 1e6 bit/s, got 500000"
        ),
        "{err}"
    );
}

/// The "highest loop rate under the load limit" row of a successful
/// `check-config`, trimmed.
fn highest_rate_row(out: &std::process::Output) -> String {
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let row = stdout
        .lines()
        .find(|l| l.contains("highest loop rate under the load limit"))
        .unwrap_or_else(|| panic!("no bus-load row in {stdout}"));
    row.trim_end().to_string()
}

/// `servod check-config` of the example with `loop_hz` and the `[can]`
/// lines `can` added after `[can]`, without dither.
fn check_with(loop_hz: &str, can: &str) -> std::process::Output {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("servod.toml");
    let example = include_str!("../../servod.example.toml");
    for line in ["loop_hz = 1000.0", "amplitude_a = ", "fd = false "] {
        assert!(example.contains(line), "the example sets {line}");
    }
    let text = example
        .replace("loop_hz = 1000.0", &format!("loop_hz = {loop_hz}"))
        .replace("amplitude_a = ", "amplitude_a = 0.0 #")
        .replace("fd = false ", &format!("{can}\n#"));
    std::fs::write(&path, text).expect("write config");
    servod()
        .args(["check-config", "--config", path.to_str().expect("UTF-8")])
        .output()
        .expect("servod runs")
}

#[test]
fn check_config_takes_two_khz_with_fd_and_refuses_it_without() {
    let ok = check_with("2000.0", "fd = true\ndata_bitrate_bps = 5000000.0");
    assert!(highest_rate_row(&ok).ends_with(" 2508"));
    let refused = check_with("2000.0", "fd = false");
    assert!(!refused.status.success());
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(stderr.contains("at most 1044 Hz fits"), "{stderr}");
    assert!(stderr.contains("`can.fd = true` allows more"), "{stderr}");
    // Above the FD figure, the FD message.
    let refused = check_with("2509.0", "fd = true\ndata_bitrate_bps = 5e6");
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(stderr.contains("at most 2508 Hz fits"), "{stderr}");
    assert!(
        stderr.contains("CAN FD at 1000000 bit/s arbitration"),
        "{stderr}"
    );
}

#[test]
fn fd_keys_are_checked_and_named() {
    for (can, needle) in [
        ("fd = true", "`can.fd = true` needs `can.data_bitrate_bps`"),
        (
            "fd = false\ndata_bitrate_bps = 5e6",
            "`can.data_bitrate_bps` = 5e6 is set but `can.fd` is false",
        ),
        (
            "fd = true\ndata_bitrate_bps = 5e5",
            "`can.data_bitrate_bps` = 500000 is out of range",
        ),
        (
            "fd = true\ndata_bitrate_bps = 9e6",
            "`can.data_bitrate_bps` = 9e6 is out of range",
        ),
    ] {
        let out = check_with("1000.0", can);
        assert!(!out.status.success(), "{can}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(needle), "{can}: {stderr}");
    }
}
