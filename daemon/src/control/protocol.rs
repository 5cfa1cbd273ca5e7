//! The control socket's protocol: JSON lines. A client writes one request
//! object per line and reads one response object per line, in order:
//!
//! ```text
//! {"cmd": "status"}
//! {"cmd": "reset"}
//! {"cmd": "hold"}
//! {"cmd": "reference", "spec": "step:0.002"}
//! {"cmd": "record", "action": "start"}          (or "stop")
//! {"cmd": "record", "action": "start", "format": "mcap"}
//! {"cmd": "subscribe", "every_cycles": 100}
//! ```
//!
//! Every response has `ok`; a refused request has `"ok": false` and an
//! `error` that says why, and the connection stays open. After a
//! `subscribe` the server also writes a status line (`status`, plus
//! `dropped_lines`) every `every_cycles` cycles; they interleave with the
//! responses. The same types serve the server and `servod ctl`.

use serde::{Deserialize, Serialize};

use crate::run::counters::CounterSnapshot;
use crate::run::LoopFigures;

/// Longest request line, bytes (without its newline): a longer one closes
/// the connection.
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// A request.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "snake_case", deny_unknown_fields)]
pub enum Request {
    /// The loop's state and figures now.
    Status {},
    /// Reset a fault (as SIGUSR2).
    Reset {},
    /// Hold the position where the actuator is (`reference hold`).
    Hold {},
    /// A new reference in the `--reference` grammar, started from the
    /// measured position.
    Reference {
        /// E.g. `step:0.002`, `sine:0.001:2+ramp:0.001@1`.
        spec: String,
    },
    /// Start or stop a record in the state directory.
    Record {
        /// `start` or `stop`.
        action: RecordAction,
        /// The new record's format (`start` only): `csv` (the default)
        /// or `mcap`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        format: Option<RecordFormat>,
    },
    /// A status line every `every_cycles` cycles from now on (a new
    /// subscribe on the same connection replaces the old one).
    Subscribe {
        /// Cycles between two status lines, ≥ 1.
        #[serde(deserialize_with = "cycles_at_least_one")]
        every_cycles: u64,
    },
}

/// `every_cycles`: an integer ≥ 1, refused with a message that names it.
fn cycles_at_least_one<'de, D: serde::Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
    let v = serde_json::Value::deserialize(d)?;
    v.as_u64().filter(|n| *n >= 1).ok_or_else(|| {
        serde::de::Error::custom(format!("every_cycles = {v} must be an integer >= 1"))
    })
}

/// A record's format, as `--record FILE.csv` or `FILE.mcap` writes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecordFormat {
    /// One row per cycle.
    #[default]
    Csv,
    /// The cycles, the configuration and, on an interface, every frame.
    Mcap,
}

impl RecordFormat {
    /// The file name extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            RecordFormat::Csv => "csv",
            RecordFormat::Mcap => "mcap",
        }
    }
}

/// `record`'s action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecordAction {
    /// Open a new file.
    Start,
    /// Close the file being written.
    Stop,
}

/// Parses one request line; the error is the message for the client.
pub fn parse_request(line: &[u8]) -> Result<Request, String> {
    let request: Request = serde_json::from_slice(line).map_err(|e| {
        use serde_json::error::Category;
        match e.classify() {
            Category::Syntax | Category::Eof | Category::Io => {
                format!("not a JSON object: {e} (send one request object per line, e.g. {{\"cmd\": \"status\"}})")
            }
            Category::Data => format!(
                "bad request: {e} (commands: status, reset, hold, reference, record, subscribe)"
            ),
        }
    })?;
    Ok(request)
}

/// A response line (or a subscription's status line).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Response {
    /// Whether the request was carried out.
    pub ok: bool,
    /// Why not, when `ok` is false.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// What was done, in words.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub message: Option<String>,
    /// The loop's status (`status`, and each subscription line).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub status: Option<Box<Status>>,
    /// The record file started or stopped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub record: Option<RecordFile>,
    /// Subscription lines this connection did not take in time and that
    /// were dropped, since it connected.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dropped_lines: Option<u64>,
}

impl Response {
    /// `ok: true` with a message.
    pub fn done(message: impl Into<String>) -> Response {
        Response {
            ok: true,
            error: None,
            message: Some(message.into()),
            status: None,
            record: None,
            dropped_lines: None,
        }
    }

