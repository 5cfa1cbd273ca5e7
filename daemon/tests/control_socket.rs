//! The control socket of a supervised loop on the in-process loopback to
//! the simulated rig, spoken to as a client does (JSON lines read as
//! plain JSON values). No timed assertions: conditions are waited for
//! with generous bounds.

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use serde_json::Value;
use servod::run::rt::{RtSettings, Shared};
use servod::run::{loopback, prepare, Operator, Summary};
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::unix::{OwnedReadHalf, OwnedWriteHalf};
use tokio::net::UnixStream;

/// Long enough for a loaded machine; a condition is normally met at once.
const PATIENCE: Duration = Duration::from_secs(60);

/// One loop at a time in this test binary: six loops with their rig
/// threads on a loaded two-core machine would stall each other past the
/// simulated valve's command timeout.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

struct Daemon {
    _turn: std::sync::MutexGuard<'static, ()>,
    shared: Arc<Shared>,
    socket: PathBuf,
    state_dir: tempfile::TempDir,
    thread: Option<JoinHandle<anyhow::Result<Summary>>>,
}

impl Daemon {
    /// A loop on the loopback, serving its socket in a fresh directory.
    fn start(with_state_dir: bool) -> Daemon {
        // A test that failed poisons the lock; the next one may still run.
        let turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
        let state_dir = tempfile::tempdir().unwrap();
        let socket = state_dir.path().join("control.sock");
        let mut prepared = prepare(None, None, "hold").unwrap();
        let control = &mut prepared.loaded.config.control;
        // About the socket, not timing: a stall of a loaded machine must
        // not fault the loop.
        control.feedback_timeout_cycles = 100_000;
        control.overrun_fault_count = 100_000;
        // Nor a simulated rig thread that a loaded machine starves.
        prepared.loaded.config.can.tx_drop_fault_count = 100_000;
        let c = prepared.loaded.config.clone();
        let (bus, rig) =
            loopback::pair(prepared.loaded.rig.clone(), c.nodes, c.control.period_s()).unwrap();
        let shared = Arc::new(Shared::default());
        prepared.operator = Operator {
            control_socket: Some(socket.clone()),
            state_dir: with_state_dir.then(|| state_dir.path().to_path_buf()),
            bus_name: "loopback".into(),
            metrics_listen: None,
        };
        let settings = RtSettings {
            priority: None,
            cpu: None,
            lock_memory: false,
            receive_deadline_fraction: 0.6,
            max_cycles: None,
        };
        let loop_shared = shared.clone();
        let thread = std::thread::spawn(move || {
            let summary = servod::run::supervise(loop_shared, prepared, bus, settings, None, None);
            drop(rig);
            summary
        });
        let d = Daemon {
            _turn: turn,
            shared,
            socket,
            state_dir,
            thread: Some(thread),
        };
        wait_until(|| d.socket.exists());
        d
    }

    async fn connect(&self) -> Client {
        let (read, write) = UnixStream::connect(&self.socket)
            .await
            .unwrap()
            .into_split();
        Client {
            read: BufReader::new(read),
            write,
        }
    }

    fn cycles(&self) -> u64 {
        self.shared.heartbeat.load(Ordering::Acquire)
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        self.shared.shutdown.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let summary = t.join().unwrap();
            if !std::thread::panicking() {
                summary.unwrap();
                assert!(
                    !self.socket.exists(),
                    "the socket file stays after the stop"
                );
            }
        }
    }
}

