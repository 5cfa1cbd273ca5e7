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
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn phys(&mut self, s: &SignalLayout) -> f64 {
        match self.next() % 8 {
            0 => s.min(),
            1 => s.max(),
            _ => s.min() + (s.max() - s.min()) * self.unit(),
        }
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    fn counter(&mut self) -> SyncCounter {
        SyncCounter::new(1 + self.below(240) as u8).expect("1..=240")
    }
    fn role(&mut self) -> NodeRole {
        NodeRole::ALL[self.below(3) as usize]
    }
}

/// One message of each kind, with the DBC message name and the expected
/// signal values in DBC (SI) units.
/// A message, its DBC name and its expected (signal, SI value) pairs.
type Sample = (Message, String, Vec<(&'static str, f64)>);

fn sample(r: &mut Rng) -> Vec<Sample> {
    use layout::*;
    let mut v = Vec::new();
    let c = r.counter();
    v.push((
        Message::Sync(SyncObject { counter: c }),
        "sync".into(),
        vec![("sync_counter", f64::from(c.get()))],
    ));
    let (w, i, c) = (
        r.below(16) as u16,
        r.phys(&valve_command::CURRENT_SETPOINT),
        r.counter(),
    );
    v.push((
        Message::ValveCommand(ValveCommand {
            control_word: ControlWord(w),
            current_setpoint_a: i,
            sync_counter: c,
        }),
        "valve_command".into(),
        vec![
            ("control_word", f64::from(w)),
            ("current_setpoint", i),
            ("sync_counter", f64::from(c.get())),
        ],
    ));
    let (w, y, c) = (
        r.below(64) as u16,
        r.phys(&valve_status::SPOOL_POSITION),
        r.counter(),
    );
    v.push((
        Message::ValveStatus(ValveStatus {
            status_word: StatusWord(w),
            spool_position_m: y,
            sync_counter: c,
        }),
        "valve_status".into(),
        vec![
            ("status_word", f64::from(w)),
            ("spool_position", y),
            ("sync_counter", f64::from(c.get())),
        ],
    ));
    let (x, c) = (r.phys(&actuator_position::POSITION), r.counter());
    v.push((
        Message::ActuatorPosition(ActuatorPosition {
            position_m: x,
            sync_counter: c,
        }),
        "actuator_position".into(),
        vec![("position", x), ("sync_counter", f64::from(c.get()))],
    ));
    let (ps, pa, pb) = (
        r.phys(&valve_pressures::SUPPLY_PRESSURE),
        r.phys(&valve_pressures::PRESSURE_A),
        r.phys(&valve_pressures::PRESSURE_B),
    );
    v.push((
        Message::ValvePressures(ValvePressures {
            supply_pressure_pa: ps,
            pressure_a_pa: pa,
            pressure_b_pa: pb,
        }),
        "valve_pressures".into(),
        vec![
            ("supply_pressure", ps),
            ("pressure_a", pa),
            ("pressure_b", pb),
        ],
    ));
    let x = r.phys(&position_setpoint::POSITION);
    v.push((
        Message::PositionSetpoint(PositionSetpoint { position_m: x }),
        "position_setpoint".into(),
        vec![("position", x)],
    ));
    let state = ControllerState::ALL[r.below(5) as usize].0;
    let fault = if r.below(2) == 0 {
        EmcyCode::KNOWN[r.below(11) as usize].0
    } else {
        EmcyCode(r.below(0x1_0000) as u16)
    };
    let (g, m, o) = (
        r.phys(&controller_status::SCHEDULED_GAIN),
        r.phys(&controller_status::DITHER_M_OMEGA),
        r.below(256) as u8,
    );
    v.push((
        Message::ControllerStatus(ControllerStatus {
            state,
            fault_code: fault,
            scheduled_gain_a_per_m: g,
            dither_m_omega: m,
            loop_overruns: o,
        }),
        "controller_status".into(),
        vec![
            ("state", f64::from(state.raw())),
            ("fault_code", f64::from(fault.0)),
            ("scheduled_gain", g),
            ("dither_m_omega", m),
            ("loop_overruns", f64::from(o)),
        ],
    ));
    let (node, state) = (r.role(), NmtState::ALL[r.below(4) as usize].0);
    v.push((
        Message::Heartbeat(Heartbeat { node, state }),
        format!("heartbeat_{}", node.dbc_name()),
        vec![("nmt_state", f64::from(state.raw()))],
    ));
    let node = r.role();
    let code = EmcyCode::KNOWN[r.below(11) as usize].0;
    let reg = ErrorRegister(r.below(256) as u8 & !ErrorRegister::RESERVED_MASK);
    let vendor = [
        r.below(256) as u8,
        r.below(256) as u8,
        r.below(256) as u8,
        r.below(256) as u8,
        r.below(256) as u8,
    ];
    let vendor_raw = u64::from_le_bytes([
        vendor[0], vendor[1], vendor[2], vendor[3], vendor[4], 0, 0, 0,
    ]);
    v.push((
        Message::Emcy(Emcy {
            node,
            error_code: code,
            error_register: reg,
            vendor_data: vendor,
        }),
        format!("emcy_{}", node.dbc_name()),
        vec![
            ("error_code", f64::from(code.0)),
            ("error_register", f64::from(reg.0)),
            ("vendor_data", vendor_raw as f64),
        ],
    ));
    v
}

fn write_frames(path: &Path, rounds: usize) -> usize {
    let codec = Codec::new(NodeIds::DEFAULT);
    let mut rng = Rng(0x5EED_CAFE_F00D_0001);
    let mut json = String::from("[\n");
    let mut n = 0;
    for _ in 0..rounds {
        for (msg, name, signals) in sample(&mut rng) {
            let frame = codec
                .emit(&msg)
                .unwrap_or_else(|e| panic!("emit {msg:?}: {e}"));
            let hex: String = frame.data().iter().map(|b| format!("{b:02x}")).collect();
            if n > 0 {
                json.push_str(",\n");
            }
            let _ = write!(
                json,
                "  {{\"message\": \"{name}\", \"id\": {}, \"data\": \"{hex}\", \"signals\": {{",
                frame.id()
            );
            for (k, (s, v)) in signals.iter().enumerate() {
                assert!(v.is_finite());
                let sep = if k > 0 { ", " } else { "" };
                // `{:?}` prints an f64 that round-trips, in JSON syntax.
                let _ = write!(json, "{sep}\"{s}\": {v:?}");
            }
            json.push_str("}}");
            n += 1;
        }
    }
    json.push_str("\n]\n");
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
