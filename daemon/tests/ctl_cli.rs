//! `servod ctl` against a `servod run --loopback` (the in-process loopback
//! to the simulated rig): status, a 2 mm step the position follows, bad
//! requests that leave the loop active, and the client's own errors. No
//! timed assertions: conditions are polled with generous bounds.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

use serde_json::Value;

const PATIENCE: Duration = Duration::from_secs(60);

fn servod() -> Command {
    Command::new(assert_cmd::cargo::cargo_bin("servod"))
}

/// A `servod run --loopback` serving `socket`; SIGTERM when dropped.
struct Run {
    child: Child,
    socket: PathBuf,
    _dir: tempfile::TempDir,
}

impl Run {
    fn start() -> Run {
        let (child, socket, dir) = common::loopback_with_socket(&[]);
        Run {
            child,
            socket,
            _dir: dir,
        }
    }

    fn ctl(&self, args: &[&str]) -> Output {
        ctl_on(&self.socket, args)
    }

    fn status(&self) -> Value {
        let out = self.ctl(&["status", "--json"]);
        assert!(out.status.success(), "{out:?}");
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        v["status"].clone()
    }

    fn wait_for(&self, mut condition: impl FnMut(&Value) -> bool) -> Value {
        let start = Instant::now();
        loop {
            let s = self.status();
            if condition(&s) {
                return s;
            }
            assert!(start.elapsed() < PATIENCE, "never: {s}");
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM) };
        let status = self.child.wait().unwrap();
        if !std::thread::panicking() {
            assert!(status.success(), "servod run ended with {status}");
            assert!(!self.socket.exists(), "the socket file stays");
        }
    }
}

fn ctl_on(socket: &Path, args: &[&str]) -> Output {
    servod()
        .arg("ctl")
        .arg("--socket")
        .arg(socket)
        .args(args)
        .output()
        .unwrap()
}

fn text(out: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn status_step_and_bad_requests_over_the_cli() {
    let run = Run::start();
    run.wait_for(|s| s["state"] == "active");
    let out = run.ctl(&["status"]);
    let (stdout, _) = text(&out);
    assert!(out.status.success(), "{out:?}");
    let first = stdout.lines().next().unwrap();
    assert!(first.starts_with("active; cycle "), "{stdout}");
    for row in [
        "position, mm",
        "gain, A/m",
        "wake-up",
        "missing_feedback",
        "interface",
        "loopback",
    ] {
        assert!(stdout.contains(row), "no {row:?} in\n{stdout}");
    }
    // Bad requests: exit 1 with the server's reason; the loop stays active.
    for (spec, needle) in [
        ("step:abc", "'abc' is not a number"),
        ("sine:0.001:900", "Nyquist"),
        ("step:0.5", "position_limit_m"),
    ] {
        let out = run.ctl(&["reference", spec]);
        let (_, stderr) = text(&out);
        assert_eq!(out.status.code(), Some(1), "{spec}: {out:?}");
        assert!(
            stderr.contains("servod refused") && stderr.contains(needle),
            "{spec}: {stderr}"
        );
    }
    for record in [&["record", "start"][..], &["record", "start", "--mcap"]] {
        let out = run.ctl(record);
        assert_eq!(out.status.code(), Some(1));
        assert!(text(&out).1.contains("no state directory"), "{out:?}");
    }
    let out = run.ctl(&["record", "stop", "--mcap"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out).1.contains("--mcap is for `record start`"),
        "{out:?}"
    );
    let s = run.wait_for(|s| s["position_m"].is_number());
    assert_eq!(s["state"], "active", "{s}");
    // A 2 mm step from the measured position; the position follows.
    let before = s["position_m"].as_f64().unwrap();
    let out = run.ctl(&["reference", "step:0.002"]);
    assert!(out.status.success(), "{out:?}");
    assert!(
        text(&out).0.contains("reference step:0.002 from"),
        "{out:?}"
    );
    let target = before + 0.002;
    let s = run.wait_for(|s| {
        s["position_m"]
            .as_f64()
            .is_some_and(|p| (p - target).abs() < 0.0001)
    });
    assert_eq!(s["state"], "active");
    let out = run.ctl(&["hold"]);
    assert!(out.status.success(), "{out:?}");
    let out = run.ctl(&["reset"]);
    assert!(out.status.success(), "{out:?}");
    assert!(text(&out).0.contains("not in fault"), "{out:?}");
}

#[test]
fn the_client_names_what_is_wrong_with_the_socket() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("none.sock");
    let out = ctl_on(&missing, &["status"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out).1.contains("no control socket at"), "{out:?}");
    // A socket file that nobody listens on (a servod that died).
    let stale = dir.path().join("stale.sock");
    drop(std::os::unix::net::UnixListener::bind(&stale).unwrap());
    let out = ctl_on(&stale, &["status"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out).1.contains("connection refused"), "{out:?}");
}