fn wait_until(mut condition: impl FnMut() -> bool) {
    let start = std::time::Instant::now();
    while !condition() {
        assert!(
            start.elapsed() < PATIENCE,
            "condition not met in {PATIENCE:?}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

struct Client {
    read: BufReader<OwnedReadHalf>,
    write: OwnedWriteHalf,
}

impl Client {
    async fn send_raw(&mut self, bytes: &[u8]) {
        self.write.write_all(bytes).await.unwrap();
    }

    /// The next line, parsed; `None` at the end of the stream.
    async fn line(&mut self) -> Option<Value> {
        let mut line = String::new();
        let n = tokio::time::timeout(PATIENCE, self.read.read_line(&mut line))
            .await
            .expect("no line within the patience")
            .unwrap();
        (n > 0).then(|| serde_json::from_str(&line).unwrap())
    }

    async fn ask(&mut self, request: &str) -> Value {
        self.send_raw(format!("{request}\n").as_bytes()).await;
        self.line().await.expect("an answer")
    }

    async fn status(&mut self) -> Value {
        let v = self.ask(r#"{"cmd": "status"}"#).await;
        assert_eq!(v["ok"], true, "{v}");
        v["status"].clone()
    }

    /// Polls the status until `condition` holds.
    async fn wait_for(&mut self, mut condition: impl FnMut(&Value) -> bool) -> Value {
        let start = std::time::Instant::now();
        loop {
            let s = self.status().await;
            if condition(&s) {
                return s;
            }
            assert!(start.elapsed() < PATIENCE, "never: last status {s}");
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }
}

fn refused(v: &Value, needle: &str) {
    assert_eq!(v["ok"], false, "{v}");
    let e = v["error"].as_str().unwrap();
    assert!(e.contains(needle), "{e:?} lacks {needle:?}");
}

#[tokio::test]
async fn status_reference_hold_and_bad_requests_on_one_connection() {
    let d = Daemon::start(false);
    let mut c = d.connect().await;
    let s = c
        .wait_for(|s| s["state"] == "active" && s["position_m"].is_number())
        .await;
    for key in [
        "fault",
        "cycle",
        "position_m",
        "reference_m",
        "current_a",
        "schedule",
        "loop_figures",
        "counters",
        "bus",
    ] {
        assert!(!s[key].is_null(), "status lacks {key}: {s}");
    }
    assert_eq!(s["fault"]["code"], 0);
    assert_eq!(s["bus"]["iface"], "loopback");
    // The loopback bus has no kernel interface; the key is there (null),
    // and the per-class counts are an object.
    let bus = s["bus"].as_object().unwrap();
    assert!(
        bus.contains_key("interface") && bus["interface"].is_null(),
        "{s}"
    );
    assert!(bus["error_counts"].is_object(), "{s}");
    assert!(s["schedule"]["gain_a_per_m"].as_f64().unwrap() > 0.0);
    // Bad requests: each refused with a reason, the connection usable.
    refused(&c.ask("status").await, "not a JSON object");
    refused(
        &c.ask(r#"{"cmd": "launch"}"#).await,
        "unknown variant `launch`",
    );
    refused(
        &c.ask(r#"{"cmd": "reference", "spec": "step:abc"}"#).await,
        "'abc' is not a number",
    );
    refused(
        &c.ask(r#"{"cmd": "reference", "spec": "sine:0.001:900"}"#)
            .await,
        "Nyquist",
    );
    refused(
        &c.ask(r#"{"cmd": "reference", "spec": "step:0.2"}"#).await,
        "position_limit_m",
    );
    refused(
        &c.ask(r#"{"cmd": "reference", "spec": "csv:/etc/passwd"}"#)
            .await,
        "opens no file",
    );
    refused(
        &c.ask(r#"{"cmd": "subscribe", "every_cycles": 0}"#).await,
        "every_cycles = 0",
    );
    refused(
        &c.ask(r#"{"cmd": "record", "action": "start"}"#).await,
        "no state directory",
    );
    c.send_raw(b"\xff\xfe\n").await;
    refused(&c.line().await.unwrap(), "not a JSON object");
    let s = c.status().await;
    assert_eq!(s["state"], "active", "bad requests disturbed the loop: {s}");
    // A 2 mm step from where the actuator is: the position follows. (A
    // cycle whose feedback came late has no position: the next one.)
    let s = c.wait_for(|s| s["position_m"].is_number()).await;
    let before = s["position_m"].as_f64().unwrap();
    let v = c.ask(r#"{"cmd": "reference", "spec": "step:0.002"}"#).await;
    assert_eq!(v["ok"], true, "{v}");
    // The reference is 2 mm above where the actuator was when the loop
    // took it (within what it may drift in a stall of a loaded machine
    // between the status and that cycle), and the position follows it.
    let s = c
        .wait_for(|s| {
            let (Some(p), Some(r)) = (s["position_m"].as_f64(), s["reference_m"].as_f64()) else {
                return false;
            };
            s["reference"] == "step:0.002"
                && (r - before - 0.002).abs() < 0.0005
                && (p - r).abs() < 0.0001
        })
        .await;
    let stepped_to = s["reference_m"].as_f64().unwrap();
    // Hold: the reference stays where the actuator was.
    let v = c.ask(r#"{"cmd": "hold"}"#).await;
    assert_eq!(v["ok"], true, "{v}");
    let s = c.wait_for(|s| s["reference"] == "hold").await;
    let held = s["reference_m"].as_f64().unwrap();
    assert!(
        (held - stepped_to).abs() < 0.0002,
        "held at {held}, not near {stepped_to}"
    );
    // A reset with no fault is harmless.
    let v = c.ask(r#"{"cmd": "reset"}"#).await;
    assert_eq!(v["ok"], true, "{v}");
    assert!(
        v["message"].as_str().unwrap().contains("not in fault"),
        "{v}"
    );
    assert_eq!(c.status().await["state"], "active");
}

#[tokio::test]
async fn a_node_fault_is_reset_over_the_socket() {
    let d = Daemon::start(false);
    let mut c = d.connect().await;
    c.wait_for(|s| s["state"] == "active").await;
    // What the NMT master's watcher does on a lost heartbeat.
    d.shared.node_fault.store(0x8130, Ordering::Release);
    let s = c.wait_for(|s| s["state"] == "fault").await;
    assert_eq!(s["fault"]["code"], 0x8130, "{s}");
    let v = c.ask(r#"{"cmd": "reset"}"#).await;
    assert_eq!(v["ok"], true, "{v}");
    assert!(v["message"].as_str().unwrap().contains("0x8130"), "{v}");
    let s = c.wait_for(|s| s["state"] == "active").await;
    assert_eq!(s["fault"]["code"], 0);
}

#[tokio::test]
async fn records_go_into_the_state_directory() {
    let d = Daemon::start(true);
    let mut c = d.connect().await;
    refused(
        &c.ask(r#"{"cmd": "record", "action": "stop"}"#).await,
        "no record",
    );
    let v = c.ask(r#"{"cmd": "record", "action": "start"}"#).await;
    assert_eq!(v["ok"], true, "{v}");
    let path = PathBuf::from(v["record"]["path"].as_str().unwrap());
    assert_eq!(path.parent(), Some(d.state_dir.path()));
    refused(
        &c.ask(r#"{"cmd": "record", "action": "start"}"#).await,
        "already recording",
    );
    let start = d.cycles();
    wait_until(|| d.cycles() > start + 200);
    let v = c.ask(r#"{"cmd": "record", "action": "stop"}"#).await;
    assert_eq!(v["ok"], true, "{v}");
    let rows = v["record"]["rows"].as_u64().unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.starts_with("time_s,cycle,"));
    assert_eq!(text.lines().count() as u64, rows + 1);
    assert!(rows >= 200, "{rows} rows");
    // An MCAP record started mid-run: its metadata, its cycles, and log
    // times on the wall clock of the loop's time 0, as a --record's.
    refused(
        &c.ask(r#"{"cmd": "record", "action": "stop", "format": "mcap"}"#)
            .await,
        "`format` is for `start`",
    );
    let v = c
        .ask(r#"{"cmd": "record", "action": "start", "format": "mcap"}"#)
        .await;
    assert_eq!(v["ok"], true, "{v}");
    let path = PathBuf::from(v["record"]["path"].as_str().unwrap());
    assert_eq!(path.extension().unwrap(), "mcap", "{v}");
    let start = d.cycles();
    wait_until(|| d.cycles() > start + 200);
    let v = c.ask(r#"{"cmd": "record", "action": "stop"}"#).await;
    let stopped_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    let rows = v["record"]["rows"].as_u64().unwrap();
    assert!(rows >= 200, "{v}");
    let bytes = std::fs::read(&path).unwrap();
    let messages: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == "/servod/cycle")
        .collect();
    assert_eq!(messages.len() as u64, rows);
    let first: serde_json::Value = serde_json::from_slice(&messages[0].data).unwrap();
    assert!(first["time_s"].as_f64().unwrap() > 0.1, "{first}");
    let last = messages.last().unwrap().log_time;
    assert!(
        last <= stopped_ns && stopped_ns - last < 2_000_000_000,
        "the last cycle logged {} ms before the stop",
        (stopped_ns as f64 - last as f64) / 1e6
    );
    let summary = mcap::read::Summary::read(&bytes).unwrap().unwrap();
    assert!(summary.schemas.values().any(|s| s.name == "servod.Cycle"));
    let mut metadata: Vec<&str> = summary
        .metadata_indexes
        .iter()
        .map(|m| m.name.as_str())
        .collect();
    metadata.sort_unstable();
    assert_eq!(
        metadata,
        ["servod.config", "servod.reference", "servod.schedule"]
    );
}

#[tokio::test]
async fn a_client_that_never_reads_slows_nobody() {
    let d = Daemon::start(false);
    // It subscribes to every cycle and never reads again.
    let mut silent = d.connect().await;
    silent
        .send_raw(b"{\"cmd\": \"subscribe\", \"every_cycles\": 1}\n")
        .await;
    // Meanwhile others are served, several at once, and the loop runs on
    // far beyond what the silent client's queue and socket buffer hold.
    let mut others = Vec::new();
    for _ in 0..4 {
        others.push(d.connect().await);
    }
    let start = d.cycles();
    for round in 0.. {
        for c in &mut others {
            assert_eq!(c.status().await["bus"]["iface"], "loopback");
        }
        if d.cycles() > start + 5000 && round > 10 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // Its lines were dropped, and counted: a later one says how many.
    let first = silent.line().await.unwrap();
    assert_eq!(first["ok"], true, "{first}");
    let mut dropped = 0;
    while dropped == 0 {
        let v = silent.line().await.unwrap();
        dropped = v["dropped_lines"].as_u64().unwrap();
    }
    assert!(dropped > 0);
    // The supervisor kept draining the loop's records all along.
    let s = others[0].status().await;
    assert_eq!(s["loop_figures"]["records_lost"], 0, "{s}");
}

#[tokio::test]
async fn subscriptions_stream_every_n_cycles() {
    let d = Daemon::start(false);
    let mut c = d.connect().await;
    let v = c.ask(r#"{"cmd": "subscribe", "every_cycles": 50}"#).await;
    assert_eq!(v["ok"], true, "{v}");
    let mut cycles = Vec::new();
    while cycles.len() < 5 {
        let v = c.line().await.unwrap();
        assert_eq!(v["dropped_lines"], 0, "{v}");
        cycles.push(v["status"]["cycle"].as_u64().unwrap());
    }
    for pair in cycles.windows(2) {
        assert_eq!(pair[1] - pair[0], 50, "{cycles:?}");
    }
}

#[tokio::test]
async fn a_line_over_64_kib_closes_only_its_connection() {
    let d = Daemon::start(false);
    let mut long = d.connect().await;
    let mut other = d.connect().await;
    let mut line = vec![b' '; 64 * 1024 + 1];
    line.push(b'\n');
    long.send_raw(&line).await;
    refused(&long.line().await.unwrap(), "longer than 65536 bytes");
    assert!(long.line().await.is_none(), "the connection stays open");
    // Exactly 64 KiB is a request like any other.
    let mut exact = vec![b' '; 64 * 1024 - 16];
    exact.extend_from_slice(br#"{"cmd":"status"}"#);
    assert_eq!(exact.len(), 64 * 1024);
    exact.push(b'\n');
    other.send_raw(&exact).await;
    assert_eq!(other.line().await.unwrap()["ok"], true);
    let before = d.cycles();
    wait_until(|| d.cycles() > before + 10);
}
