//! `servod top` in a real terminal: tmux (an 80x24 pane, send-keys,
//! capture-pane) against a `servod run --loopback` following a sine. The
//! pane must show the state and a position trace that moves, `h` must
//! reach servod (its answer on the bottom line) and `q` must end it.
//!
//! This test FAILS, rather than skips, when tmux is missing: install it
//! with `tools/ensure-deps apt tmux`. No timed assertions: conditions are
//! polled with generous bounds.

mod common;

use std::path::PathBuf;
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

const PATIENCE: Duration = Duration::from_secs(60);

fn servod_bin() -> PathBuf {
    assert_cmd::cargo::cargo_bin("servod")
}

/// A `servod run --loopback` with its socket; SIGTERM when dropped.
struct Run {
    child: Child,
    socket: PathBuf,
    _dir: tempfile::TempDir,
}

impl Run {
    fn start() -> Run {
        let (child, socket, dir) = common::loopback_with_socket(&["--reference", "sine:0.002:1"]);
        Run {
            child,
            socket,
            _dir: dir,
        }
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM) };
        let _ = self.child.wait();
    }
}

/// A tmux server of this test's own (-L), killed when dropped.
struct Tmux {
    name: String,
}

impl Tmux {
    fn cmd(&self, args: &[&str]) -> Output {
        Command::new("tmux")
            .arg("-L")
            .arg(&self.name)
            .args(args)
            .output()
            .unwrap_or_else(|e| {
                panic!("cannot run tmux: {e}; install it with `tools/ensure-deps apt tmux`")
            })
    }

    fn capture(&self) -> String {
        let out = self.cmd(&["capture-pane", "-p", "-t", "top"]);
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    fn wait_for(&self, what: &str, mut cond: impl FnMut(&str) -> bool) -> String {
        let start = Instant::now();
        loop {
            let screen = self.capture();
            if cond(&screen) {
                return screen;
            }
            assert!(
                start.elapsed() < PATIENCE,
                "never {what}; the pane:\n{screen}"
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn alive(&self) -> bool {
        self.cmd(&["has-session", "-t", "top"]).status.success()
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.cmd(&["kill-server"]);
    }
}

/// The cycle in the header line (`ACTIVE cycle N pos …`).
fn header_cycle(screen: &str) -> Option<u64> {
    let first = screen.lines().next()?;
    let rest = first.split("cycle ").nth(1)?;
    rest.split_whitespace().next()?.parse().ok()
}

#[test]
fn top_shows_the_state_and_a_moving_trace_and_obeys_its_keys() {
    let run = Run::start();
    let tmux = Tmux {
        name: format!("servod-top-test-{}", std::process::id()),
    };
    let command = format!(
        "{} top --socket {}",
        servod_bin().display(),
        run.socket.display()
    );
    let out = tmux.cmd(&[
        "new-session",
        "-d",
        "-s",
        "top",
        "-x",
        "80",
        "-y",
        "24",
        &command,
    ]);
    assert!(out.status.success(), "tmux new-session: {out:?}");
    let first = tmux.wait_for("active", |s| s.starts_with("ACTIVE cycle "));
    let lines: Vec<&str> = first.lines().collect();
    assert!(lines.len() <= 24, "{} lines:\n{first}", lines.len());
    for l in &lines {
        assert!(l.chars().count() <= 80, "wider than 80: {l:?}");
    }
    for needle in [
        "position / reference, mm",
        "current, mA",
        "wake-up us",
        "K_v",
        "q quit",
    ] {
        assert!(first.contains(needle), "no {needle:?} in\n{first}");
    }
    // The trace moves: the chart's rows change while the cycle advances.
    let chart = |s: &str| s.lines().skip(1).take(9).collect::<Vec<_>>().join("\n");
    let c0 = header_cycle(&first).unwrap();
    let later = tmux.wait_for("a moving trace", |s| {
        header_cycle(s).is_some_and(|c| c > c0 + 500) && chart(s) != chart(&first)
    });
    assert!(
        later
            .chars()
            .any(|c| ('\u{2801}'..='\u{28FF}').contains(&c)),
        "no braille trace:\n{later}"
    );
    // h reaches servod: its answer on the bottom line.
    tmux.cmd(&["send-keys", "-t", "top", "h"]);
    tmux.wait_for("the answer to hold", |s| s.contains("reference hold"));
    // r too (no fault to reset: servod says so).
    tmux.cmd(&["send-keys", "-t", "top", "r"]);
    tmux.wait_for("the answer to reset", |s| s.contains("not in fault"));
    // q ends it.
    tmux.cmd(&["send-keys", "-t", "top", "q"]);
    let start = Instant::now();
    while tmux.alive() {
        assert!(
            start.elapsed() < PATIENCE,
            "q did not end servod top:\n{}",
            tmux.capture()
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}
