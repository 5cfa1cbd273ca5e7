//! Prometheus metrics (`--metrics-listen ADDR:PORT`, `[metrics] listen`):
//! the loop's state, counters, latency histograms, tracking error, gain
//! schedule and bus health in the Prometheus text exposition format
//! (version 0.0.4), served at `/metrics` by [`http`].
//!
//! The registry is `metrics-exporter-prometheus`'s recorder, used as an
//! object (no global recorder: several loops in one test process keep
//! their own). The supervisor feeds it: each drained record's latencies
//! into the histograms ([`Metrics::observe`]), and every
//! [`Metrics::UPDATE_EVERY`] the gauges and counters from the same
//! [`Status`] that `servod ctl status` shows ([`Metrics::update`]). The
//! real-time thread never sees it.
//!
//! Every series carries the `iface` label; the node series carry `node`
//! (the CANopen node id) and `role`.

pub mod http;

use std::collections::BTreeMap;
use std::time::Duration;

use metrics::{Counter, Gauge, Histogram, Key, KeyName, Label, Metadata, Recorder, SharedString};
use metrics_exporter_prometheus::{
    Matcher, PrometheusBuilder, PrometheusHandle, PrometheusRecorder,
};

use firmware_model::protocol::ControllerState;

use crate::control::protocol::Status;
use crate::run::rt::TimedRecord;

/// Upper bounds of the latency buckets, s: 10 µs to 10 ms (a 1 kHz
/// period is 1 ms), then +Inf.
const LATENCY_BUCKETS_S: [f64; 12] = [
    10e-6, 20e-6, 50e-6, 100e-6, 200e-6, 300e-6, 500e-6, 700e-6, 1e-3, 2e-3, 5e-3, 10e-3,
];
/// Upper bounds of the compute-time buckets, s: 1 µs to 1 ms.
const COMPUTE_BUCKETS_S: [f64; 10] = [
    1e-6, 2e-6, 5e-6, 10e-6, 20e-6, 50e-6, 100e-6, 200e-6, 500e-6, 1e-3,
];
/// The bus states as `BusHealth` names them, one series each.
const BUS_STATES: [&str; 4] = ["error_active", "warning", "error_passive", "bus_off"];

