//! Running `servod` as a user does, for the CLI tests.

#![allow(dead_code)]

use assert_cmd::Command;
use serde_json::Value;

/// The built `servod` binary.
pub fn servod() -> Command {
    Command::cargo_bin("servod").expect("servod binary is built by cargo test")
}

/// Runs `servod ARGS`, expects success, returns stdout.
pub fn stdout_of(args: &[&str]) -> String {
    let out = servod()
        .args(args)
        .assert()
        .success()
        .get_output()
        .stdout
        .clone();
    String::from_utf8(out).expect("UTF-8 on stdout")
}

/// Runs `servod ARGS`, expects success, parses stdout as JSON.
pub fn json(args: &[&str]) -> Value {
    serde_json::from_str(&stdout_of(args)).expect("valid JSON")
}

/// Runs `servod ARGS`, expects failure with `needle` on stderr and no panic or NaN.
pub fn fails_with(args: &[&str], needle: &str) {
    let out = servod().args(args).assert().failure().get_output().clone();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(needle),
        "stderr of {args:?} lacks {needle:?}: {stderr}"
    );
    assert!(!String::from_utf8_lossy(&out.stdout).contains("NaN"));
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// Runs `servod ARGS`, expects failure without a panic, returns stderr.
pub fn stderr_of_failure(args: &[&str]) -> String {
    let out = servod().args(args).assert().failure().get_output().clone();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

/// Runs `servod ARGS` with its stdout on a socket whose reader has already
/// gone, as `servod ARGS | head -0` would leave it but without the race
/// (the first write fails, whatever its size).
pub fn with_closed_stdout(args: &[&str]) -> std::process::Output {
    let (writer, reader) =
        std::os::unix::net::UnixStream::pair().expect("a socket pair for stdout");
    drop(reader);
    use assert_cmd::cargo::CommandCargoExt;
    std::process::Command::cargo_bin("servod")
        .expect("servod binary is built by cargo test")
        .args(args)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::from(std::os::fd::OwnedFd::from(
            writer,
        )))
        .stderr(std::process::Stdio::piped())
        .output()
        .expect("servod runs")
}

/// A command line as typed, split into its words (`"analyze dither --json"`).
pub fn words(line: &str) -> Vec<&str> {
    line.split_whitespace().collect()
}

/// Writes `dir/servod.toml` for tests about something other than timing:
/// no SCHED_FIFO or mlock, and fault limits no stall of a loaded machine
/// reaches. Returns its path.
pub fn tolerant_config(dir: &std::path::Path) -> std::path::PathBuf {
    let config = dir.join("servod.toml");
    std::fs::write(
        &config,
        "[realtime]\npriority = 0\nlock_memory = false\n\
         [control]\nfeedback_timeout_cycles = 100000\noverrun_fault_count = 100000\n\
         overrun_window_cycles = 100000\n[can]\ntx_drop_fault_count = 100000\n",
    )
    .expect("a servod.toml in the test's directory");
    config
}

/// `servod run --loopback` with [`tolerant_config`], `extra` arguments and
/// a control socket, returned once the socket file exists (within a
/// minute, however loaded the machine): the child, the socket, and the
/// directory that holds both.
pub fn loopback_with_socket(
    extra: &[&str],
) -> (std::process::Child, std::path::PathBuf, tempfile::TempDir) {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let config = tolerant_config(dir.path());
    let socket = dir.path().join("control.sock");
    let child = std::process::Command::new(assert_cmd::cargo::cargo_bin("servod"))
        .args(["run", "--loopback"])
        .args(extra)
        .arg("--config")
        .arg(&config)
        .arg("--control-socket")
        .arg(&socket)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("servod runs");
    let start = std::time::Instant::now();
    while !socket.exists() {
        assert!(
            start.elapsed() < std::time::Duration::from_secs(60),
            "no socket"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    (child, socket, dir)
}