    /// `ok: false` with the reason.
    pub fn refused(error: impl Into<String>) -> Response {
        Response {
            ok: false,
            error: Some(error.into()),
            ..Response::done("")
        }
        .without_message()
    }

    /// `ok: true` with a status.
    pub fn status(status: Status) -> Response {
        Response {
            status: Some(Box::new(status)),
            ..Response::done("")
        }
        .without_message()
    }

    fn without_message(mut self) -> Response {
        self.message = None;
        self
    }

    /// The line to send, without its newline.
    pub fn to_line(&self) -> String {
        // Only strings, numbers (NaN written as null), bools and nested
        // structs: serde_json cannot fail on them.
        serde_json::to_string(self).expect("a response serializes")
    }
}

/// A record file, as `record start|stop` answers.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecordFile {
    /// Its path (in the state directory, or `--record`'s).
    pub path: String,
    /// Rows written (on stop).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rows: Option<u64>,
}

/// The loop's state, as `status` answers and STATUS= shows in one line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Status {
    /// `init`, `hold`, `active`, `fault` or `disabled` (as on the wire).
    pub state: String,
    /// The fault (code 0: none).
    pub fault: Fault,
    /// Index of the last cycle seen (records are drained every 10 ms).
    pub cycle: u64,
    /// Its scheduled time since the loop started, s.
    pub time_s: f64,
    /// Measured position, m (`null` when none arrived that cycle).
    pub position_m: Option<f64>,
    /// Reference position, m (absolute).
    pub reference_m: f64,
    /// Commanded current, A.
    pub current_a: f64,
    /// The same without the dither's square wave (the control law's), A.
    #[serde(default)]
    pub current_without_dither_a: f64,
    /// The reference in force, as given (`--reference` or the socket).
    pub reference: String,
    /// The gain schedule in force.
    pub schedule: ScheduleFigures,
    /// Tracking error over the active cycles so far.
    pub tracking: crate::run::telemetry::Tracking,
    /// Latency percentiles, overruns, real-time settings.
    pub loop_figures: LoopFigures,
    /// Every counter, by name.
    pub counters: CounterSnapshot,
    /// The bus.
    pub bus: BusState,
    /// The CSV record being written, if any.
    pub recording: Option<String>,
    /// The online model estimate (`null` before the piston moved while
    /// active, or without `[model_tracking]`).
    #[serde(default)]
    pub model: Option<crate::run::telemetry::ModelFigures>,
}

/// A fault code with its name.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Fault {
    /// EMCY code (0: none).
    pub code: u16,
    /// Its DBC value-table name, e.g. `position_limit`.
    pub text: String,
}

/// The schedule's figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScheduleFigures {
    /// Scheduled gain, A/m.
    pub gain_a_per_m: f64,
    /// K_v, 1/s.
    pub kv_per_s: f64,
    /// T_v, s.
    pub tv_s: f64,
    /// The dither's mΩ (0: none).
    pub m_omega: f64,
    /// K_p, m of spool per m of error.
    pub kp: f64,
    /// Supply pressure it was computed for, Pa.
    pub supply_pressure_pa: f64,
    /// Predicted closed-loop time constant, s.
    pub closed_loop_time_constant_s: f64,
}

/// The bus as the loop sees it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct BusState {
    /// The CAN interface (or `loopback`).
    pub iface: String,
    /// The CAN controller's state from its error frames: `error_active`,
    /// `warning`, `error_passive` or `bus_off`.
    pub state: String,
    /// The bus policy's latched fault, if any.
    pub fault: Option<String>,
    /// Error-frame events by class (the bus policy's table).
    pub error_counts: std::collections::BTreeMap<String, u64>,
    /// Error frames received.
    pub bus_errors: u64,
    /// Frames the interface did not take (ENOBUFS or down).
    pub tx_dropped: u64,
    /// A CANopen node waits for (re-)configuration by the NMT master.
    pub nodes_pending: bool,
    /// The interface as the kernel describes it now (rtnetlink, as the
    /// summary's `bus_health.interface`: kind, state, bit rate, restart-ms,
    /// error counters, the driver's statistics); `null` for the loopback
    /// bus or where the kernel does not answer.
    #[serde(default)]
    pub interface: Option<serde_json::Value>,
}