/// Every series servod exports, and the registry that renders them.
pub struct Metrics {
    recorder: PrometheusRecorder,
    handle: PrometheusHandle,
    iface: String,
    wakeup: Histogram,
    receive: Histogram,
    compute: Histogram,
    gauges: BTreeMap<&'static str, Gauge>,
    counters: BTreeMap<String, Counter>,
    bus_states: Vec<(&'static str, Gauge)>,
    bus_classes: BTreeMap<String, Counter>,
    /// Heartbeat age per node id.
    heartbeat_ages: BTreeMap<u8, Gauge>,
    /// The role of each node id.
    roles: [(u8, &'static str); 2],
}

/// The gauges set from a status: name and help.
const GAUGES: [(&str, &str); 19] = [
    (
        "servod_state",
        "Controller state as on the wire (controller_status.state)",
    ),
    (
        "servod_fault_code",
        "EMCY code of the latched fault (0: none)",
    ),
    ("servod_position_meters", "Measured actuator position"),
    ("servod_reference_meters", "Reference position"),
    (
        "servod_current_amperes",
        "Commanded valve current (with the dither)",
    ),
    (
        "servod_tracking_error_meters",
        "Reference minus measured position, last cycle",
    ),
    (
        "servod_tracking_error_rms_meters",
        "RMS tracking error over the active cycles so far",
    ),
    (
        "servod_schedule_gain_amperes_per_meter",
        "Scheduled loop gain",
    ),
    (
        "servod_schedule_kv_per_second",
        "Velocity gain K_v of the schedule",
    ),
    (
        "servod_schedule_tv_seconds",
        "Valve time constant T_v of the schedule",
    ),
    (
        "servod_schedule_dither_momega",
        "The dither's m Omega of the schedule, dimensionless (0: no dither)",
    ),
    (
        "servod_schedule_kp",
        "Proportional gain K_p, m of spool per m of error",
    ),
    (
        "servod_schedule_supply_pressure_pascals",
        "Supply pressure the schedule was computed for",
    ),
    (
        "servod_nodes_pending",
        "1 while a CANopen node waits for (re-)configuration by the NMT master",
    ),
    (
        "servod_model_kv_per_second",
        "Online estimate of K_v from the loop's records (NaN before one)",
    ),
    (
        "servod_model_kv_std_per_second",
        "Standard deviation of the K_v estimate (NaN before one)",
    ),
    (
        "servod_model_tv_seconds",
        "Online estimate of T_v (NaN where the loop rate does not resolve it)",
    ),
    (
        "servod_model_drift",
        "1 while the model estimate differs from the schedule by more than model_tracking.drift_fraction",
    ),
    (
        "servod_model_settling",
        "1 while the model estimate has fewer than model_tracking.min_samples samples (still settling, not compared with the schedule)",
    ),
];

impl Metrics {
    /// How often the gauges and counters are refreshed from the loop.
    pub const UPDATE_EVERY: Duration = Duration::from_millis(100);

    /// The series for the loop on `iface`, whose valve and sensor are the
    /// CANopen nodes `nodes` (valve, sensor).
    pub fn new(iface: &str, nodes: [u8; 2]) -> Metrics {
        let recorder = PrometheusBuilder::new()
            .set_buckets_for_metric(
                Matcher::Full("servod_compute_seconds".into()),
                &COMPUTE_BUCKETS_S,
            )
            .and_then(|b| {
                b.set_buckets_for_metric(
                    Matcher::Suffix("_latency_seconds".into()),
                    &LATENCY_BUCKETS_S,
                )
            })
            // The bucket lists are constants and not empty, the only error.
            .expect("constant, non-empty bucket lists")
            .build_recorder();
        let handle = recorder.handle();
        let mut m = Metrics {
            wakeup: Histogram::noop(),
            receive: Histogram::noop(),
            compute: Histogram::noop(),
            gauges: BTreeMap::new(),
            counters: BTreeMap::new(),
            bus_states: Vec::new(),
            bus_classes: BTreeMap::new(),
            heartbeat_ages: BTreeMap::new(),
            roles: [(nodes[0], "valve"), (nodes[1], "sensor")],
            iface: iface.to_string(),
            recorder,
            handle,
        };
        m.wakeup = m.histogram(
            "servod_wakeup_latency_seconds",
            "Wake-up latency of the real-time thread (actual - scheduled wake time)",
        );
        m.receive = m.histogram(
            "servod_receive_latency_seconds",
            "From the SYNC sent to the cycle's last feedback received",
        );
        m.compute = m.histogram("servod_compute_seconds", "Controller computation per cycle");
        for (name, help) in GAUGES {
            let help = if name == "servod_state" {
                let states: Vec<String> = ControllerState::ALL
                    .iter()
                    .map(|(s, name)| format!("{} {name}", s.raw()))
                    .collect();
                format!("{help}: {}", states.join(", "))
            } else {
                help.to_string()
            };
            let g = m.gauge(name, help, &[]);
            m.gauges.insert(name, g);
        }
        m.describe_gauge(
            "servod_bus_state",
            "1 for the CAN controller's state from its error frames, 0 for the others",
        );
        for state in BUS_STATES {
            let g = m.register_gauge("servod_bus_state", &[("state", state.to_string())]);
            m.bus_states.push((state, g));
        }
        m.describe_gauge(
            "servod_node_info",
            "1 for each CANopen node of the loop (labels: node id, role)",
        );
        for (role, node) in [("valve", nodes[0]), ("sensor", nodes[1])] {
            m.register_gauge(
                "servod_node_info",
                &[("node", node.to_string()), ("role", role.to_string())],
            )
            .set(1.0);
        }
        m
    }

    /// Records the latencies of one cycle.
    pub fn observe(&self, r: &TimedRecord) {
        self.wakeup.record(r.wakeup_latency_ns.max(0) as f64 * 1e-9);
        if r.receive_latency_ns >= 0 {
            self.receive.record(r.receive_latency_ns as f64 * 1e-9);
        }
        self.compute.record(r.compute_ns as f64 * 1e-9);
    }

    /// Sets the gauges and counters from `status`, and folds the recorded
    /// latencies into the histograms (so that they never pile up between
    /// scrapes).
    pub fn update(&mut self, status: &Status, state_raw: u8) {
        let records_lost = status.loop_figures.records_lost;
        let tracking_error = status.position_m.map_or(0.0, |p| status.reference_m - p);
        let s = &status.schedule;
        let model = status.model.as_ref();
        let values: [(&str, f64); 19] = [
            ("servod_state", f64::from(state_raw)),
            ("servod_fault_code", f64::from(status.fault.code)),
            (
                "servod_position_meters",
                status.position_m.unwrap_or(f64::NAN),
            ),
            ("servod_reference_meters", status.reference_m),
            ("servod_current_amperes", status.current_a),
            ("servod_tracking_error_meters", tracking_error),
            ("servod_tracking_error_rms_meters", status.tracking.rms_m),
            ("servod_schedule_gain_amperes_per_meter", s.gain_a_per_m),
            ("servod_schedule_kv_per_second", s.kv_per_s),
            ("servod_schedule_tv_seconds", s.tv_s),
            ("servod_schedule_dither_momega", s.m_omega),
            ("servod_schedule_kp", s.kp),
            (
                "servod_schedule_supply_pressure_pascals",
                s.supply_pressure_pa,
            ),
            (
                "servod_nodes_pending",
                f64::from(u8::from(status.bus.nodes_pending)),
            ),
            (
                "servod_model_kv_per_second",
                model.map_or(f64::NAN, |m| m.kv_per_s),
            ),
            (
                "servod_model_kv_std_per_second",
                model.map_or(f64::NAN, |m| m.kv_std_per_s),
            ),
            (
                "servod_model_tv_seconds",
                model.and_then(|m| m.tv_s).unwrap_or(f64::NAN),
            ),
            (
                "servod_model_drift",
                f64::from(u8::from(model.is_some_and(|m| m.drifted))),
            ),
            (
                "servod_model_settling",
                f64::from(u8::from(model.is_some_and(|m| m.settling))),
            ),
        ];
        for (name, value) in values {
            if let Some(g) = self.gauges.get(name) {
                g.set(value);
            }
        }
        for (name, value) in status
            .counters
            .named()
            .into_iter()
            .chain([("records_lost", records_lost)])
        {
            self.counter(name).absolute(value);
        }
        for (state, g) in &self.bus_states {
            g.set(if *state == status.bus.state { 1.0 } else { 0.0 });
        }
        for (class, n) in &status.bus.error_counts {
            self.bus_class(class).absolute(*n);
        }
        self.handle.run_upkeep();
    }

    /// Sets each node's heartbeat age (`ages`: node id, s; the NMT master
    /// hears them, so none without `[canopen] manage`).
    pub fn heartbeat_ages(&mut self, ages: &[(u8, f64)]) {
        for &(node, age_s) in ages {
            if !self.heartbeat_ages.contains_key(&node) {
                let role = self
                    .roles
                    .iter()
                    .find(|(n, _)| *n == node)
                    .map_or("other", |(_, r)| *r);
                let g = self.gauge(
                    "servod_node_heartbeat_age_seconds",
                    "Time since the node's last heartbeat (heard by the NMT master, [canopen] manage = true)"
                        .to_string(),
                    &[("node", node.to_string()), ("role", role.to_string())],
                );
                self.heartbeat_ages.insert(node, g);
            }
            self.heartbeat_ages[&node].set(age_s);
        }
    }

    /// The text exposition of every series.
    pub fn render(&self) -> String {
        self.handle.render()
    }

    /// A handle that renders from another task.
    pub fn handle(&self) -> PrometheusHandle {
        self.handle.clone()
    }

    fn counter(&mut self, name: &str) -> &Counter {
        if !self.counters.contains_key(name) {
            let full = format!("servod_{name}_total");
            let help = counter_help(name);
            self.recorder.describe_counter(
                KeyName::from(full.clone()),
                None,
                SharedString::from(help),
            );
            let c = self.register_counter(&full, &[]);
            self.counters.insert(name.to_string(), c);
        }
        &self.counters[name]
    }

    fn bus_class(&mut self, class: &str) -> &Counter {
        if !self.bus_classes.contains_key(class) {
            let name = "servod_bus_error_events_total";
            self.recorder.describe_counter(
                KeyName::from(name),
                None,
                SharedString::from(
                    "Bus events by class of the bus policy (error frames, drops, heartbeats)",
                ),
            );
            let c = self.register_counter(name, &[("class", class.to_string())]);
            self.bus_classes.insert(class.to_string(), c);
        }
        &self.bus_classes[class]
    }

    fn labels(&self, extra: &[(&'static str, String)]) -> Vec<Label> {
        std::iter::once(Label::new("iface", self.iface.clone()))
            .chain(extra.iter().map(|(k, v)| Label::new(*k, v.clone())))
            .collect()
    }

    fn histogram(&self, name: &'static str, help: &'static str) -> Histogram {
        self.recorder
            .describe_histogram(KeyName::from(name), None, SharedString::from(help));
        self.recorder
            .register_histogram(&Key::from_parts(name, self.labels(&[])), &metadata())
    }

    fn describe_gauge(&self, name: &'static str, help: &'static str) {
        self.recorder
            .describe_gauge(KeyName::from(name), None, SharedString::from(help));
    }

    fn gauge(&self, name: &'static str, help: String, extra: &[(&'static str, String)]) -> Gauge {
        self.recorder
            .describe_gauge(KeyName::from(name), None, SharedString::from(help));
        self.register_gauge(name, extra)
    }

    fn register_gauge(&self, name: &'static str, extra: &[(&'static str, String)]) -> Gauge {
        self.recorder
            .register_gauge(&Key::from_parts(name, self.labels(extra)), &metadata())
    }

    fn register_counter(&self, name: &str, extra: &[(&'static str, String)]) -> Counter {
        self.recorder.register_counter(
            &Key::from_parts(name.to_string(), self.labels(extra)),
            &metadata(),
        )
    }
}

fn metadata() -> Metadata<'static> {
    Metadata::new(module_path!(), metrics::Level::INFO, Some(module_path!()))
}

/// The help text of a loop counter (`run::counters`' names).
fn counter_help(name: &str) -> String {
    let what = match name {
        "cycles" => "Control cycles run",
        "frames_received" => "Frames received and parsed",
        "fresh" => "Feedback frames of the current cycle",
        "stale" => "Feedback frames from earlier cycles",
        "repeated" => "Feedback frames repeating the last fresh counter",
        "future" => "Feedback frames with a counter not yet sent",
        "unknown_id" => "Frames with an id outside the protocol",
        "wrong_length" => "Frames of a known id with the wrong length",
        "malformed" => "Frames with out-of-range values, reserved bits, RTR or extended ids",
        "ignored" => "Valid frames the controller does not consume (heartbeats, its own kinds from others)",
        "missing_feedback" => "Cycles that ended without complete feedback",
        "emcy_received" => "EMCYs received from other nodes",
        "overruns" => "Cycles whose deadline was missed",
        "schedules" => "Gain schedules installed",
        "encode_errors" => "Frames that failed to encode (a valve command replaced by the disabled one, others not sent)",
        "bus_errors" => "Error frames received",
        "tx_dropped" => "Frames the interface did not take (ENOBUFS or down)",
        "rx_overflow" => "Frames the kernel dropped from the full receive queue (SO_RXQ_OVFL)",
        "error_frames_lost" => "Error frames the supervisor's ring had no room for (counted in bus_errors, not classified)",
        "records_lost" => "Cycle records the supervisor could not take in time",
        other => return format!("servod loop counter {other}"),
    };
    what.to_string()
}

#[cfg(test)]
mod tests;
