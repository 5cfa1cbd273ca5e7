//! `servod ctl`: one request to a running `servod run` over its control
//! socket, the answer as a table (or, with `--json`, as the server's line).
//! Exits 1 with the server's message when it refuses the request.

use std::io::{self, BufRead, BufReader, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context, Result};

use crate::control::protocol::{
    RecordAction, RecordFormat, Request, Response, Status, MAX_LINE_BYTES,
};
use crate::control::DEFAULT_SOCKET;
use crate::output::{sig, Table};

/// How long `servod ctl` waits for the answer.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(10);

/// Arguments of `servod ctl`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The control socket of the servod to talk to.
    #[arg(long, value_name = "PATH", default_value = DEFAULT_SOCKET, global = true)]
    socket: PathBuf,
    /// Print the server's JSON response line instead of a table.
    #[arg(long, global = true)]
    json: bool,
    #[command(subcommand)]
    command: CtlCommand,
}

#[derive(Debug, clap::Subcommand)]
enum CtlCommand {
    /// State, fault, position, reference, schedule, loop figures, counters.
    Status,
    /// Reset a fault (as SIGUSR2): the loop returns to init.
    Reset,
    /// Hold the position where the actuator is now.
    Hold,
    /// A new reference in the --reference grammar (e.g. step:0.002),
    /// offsets from the measured position, times from now.
    Reference {
        /// hold | bus | step:A[@T] | ramp:V[@T] | sine:A:F[@T] |
        /// trapezoid:A:P:R[@T], parts joined with '+'.
        #[arg(allow_hyphen_values = true)]
        spec: String,
    },
    /// Start or stop a record in servod's state directory (CSV, or MCAP
    /// with --mcap: the cycles, the configuration and every CAN frame).
    Record {
        /// start or stop.
        #[arg(value_enum)]
        action: Action,
        /// Start an MCAP record (record-TIME.mcap) instead of a CSV.
        #[arg(long)]
        mcap: bool,
    },
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum Action {
    Start,
    Stop,
}

/// `servod ctl`.
pub fn run(args: Args) -> Result<()> {
    let request = match args.command {
        CtlCommand::Status => Request::Status {},
        CtlCommand::Reset => Request::Reset {},
        CtlCommand::Hold => Request::Hold {},
        CtlCommand::Reference { spec } => Request::Reference { spec },
        CtlCommand::Record { action, mcap } => {
            match action {
                Action::Start => Request::Record {
                    action: RecordAction::Start,
                    format: Some(if mcap {
                        RecordFormat::Mcap
                    } else {
                        RecordFormat::Csv
                    }),
                },
                Action::Stop if mcap => {
                    anyhow::bail!("--mcap is for `record start`: `record stop` closes whatever is being written")
                }
                Action::Stop => Request::Record {
                    action: RecordAction::Stop,
                    format: None,
                },
            }
        }
    };
    let line = exchange(&args.socket, &request)?;
    let response: Response = serde_json::from_str(&line)
        .with_context(|| format!("servod's answer is not a response: {line}"))?;
    if args.json {
        println!("{line}");
        if !response.ok {
            bail!(
                "servod refused: {}",
                response.error.as_deref().unwrap_or("(no reason given)")
            );
        }
        return Ok(());
    }
    if !response.ok {
        bail!(
            "servod refused: {}",
            response.error.as_deref().unwrap_or("(no reason given)")
        );
    }
    if let Some(status) = &response.status {
        print!("{}", render_status(status));
    }
    if let Some(message) = &response.message {
        println!("{message}");
    }
    Ok(())
}

/// Sends `request` and reads the answer's line.
fn exchange(socket: &Path, request: &Request) -> Result<String> {
    let stream = connect(socket)?;
    stream
        .set_read_timeout(Some(ANSWER_TIMEOUT))
        .context("setting the answer timeout")?;
    let mut line = serde_json::to_string(request).context("encoding the request")?;
    line.push('\n');
    (&stream)
        .write_all(line.as_bytes())
        .with_context(|| format!("sending the request to {}", socket.display()))?;
    let mut reader = BufReader::new(&stream).take(16 * MAX_LINE_BYTES as u64);
    let mut answer = String::new();
    match reader.read_line(&mut answer) {
        Ok(0) => bail!(
            "servod closed {} without answering (is it stopping?)",
            socket.display()
        ),
        Ok(_) => Ok(answer.trim_end().to_string()),
        Err(e)
            if matches!(
                e.kind(),
                io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
            ) =>
        {
            bail!(
                "servod did not answer within {} s on {}",
                ANSWER_TIMEOUT.as_secs(),
                socket.display()
            )
        }
        Err(e) => Err(e).with_context(|| format!("reading the answer from {}", socket.display())),
    }
}

/// Connects, naming the likely cause of each failure.
pub(crate) fn connect(socket: &Path) -> Result<UnixStream> {
    UnixStream::connect(socket).map_err(|e| {
        let p = socket.display();
        let why = match e.kind() {
            io::ErrorKind::NotFound => format!(
                "no control socket at {p}: servod is not running, or runs without \
                 --control-socket / [control_socket] path (give that path with --socket)"
            ),
            io::ErrorKind::ConnectionRefused => format!(
                "connection refused on {p}: nothing listens there (a socket file left by a \
                 servod that is not running)"
            ),
            io::ErrorKind::PermissionDenied => format!(
                "permission denied on {p}: the socket is for its owner and the servod group \
                 (mode 0660); join the group (usermod -aG servod $USER, then log in again) or use sudo"
            ),
            _ => format!("connecting to {p}"),
        };
        anyhow::Error::new(e).context(why)
    })
}

/// The interface as rtnetlink describes it (`bus.interface`), in one
/// line: `key value` of each field that is set, nested ones flattened
/// (e.g. `kind can, state error-active, bitrate_bps 1000000,
/// error_counters tx 0 rx 0`).
fn describe(interface: &serde_json::Value) -> String {
    fn pairs(prefix: &str, v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::Null => {}
            serde_json::Value::Object(map) => {
                let mut inner = Vec::new();
                for (k, v) in map {
                    pairs(k, v, &mut inner);
                }
                if !inner.is_empty() {
                    out.push(if prefix.is_empty() {
                        inner.join(", ")
                    } else {
                        format!("{prefix} {}", inner.join(" "))
                    });
                }
            }
            serde_json::Value::String(s) => out.push(format!("{prefix} {s}")),
            other => out.push(format!("{prefix} {other}")),
        }
    }
    let mut out = Vec::new();
    pairs("", interface, &mut out);
    if out.is_empty() {
        "-".into()
    } else {
        out.join(", ")
    }
}