impl Status {
    /// One line: what `servod ctl status` prints first and systemd's
    /// STATUS= shows.
    pub fn one_line(&self) -> String {
        let mm = |m: f64| m * 1e3;
        let state = if self.fault.code != 0 {
            format!(
                "{} {:#06x} {}",
                self.state, self.fault.code, self.fault.text
            )
        } else {
            self.state.clone()
        };
        let position = self
            .position_m
            .map_or_else(|| "-".to_string(), |p| format!("{:.3}", mm(p)));
        format!(
            "{state}; cycle {}; position {position} mm, reference {:.3} mm; wake-up p99 {:.0} us, {} overruns; gain {:.3} A/m; CAN {}",
            self.cycle,
            mm(self.reference_m),
            self.loop_figures.wakeup_latency_us.p99,
            self.counters.overruns,
            self.schedule.gain_a_per_m,
            self.bus.state
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_command_parses() {
        let cases = [
            (r#"{"cmd": "status"}"#, Request::Status {}),
            (r#"{"cmd":"reset"}"#, Request::Reset {}),
            (r#"  {"cmd": "hold"}  "#, Request::Hold {}),
            (
                r#"{"cmd": "reference", "spec": "step:0.002"}"#,
                Request::Reference {
                    spec: "step:0.002".into(),
                },
            ),
            (
                r#"{"cmd": "record", "action": "start"}"#,
                Request::Record {
                    action: RecordAction::Start,
                    format: None,
                },
            ),
            (
                r#"{"cmd": "record", "action": "start", "format": "mcap"}"#,
                Request::Record {
                    action: RecordAction::Start,
                    format: Some(RecordFormat::Mcap),
                },
            ),
            (
                r#"{"action": "stop", "cmd": "record"}"#,
                Request::Record {
                    action: RecordAction::Stop,
                    format: None,
                },
            ),
            (
                r#"{"cmd": "subscribe", "every_cycles": 100}"#,
                Request::Subscribe { every_cycles: 100 },
            ),
        ];
        for (line, want) in cases {
            assert_eq!(parse_request(line.as_bytes()), Ok(want), "{line}");
        }
    }

    #[test]
    fn bad_requests_say_what_is_wrong() {
        let cases: [(&[u8], &str); 11] = [
            (b"status", "not a JSON object"),
            (b"{\"cmd\": \"status\"", "not a JSON object"),
            (b"", "not a JSON object"),
            (b"\xff\xfe{}", "not a JSON object"),
            (b"[1, 2]", "bad request"),
            (b"{}", "missing field `cmd`"),
            (b"{\"cmd\": \"launch\"}", "unknown variant `launch`"),
            (b"{\"cmd\": \"reference\"}", "missing field `spec`"),
            (
                b"{\"cmd\": \"record\", \"action\": \"pause\"}",
                "unknown variant `pause`",
            ),
            (
                b"{\"cmd\": \"subscribe\", \"every_cycles\": -3}",
                "every_cycles = -3 must be",
            ),
            (
                b"{\"cmd\": \"subscribe\", \"every_cycles\": 0}",
                "every_cycles = 0 must be an integer >= 1",
            ),
        ];
        for (line, needle) in cases {
            let e = parse_request(line).unwrap_err();
            assert!(
                e.contains(needle),
                "{:?}: {e}",
                String::from_utf8_lossy(line)
            );
        }
        let e = parse_request(br#"{"cmd": "status", "verbose": true}"#).unwrap_err();
        assert!(e.contains("unknown field `verbose`"), "{e}");
        let e = parse_request(br#"{"cmd": "reference", "spec": "hold", "sepc": 1}"#).unwrap_err();
        assert!(e.contains("unknown field `sepc`"), "{e}");
    }

    #[test]
    fn responses_carry_ok_and_only_what_they_have() {
        let line = Response::refused("no such thing").to_line();
        assert_eq!(line, r#"{"ok":false,"error":"no such thing"}"#);
        let line = Response::done("reset requested").to_line();
        assert_eq!(line, r#"{"ok":true,"message":"reset requested"}"#);
        let back: Response = serde_json::from_str(&line).unwrap();
        assert_eq!(back, Response::done("reset requested"));
    }
}
