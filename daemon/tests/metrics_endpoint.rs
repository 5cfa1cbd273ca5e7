//! `servod run --loopback --metrics-listen` scraped as Prometheus does: the
//! series the issue names, with their labels, and Prometheus's own
//! `promtool check metrics` on what `/metrics` serves.
//!
//! This test FAILS, rather than skips, when promtool is missing: install
//! it with `tools/ensure-deps apt prometheus` (Debian's `prometheus`).
//! No timed assertions: conditions are polled with generous bounds.

mod common;

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const PATIENCE: Duration = Duration::from_secs(60);
/// What Prometheus asks.
const SCRAPE: &str = "GET /metrics HTTP/1.1\r\nHost: servod\r\n\r\n";

/// A `servod run --loopback` serving metrics; SIGTERM when dropped.
struct Run {
    child: Child,
    addr: SocketAddr,
    _dir: tempfile::TempDir,
}

impl Run {
    fn start() -> Run {
        let dir = tempfile::tempdir().unwrap();
        let config = common::tolerant_config(dir.path());
        // A free port: bound, read, released (servod binds it again).
        let addr = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap();
        let child = Command::new(assert_cmd::cargo::cargo_bin("servod"))
            .args(["run", "--loopback", "--config"])
            .arg(&config)
            .arg("--metrics-listen")
            .arg(addr.to_string())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let run = Run {
            child,
            addr,
            _dir: dir,
        };
        // Ready when a whole scrape is answered: a bare connect can succeed
        // before servod serves (a TCP self-connect to a port nobody
        // listens on yet, or a backlog that servod's exit resets).
        let start = Instant::now();
        while !matches!(run.try_get(SCRAPE), Ok((200, _, _))) {
            assert!(start.elapsed() < PATIENCE, "nothing serves on {addr}");
            std::thread::sleep(Duration::from_millis(10));
        }
        run
    }

    /// One request; the status code and the body.
    fn get(&self, request: &str) -> (u16, String, String) {
        self.try_get(request).unwrap()
    }

    fn try_get(&self, request: &str) -> std::io::Result<(u16, String, String)> {
        let mut s = TcpStream::connect(self.addr)?;
        s.set_read_timeout(Some(PATIENCE))?;
        s.write_all(request.as_bytes())?;
        let mut out = String::new();
        s.read_to_string(&mut out)?;
        let (head, body) = out.split_once("\r\n\r\n").expect("a response head");
        let code = head.split_whitespace().nth(1).unwrap().parse().unwrap();
        Ok((code, head.to_string(), body.to_string()))
    }

    fn scrape(&self) -> String {
        let (code, head, body) = self.get(SCRAPE);
        assert_eq!(code, 200, "{head}");
        assert!(
            head.contains("Content-Type: text/plain; version=0.0.4"),
            "{head}"
        );
        assert!(
            head.contains(&format!("Content-Length: {}", body.len())),
            "{head}"
        );
        body
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM) };
        let status = self.child.wait().unwrap();
        if !std::thread::panicking() {
            assert!(status.success(), "servod run ended with {status}");
        }
    }
}

/// The value of the sample whose name and labels start `series`.
fn sample(text: &str, series: &str) -> Option<f64> {
    text.lines()
        .find(|l| l.starts_with(series))
        .and_then(|l| l.rsplit(' ').next())
        .map(|v| v.parse().unwrap())
}

