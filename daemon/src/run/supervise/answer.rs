//! The supervisor's answers to the control socket's requests, each made at
//! once on the supervisor's thread. What reaches the loop goes as the
//! signals' work does: a reset through [`Shared::reset`], a reference
//! through the reconfigure ring, checked here first.
//!
//! [`Shared::reset`]: crate::run::rt::Shared::reset

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

use anyhow::{bail, Context, Result};
use firmware_model::control::cycle::ReferenceSource;
use firmware_model::protocol::{ControllerState, EmcyCode};
use tracing::info;

use super::{describe, state_name, Supervisor};
use crate::control::protocol::{
    BusState, Fault, RecordAction, RecordFile, RecordFormat, Request, Response, ScheduleFigures,
    Status,
};
use crate::control::server::Call;
use crate::run::reference_arg::{self, Limits, ReferenceSpec};
use crate::run::rt::{Reconfigure, TimedRecord};
use crate::run::telemetry::ModelFigures;
use crate::run::LoopFigures;

impl Supervisor {
    /// Answers `call`.
    pub(super) fn answer(&mut self, call: Call) {
        if let Request::Subscribe { every_cycles } = call.request {
            // The answer goes first, then the status lines.
            self.subscriptions
                .subscribe(call.client.clone(), every_cycles);
            let response = self.respond(call.request.clone());
            call.answer_first(response);
            return;
        }
        let response = self.respond(call.request.clone());
        call.answer(response);
    }

    fn respond(&mut self, request: Request) -> Response {
        let done = |r: Result<Response>| r.unwrap_or_else(|e| Response::refused(format!("{e:#}")));
        match request {
            Request::Status {} => Response::status(self.status_now()),
            Request::Reset {} => done(self.reset_from_socket().map(Response::done)),
            Request::Hold {} => done(self.new_reference("hold")),
            Request::Reference { spec } => done(self.new_reference(&spec)),
            Request::Record { action, format } => done(self.record(action, format)),
            // Answered by `answer` before it comes here.
            Request::Subscribe { every_cycles } => Response::done(format!(
                "subscribed: a status line every {every_cycles} cycles"
            )),
        }
    }

    /// Asks the loop to reset a fault, as SIGUSR2 does; `false` (and
    /// nothing asked) while the CAN controller is bus off.
    pub(super) fn request_reset(&mut self) -> bool {
        let allowed = self.bus.operator_reset();
        if allowed {
            self.shared.reset.store(true, Ordering::Relaxed);
        }
        allowed
    }

    fn reset_from_socket(&mut self) -> Result<String> {
        let state = self.shared.state.load(Ordering::Relaxed);
        if !self.request_reset() {
            bail!(
                "reset refused: the CAN controller of {} is bus off (it must be bus-on again first)",
                self.operator.bus_name
            );
        }
        if state == ControllerState::Fault.raw() {
            let fault = self.fault();
            info!(
                fault = fault.code,
                "control socket: operator reset of the fault"
            );
            Ok(format!(
                "reset of fault {:#06x} {} requested: the loop returns to init",
                fault.code, fault.text
            ))
        } else {
            Ok(format!(
                "reset requested; the loop is in {}, not in fault: nothing to reset",
                state_name(state)
            ))
        }
    }

    /// Checks `spec` as `--reference` is checked, and against the measured
    /// position it starts from, then hands it to the loop.
    fn new_reference(&mut self, spec: &str) -> Result<Response> {
        let text = spec.trim();
        if text.starts_with("csv:") {
            bail!(
                "reference '{text}': a csv: trajectory is read at start only (--reference csv:FILE); \
                 the control socket opens no file a client names"
            );
        }
        let limits = Limits::of(&self.running.control, &self.running.rig);
        let parsed = reference_arg::parse(text, &limits)?;
        let source = match &parsed {
            ReferenceSpec::Program(r) => ReferenceSource::Program(*r),
            ReferenceSpec::Bus => ReferenceSource::Bus,
            ReferenceSpec::Trajectory(_) => bail!("reference '{text}': not from the socket"),
        };
        let position_m = self.measured_position_m();
        if let Some(p) = position_m {
            parsed
                .check_from(p, &limits)
                .with_context(|| format!("reference '{text}'"))?;
        }
        if self
            .reconfigure
            .push(Reconfigure::Reference(source))
            .is_err()
        {
            bail!("the loop has not taken the earlier changes yet; try again");
        }
        self.reach = parsed.reach();
        self.reference_text = text.to_string();
        let from =
            position_m.map_or_else(|| "unknown".to_string(), |p| format!("{:.3} mm", p * 1e3));
        info!(reference = text, measured = %from, "control socket: new reference");
        let state = self.shared.state.load(Ordering::Relaxed);
        let message = if state == ControllerState::Active.raw() {
            format!("reference {text} from {from}, starting now")
        } else {
            // The activation latches the origin again (Controller::set_reference).
            format!(
                "reference {text}, starting from the position at activation (the loop is in {})",
                state_name(state)
            )
        };
        Ok(Response::done(message))
    }

