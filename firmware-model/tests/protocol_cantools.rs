//! An outside check of the codec: frames emitted by Rust are decoded by
//! cantools (Python) with `protocol/servo.dbc`, and the SI values compared
//! (`protocol/check_cantools.py`).
//!
//! This test FAILS, rather than skips, when python3 or cantools is missing:
//! install it with `python3 -m pip install cantools`. Set `PYTHON` to use
//! another interpreter than `python3`.

use firmware_model::protocol::layout::{self, SignalLayout};
use firmware_model::protocol::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

const INSTALL: &str = "install cantools with `python3 -m pip install cantools`";

fn python() -> String {
    std::env::var("PYTHON").unwrap_or_else(|_| "python3".to_string())
}

fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn run(cmd: &mut Command) -> std::process::Output {
    cmd.output().unwrap_or_else(|e| {
        panic!("cannot run {cmd:?}: {e}; python3 and cantools are required ({INSTALL})")
    })
}

fn require_cantools() {
    let out =
        run(Command::new(python()).args(["-c", "import cantools; print(cantools.__version__)"]));
    assert!(
        out.status.success(),
        "cantools is missing for {}: {INSTALL}\n{}",
        python(),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// xorshift64*: a fixed, dependency-free sequence of test values.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// A raw count of `s` in its range: an end, a small count (where the
    /// control-word bits and enumerated states are) or anything.
    fn raw(&mut self, s: &SignalLayout) -> i64 {
        let (lo, hi) = (s.raw_min, s.raw_max);
        match self.next() % 4 {
            0 => lo,
            1 => hi,
            2 => ((self.next() % 64) as i64).clamp(lo, hi),
            _ => lo + (self.next() % ((hi - lo) as u64 + 1)) as i64,
        }
    }
}

/// A frame emitted by the codec, its DBC message name and the SI value of
/// each signal that the raw counts put in the payload say.
type Sample = (Frame, String, bool, Vec<(&'static str, f64)>);

/// For every message (`visit_messages`): payloads of random in-range raw
/// counts that the codec accepts, decoded into the typed message and emitted
/// again by the codec; cantools must find `physical(raw)` in each signal.
struct Samples {
    rng: Rng,
    rounds: usize,
    out: Vec<Sample>,
}

impl MessageVisitor for Samples {
    fn visit<M: MessageRepr>(&mut self) {
        let layout = M::LAYOUT;
        let codec = Codec::new(NodeIds::DEFAULT);
        let mut accepted = 0;
        for _ in 0..self.rounds {
            let raws: Vec<i64> = layout.signals.iter().map(|s| self.rng.raw(s)).collect();
            let mut data = [0u8; MAX_DATA_LEN];
            for (s, r) in layout.signals.iter().zip(&raws) {
                s.insert_raw(*r, &mut data);
            }
            let node = layout
                .addressed_node()
                .unwrap_or_else(|| NodeRole::ALL[(self.rng.next() % 3) as usize]);
            let Ok(m) = M::decode(node, &data) else {
                continue;
            };
            accepted += 1;
            let frame = codec
                .emit_repr(&m)
                .unwrap_or_else(|e| panic!("emit {m:?}: {e:?}"));
            let name = match layout.cob_id {
                layout::CobId::EveryNode { .. } => format!("{}_{}", layout.name, node.dbc_name()),
                _ => layout.name.to_string(),
            };
            let signals = layout
                .signals
                .iter()
                .zip(&raws)
                .map(|(s, r)| (s.name, s.physical(*r)))
                .collect();
            assert_eq!(frame.len(), layout.len, "{}", layout.name);
            let fd = layout.format == FrameFormat::Fd;
            self.out.push((frame, name, fd, signals));
        }
        assert!(
            accepted >= self.rounds / 10,
            "{}: only {accepted} of {} payloads decoded",
            layout.name,
            self.rounds
        );
    }
}

fn write_frames(path: &Path, rounds: usize) -> usize {
    let mut samples = Samples {
        rng: Rng(0x5EED_CAFE_F00D_0001),
        rounds,
        out: Vec::new(),
    };
    visit_messages(&mut samples);
    let mut json = String::from("[\n");
    let mut n = 0;
    let mut fd_frames = 0;
    for (frame, name, fd, signals) in samples.out {
        let hex: String = frame.data().iter().map(|b| format!("{b:02x}")).collect();
        if n > 0 {
            json.push_str(",\n");
        }
        let _ = write!(
            json,
            "  {{\"message\": \"{name}\", \"id\": {}, \"fd\": {fd}, \"data\": \"{hex}\", \"signals\": {{",
            frame.id()
        );
        fd_frames += usize::from(fd);
        for (k, (s, v)) in signals.iter().enumerate() {
            assert!(v.is_finite());
            let sep = if k > 0 { ", " } else { "" };
            // `{:?}` prints an f64 that round-trips, in JSON syntax.
            let _ = write!(json, "{sep}\"{s}\": {v:?}");
        }
        json.push_str("}}");
        n += 1;
    }
    json.push_str("\n]\n");
    assert!(fd_frames > 0, "no FD frame among the samples");
    std::fs::write(path, json).expect("write frames json");
    n
}

#[test]
fn cantools_dump_loads_the_dbc() {
    require_cantools();
    let dbc = manifest_dir().join("protocol/servo.dbc");
    let out = run(Command::new(python())
        .arg("-m")
        .arg("cantools")
        .arg("dump")
        .arg(&dbc));
    assert!(
        out.status.success(),
        "python3 -m cantools dump failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    for m in [
        "sync",
        "valve_command",
        "valve_status",
        "actuator_position",
        "valve_pressures",
        "valve_command_fd",
        "valve_feedback_fd",
    ] {
        assert!(
            text.contains(&format!("Name:           {m}")),
            "dump lacks {m}"
        );
    }
}

#[test]
fn cantools_decodes_rust_frames_to_the_same_si_values() {
    require_cantools();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let frames = dir.join("protocol_cantools_frames.json");
    let n = write_frames(&frames, 300);
    let script = manifest_dir().join("protocol/check_cantools.py");
    let dbc = manifest_dir().join("protocol/servo.dbc");
    let out = run(Command::new(python()).arg(&script).arg(&dbc).arg(&frames));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "check_cantools.py failed (exit {:?}); if cantools is missing, {INSTALL}\n{stdout}\n{stderr}",
        out.status.code()
    );
    assert!(stdout.contains(&format!("{n} frames agree")), "{stdout}");
    eprintln!("{stdout}");
}