fn promtool_check(text: &str) {
    let mut child = Command::new("promtool")
        .args(["check", "metrics"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| {
            panic!("cannot run promtool: {e}; install it with `tools/ensure-deps apt prometheus`")
        });
    child
        .stdin
        .take()
        .unwrap()
        .write_all(text.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.status.success() && said.trim().is_empty(),
        "promtool check metrics: {}\n{said}",
        out.status
    );
}

#[test]
fn metrics_carry_the_loop_and_pass_promtool() {
    let run = Run::start();
    let start = Instant::now();
    let text = loop {
        let text = run.scrape();
        // 3: active (controller_status.state).
        if sample(&text, "servod_state{").is_some_and(|s| s == 3.0)
            && sample(&text, "servod_cycles_total{").is_some_and(|c| c > 100.0)
            && sample(&text, "servod_wakeup_latency_seconds_count{").is_some_and(|c| c > 100.0)
        {
            break text;
        }
        assert!(start.elapsed() < PATIENCE, "never active:\n{text}");
        std::thread::sleep(Duration::from_millis(50));
    };
    promtool_check(&text);
    for family in [
        "# TYPE servod_state gauge",
        "# TYPE servod_fault_code gauge",
        "# TYPE servod_cycles_total counter",
        "# TYPE servod_overruns_total counter",
        "# TYPE servod_missing_feedback_total counter",
        "# TYPE servod_stale_total counter",
        "# TYPE servod_tx_dropped_total counter",
        "# TYPE servod_records_lost_total counter",
        "# TYPE servod_wakeup_latency_seconds histogram",
        "# TYPE servod_receive_latency_seconds histogram",
        "# TYPE servod_compute_seconds histogram",
        "# TYPE servod_tracking_error_meters gauge",
        "# TYPE servod_schedule_gain_amperes_per_meter gauge",
        "# TYPE servod_schedule_kv_per_second gauge",
        "# TYPE servod_bus_error_events_total counter",
        "# TYPE servod_bus_state gauge",
    ] {
        assert!(text.contains(family), "no {family:?} in\n{text}");
    }
    // Every sample is labelled with the interface; nodes by id and role.
    for line in text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
    {
        assert!(line.contains("iface=\"loopback\""), "{line}");
    }
    assert_eq!(
        sample(
            &text,
            "servod_node_info{iface=\"loopback\",node=\"16\",role=\"valve\"}"
        ),
        Some(1.0)
    );
    assert_eq!(
        sample(
            &text,
            "servod_node_info{iface=\"loopback\",node=\"32\",role=\"sensor\"}"
        ),
        Some(1.0)
    );
    assert_eq!(
        sample(
            &text,
            "servod_bus_state{iface=\"loopback\",state=\"error_active\"}"
        ),
        Some(1.0)
    );
    assert!(text.contains("servod_bus_error_events_total{iface=\"loopback\",class=\"bus_off\"} 0"));
    // Histograms: cumulative buckets up to +Inf, which equals the count.
    let inf = sample(
        &text,
        "servod_wakeup_latency_seconds_bucket{iface=\"loopback\",le=\"+Inf\"}",
    )
    .unwrap();
    let count = sample(&text, "servod_wakeup_latency_seconds_count{").unwrap();
    assert_eq!(inf, count);
    assert!(count > 100.0, "{count}");
    assert!(sample(&text, "servod_schedule_gain_amperes_per_meter{").unwrap() > 0.0);
    // Counters only grow between scrapes.
    let cycles = sample(&text, "servod_cycles_total{").unwrap();
    let start = Instant::now();
    loop {
        let later = run.scrape();
        let now = sample(&later, "servod_cycles_total{").unwrap();
        assert!(now >= cycles);
        if now > cycles {
            break;
        }
        assert!(start.elapsed() < PATIENCE, "cycles_total never moved");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn other_paths_and_methods_are_refused() {
    let run = Run::start();
    let (code, _, body) = run.get("GET / HTTP/1.1\r\n\r\n");
    assert_eq!(code, 404);
    assert!(body.contains("/metrics"), "{body}");
    let (code, head, _) = run.get("POST /metrics HTTP/1.1\r\nContent-Length: 0\r\n\r\n");
    assert_eq!(code, 405);
    assert!(head.contains("Allow: GET, HEAD"), "{head}");
    let (code, _, body) = run.get("HEAD /metrics HTTP/1.1\r\n\r\n");
    assert_eq!(code, 200);
    assert!(body.is_empty(), "HEAD has no body: {body}");
    // A client that connects and says nothing holds one slot until its
    // timeout, not the endpoint.
    let _silent = TcpStream::connect(run.addr).unwrap();
    run.scrape();
}

/// Every PromQL expression of the Grafana dashboard (`udev/servod.grafana.json`).
fn dashboard_exprs() -> Vec<String> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../udev/servod.grafana.json");
    let dash: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let mut exprs = Vec::new();
    for panel in dash["panels"].as_array().unwrap() {
        for target in panel["targets"].as_array().unwrap() {
            exprs.push(target["expr"].as_str().unwrap().to_string());
        }
    }
    exprs.push(
        dash["templating"]["list"][0]["definition"]
            .as_str()
            .unwrap()
            .replace("label_values(", "group by (iface) (")
            .replace(", iface)", ")"),
    );
    exprs
}

#[test]
fn the_dashboard_asks_for_what_servod_serves_in_valid_promql() {
    let exprs = dashboard_exprs();
    assert!(exprs.len() > 20, "{exprs:?}");
    // PromQL checked by Prometheus's own parser: each expression as a
    // recording rule (YAML takes JSON strings as they are).
    let dir = tempfile::tempdir().unwrap();
    let rules = dir.path().join("dashboard.rules.yml");
    let mut yaml = String::from("groups:\n  - name: servod_dashboard\n    rules:\n");
    for (i, e) in exprs.iter().enumerate() {
        yaml.push_str(&format!(
            "      - record: servod_dashboard:expr{i}\n        expr: {}\n",
            serde_json::to_string(e).unwrap()
        ));
    }
    std::fs::write(&rules, yaml).unwrap();
    let out = Command::new("promtool")
        .args(["check", "rules"])
        .arg(&rules)
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run promtool: {e}; install it with `tools/ensure-deps apt prometheus`")
        });
    assert!(out.status.success(), "promtool check rules: {out:?}");
    // Every series it names is one servod serves.
    let run = Run::start();
    let start = Instant::now();
    let text = loop {
        let text = run.scrape();
        if sample(&text, "servod_cycles_total{").is_some() {
            break text;
        }
        assert!(start.elapsed() < PATIENCE, "no counters yet:\n{text}");
        std::thread::sleep(Duration::from_millis(50));
    };
    let families: Vec<&str> = text
        .lines()
        .filter_map(|l| l.strip_prefix("# TYPE "))
        .filter_map(|l| l.split(' ').next())
        .collect();
    for e in &exprs {
        let mut rest = e.as_str();
        while let Some(at) = rest.find("servod_") {
            let name: String = rest[at..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            rest = &rest[at + name.len()..];
            let family = ["_bucket", "_count", "_sum"]
                .iter()
                .find_map(|s| name.strip_suffix(s))
                .unwrap_or(&name);
            // Heard by the NMT master only, which the loopback has not.
            let needs_master = family == "servod_node_heartbeat_age_seconds";
            assert!(
                families.contains(&family) || needs_master,
                "the dashboard asks for {name}, which servod does not serve ({e})"
            );
        }
    }
}