    /// The last measured position, if the last record has one.
    fn measured_position_m(&self) -> Option<f64> {
        self.telemetry
            .last
            .map(|r| r.record.position_m)
            .filter(|p| p.is_finite())
    }

    fn record(&mut self, action: RecordAction, format: Option<RecordFormat>) -> Result<Response> {
        if action == RecordAction::Stop && format.is_some() {
            bail!("`format` is for `start`: `stop` closes whatever is being written");
        }
        match action {
            RecordAction::Start => {
                let Some(dir) = self.operator.state_dir.clone() else {
                    bail!(
                        "no state directory to record into: start servod with --state-dir DIR \
                         (under systemd, StateDirectory=servod sets it)"
                    );
                };
                let path = self.start_record_in(&dir, format.unwrap_or_default())?;
                info!(record = %path.display(), "control socket: recording");
                Ok(Response {
                    record: Some(RecordFile {
                        path: path.display().to_string(),
                        rows: None,
                    }),
                    ..Response::done(format!("recording into {}", path.display()))
                })
            }
            RecordAction::Stop => {
                // Everything up to now goes into the file first.
                self.drain_records()?;
                let Some(closed) = self.telemetry.stop_record()? else {
                    bail!("no record is being written");
                };
                info!(record = %closed.path.display(), rows = closed.rows, "control socket: record stopped");
                Ok(Response {
                    record: Some(RecordFile {
                        path: closed.path.display().to_string(),
                        rows: Some(closed.rows),
                    }),
                    ..Response::done(format!(
                        "record {} closed: {} rows",
                        closed.path.display(),
                        closed.rows
                    ))
                })
            }
        }
    }

    /// A new record file in `dir`, named for the UTC time (never an
    /// existing file); an MCAP record with its metadata and, on an
    /// interface, its frame channel.
    fn start_record_in(&mut self, dir: &Path, format: RecordFormat) -> Result<PathBuf> {
        let path = self.new_record_file(dir, format.extension())?;
        if format == RecordFormat::Mcap {
            let described = describe::describe_run(
                &mut self.telemetry,
                &self.loaded,
                &self.running.schedule,
                &self.reference_text,
            )
            .and_then(|()| match &self.frames_iface {
                Some(iface) => self.telemetry.record_frames(iface),
                None => Ok(()),
            });
            if let Err(e) = described {
                // Not left half-written: closed, and the error said.
                let _ = self.telemetry.stop_record();
                return Err(e);
            }
        }
        Ok(path)
    }

    /// Opens `record-TIME.EXT` (or `-N` after it) in `dir`.
    fn new_record_file(&mut self, dir: &Path, extension: &str) -> Result<PathBuf> {
        if let Some(p) = self.telemetry.recording() {
            bail!("already recording into {}", p.display());
        }
        let stamp = humantime::format_rfc3339_seconds(std::time::SystemTime::now())
            .to_string()
            .replace(':', "-");
        let mut last_error = None;
        for n in 1..=100 {
            let name = match n {
                1 => format!("record-{stamp}.{extension}"),
                n => format!("record-{stamp}-{n}.{extension}"),
            };
            let path = dir.join(name);
            match self.telemetry.start_record(&path) {
                Ok(()) => return Ok(path),
                Err(e)
                    if e.downcast_ref::<std::io::Error>()
                        .is_some_and(|io| io.kind() == std::io::ErrorKind::AlreadyExists) =>
                {
                    last_error = Some(e);
                }
                Err(e) => return Err(e),
            }
        }
        Err(last_error.unwrap_or_else(|| anyhow::anyhow!("no free file name")))
    }

    /// The status now (records drained at most one tick ago).
    pub(super) fn status_now(&self) -> Status {
        let counters = self.shared.counters.snapshot();
        let figures = LoopFigures::collect(&self.shared, &self.telemetry, &counters);
        self.status_of(self.telemetry.last.as_ref(), figures)
    }