/// The status as `servod ctl status` prints it: the one-line state (as
/// systemd's STATUS=), then tables.
pub fn render_status(s: &Status) -> String {
    let mut out = format!("{}\n\n", s.one_line());
    let mm = |m: f64| format!("{:.4}", m * 1e3);
    let mut t = Table::new(&["", "value"]).left_aligned(1);
    let mut row = |name: &str, value: String| t.row(vec![name.to_string(), value]);
    row("state", s.state.clone());
    row(
        "fault",
        if s.fault.code == 0 {
            "none".into()
        } else {
            format!("{:#06x} {}", s.fault.code, s.fault.text)
        },
    );
    row("cycle", s.cycle.to_string());
    row("time, s", format!("{:.3}", s.time_s));
    row("position, mm", s.position_m.map_or("-".into(), mm));
    row("reference, mm", mm(s.reference_m));
    row("current, mA", format!("{:.4}", s.current_a * 1e3));
    row("reference in force", s.reference.clone());
    row(
        "recording",
        s.recording.clone().unwrap_or_else(|| "-".into()),
    );
    let g = &s.schedule;
    row("gain, A/m", sig(g.gain_a_per_m, 4));
    row("K_v, 1/s", sig(g.kv_per_s, 4));
    row("T_v, s", sig(g.tv_s, 4));
    row("dither m Omega", sig(g.m_omega, 4));
    row("K_p", sig(g.kp, 4));
    row("supply pressure, Pa", sig(g.supply_pressure_pa, 4));
    row("closed-loop tau, s", sig(g.closed_loop_time_constant_s, 4));
    row(
        "model estimate",
        s.model.map_or("-".into(), |m| {
            format!(
                "K_v {} ± {} 1/s, T_v {}, {}{}",
                sig(m.kv_per_s, 4),
                sig(m.kv_std_per_s, 2),
                m.tv_s
                    .map_or("unresolved".into(), |t| format!("{} s", sig(t, 3))),
                m.samples_label(),
                if m.drifted {
                    ", drifted from the schedule"
                } else {
                    ""
                }
            )
        }),
    );
    row(
        "bus",
        format!(
            "{} {}{}: {} error frames, {} frames dropped{}",
            s.bus.iface,
            s.bus.state,
            s.bus
                .fault
                .as_deref()
                .map_or_else(String::new, |f| format!(" ({f})")),
            s.bus.bus_errors,
            s.bus.tx_dropped,
            if s.bus.nodes_pending {
                ", a node waits for configuration"
            } else {
                ""
            }
        ),
    );
    if !s.bus.error_counts.is_empty() {
        let counts: Vec<String> = s
            .bus
            .error_counts
            .iter()
            .map(|(class, n)| format!("{class} {n}"))
            .collect();
        row("bus events by class", counts.join(", "));
    }
    row(
        "interface",
        s.bus
            .interface
            .as_ref()
            .map_or_else(|| "-".into(), describe),
    );
    let l = &s.loop_figures;
    row(
        "SCHED_FIFO / mlockall",
        format!("{} / {}", l.sched_fifo, l.mlockall),
    );
    row("records lost", l.records_lost.to_string());
    out.push_str(&t.render());
    let mut t = Table::new(&["latency, us", "p50", "p99", "p99.9", "max", "samples"]);
    for (name, p) in [
        ("wake-up", &l.wakeup_latency_us),
        ("receive", &l.receive_latency_us),
        ("compute", &l.compute_us),
    ] {
        t.row(vec![
            name.into(),
            format!("{:.1}", p.p50),
            format!("{:.1}", p.p99),
            format!("{:.1}", p.p999),
            format!("{:.1}", p.max),
            p.count.to_string(),
        ]);
    }
    out.push('\n');
    out.push_str(&t.render());
    let mut t = Table::new(&["counter", "value"]);
    for (name, value) in s.counters.named() {
        t.row(vec![name.into(), value.to_string()]);
    }
    for (class, n) in &s.bus.error_counts {
        t.row(vec![format!("bus: {class}"), n.to_string()]);
    }
    out.push('\n');
    out.push_str(&t.render());
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_interface_is_described_in_one_line() {
        let v = serde_json::json!({"bitrate_bps": 1000000, "error_counters": {"rx": 0, "tx": 3},
                                   "kind": "can", "operstate": 6, "restart_ms": null,
                                   "state": "error-active", "stats": null});
        assert_eq!(
            describe(&v),
            "bitrate_bps 1000000, error_counters rx 0 tx 3, kind can, operstate 6, state error-active"
        );
        assert_eq!(describe(&serde_json::json!({"kind": null})), "-");
    }
}