    fn fault(&self) -> Fault {
        let code = EmcyCode(self.shared.fault.load(Ordering::Relaxed) as u16);
        Fault {
            code: code.0,
            text: code.name().unwrap_or("unknown").to_string(),
        }
    }

    /// The status with the cycle of `record` (or none yet) and `figures`.
    fn status_of(&self, record: Option<&TimedRecord>, figures: LoopFigures) -> Status {
        let counters = self.shared.counters.snapshot();
        let s = &self.running.schedule;
        let state = record.map_or(self.shared.state.load(Ordering::Relaxed), |r| {
            r.record.state
        });
        Status {
            state: state_name(state).to_string(),
            fault: self.fault(),
            cycle: record.map_or(0, |r| r.record.cycle),
            time_s: record.map_or(0.0, |r| r.time_s),
            position_m: record
                .map(|r| r.record.position_m)
                .filter(|p| p.is_finite()),
            reference_m: record.map_or(0.0, |r| r.record.reference_m),
            current_a: record.map_or(0.0, |r| r.record.current_a),
            current_without_dither_a: record.map_or(0.0, |r| {
                r.record.current_a - r.record.dither_sign * self.running.control.dither.amplitude_a
            }),
            reference: self.reference_text.clone(),
            schedule: ScheduleFigures {
                gain_a_per_m: s.gain_a_per_m,
                kv_per_s: s.kv_per_s,
                tv_s: s.tv_s,
                m_omega: s.m_omega,
                kp: s.kp,
                supply_pressure_pa: s.supply_pressure_pa,
                closed_loop_time_constant_s: s.closed_loop_time_constant_s,
            },
            tracking: self.telemetry.tracking(),
            loop_figures: figures,
            bus: {
                let health = self.bus.summary();
                BusState {
                    iface: self.operator.bus_name.clone(),
                    state: health.state,
                    fault: health.fault,
                    error_counts: health
                        .counts
                        .into_iter()
                        .map(|(class, n)| (class.to_string(), n))
                        .collect(),
                    bus_errors: counters.bus_errors,
                    tx_dropped: counters.tx_dropped,
                    nodes_pending: self.shared.nodes_pending.load(Ordering::Relaxed),
                    interface: health.interface.and_then(|i| serde_json::to_value(i).ok()),
                }
            },
            counters,
            recording: self.telemetry.recording().map(|p| p.display().to_string()),
            model: self.model_figures(),
        }
    }

    /// The model estimate as the status and the summary show it: drifted
    /// or not, settling until `model_tracking.min_samples`.
    pub(super) fn model_figures(&self) -> Option<ModelFigures> {
        self.telemetry.model().map(|e| {
            ModelFigures::of(
                &e,
                self.model_drifted,
                self.loaded.config.model_tracking.min_samples,
            )
        })
    }

    /// The metrics' gauges and counters from the status, every
    /// [`Metrics::UPDATE_EVERY`].
    ///
    /// [`Metrics::UPDATE_EVERY`]: crate::metrics::Metrics::UPDATE_EVERY
    pub(super) fn update_metrics(&mut self) {
        if self.metrics.is_none()
            || self.last_metrics.elapsed() < crate::metrics::Metrics::UPDATE_EVERY
        {
            return;
        }
        self.last_metrics = std::time::Instant::now();
        let status = self.status_now();
        let state = self
            .telemetry
            .last
            .map_or(self.shared.state.load(Ordering::Relaxed), |r| {
                r.record.state
            });
        let ages = self
            .shared
            .node_heartbeats
            .ages_s(crate::run::rt_sys::now_ns());
        if let Some((m, _)) = self.metrics.as_mut() {
            m.update(&status, state);
            m.heartbeat_ages(&ages);
        }
    }

    /// The subscriptions' lines for the records `due` (subscription index,
    /// record), the loop figures computed once for all of them.
    pub(super) fn send_subscriptions(&mut self, due: &[(usize, TimedRecord)]) {
        if due.is_empty() {
            return;
        }
        let counters = self.shared.counters.snapshot();
        let figures = LoopFigures::collect(&self.shared, &self.telemetry, &counters);
        let mut subscriptions = std::mem::take(&mut self.subscriptions);
        for (i, r) in due {
            subscriptions.offer(*i, || self.status_of(Some(r), figures.clone()));
        }
        subscriptions.prune();
        self.subscriptions = subscriptions;
    }
}
