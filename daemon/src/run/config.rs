//! `servod.toml`: the daemon's configuration, with the shared rig file.
//! Every key is documented in `servod.example.toml`; unknown keys and
//! out-of-range values are errors that name the key.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use firmware_model::bus_health::{PolicyConfig, Recover};
use firmware_model::control::config::ControlConfig;
use firmware_model::protocol::NodeIds;
use firmware_model::rig_file::RigFile;
use serde::Deserialize;

use crate::rig_load;
use crate::run::shown;

/// The `[can]` table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CanConfig {
    /// Interface name (overridden by `--iface`).
    pub iface: String,
    /// Bit rate of the bus, bit/s (for the bus-load check); with `fd` the
    /// nominal (arbitration) rate.
    pub bitrate_bps: f64,
    /// CAN FD mode: the control cycle's frames in the FD format with
    /// bit-rate switching, the valve's answer in one `valve_feedback_fd`,
    /// the command as `valve_command_fd` (docs/protocol.md, "CAN FD mode").
    /// Off (classic CAN) by default.
    pub fd: bool,
    /// The FD data-phase bit rate, bit/s; set exactly when `fd` is on.
    pub data_bitrate_bps: Option<f64>,
    /// Highest acceptable worst-case bus load, fraction (0, 1].
    pub bus_load_limit: f64,
    /// What clears a bus-off fault once the bus is on again
    /// (docs/reliability.md).
    pub recover: CanRecover,
    /// Frames in a row the interface does not take (ENOBUFS) that fault
    /// the loop, >= 1.
    pub tx_drop_fault_count: u32,
}

/// `can.recover`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum CanRecover {
    /// An operator reset (the default).
    #[default]
    Reset,
    /// By itself, once every node is configured again.
    Auto,
}

impl Default for CanConfig {
    fn default() -> Self {
        let policy = PolicyConfig::DEFAULT;
        CanConfig {
            iface: "can0".into(),
            bitrate_bps: 1_000_000.0,
            fd: false,
            data_bitrate_bps: None,
            bus_load_limit: 0.7,
            recover: CanRecover::Reset,
            tx_drop_fault_count: policy.tx_drop_fault_count,
        }
    }
}

impl CanConfig {
    /// The bus-health policy's settings.
    pub fn policy(&self) -> PolicyConfig {
        PolicyConfig {
            recover: match self.recover {
                CanRecover::Reset => Recover::Reset,
                CanRecover::Auto => Recover::Auto,
            },
            tx_drop_fault_count: self.tx_drop_fault_count,
        }
    }
}

/// The `[realtime]` table.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// SCHED_FIFO priority 1..=99; 0 = the normal scheduler.
    pub priority: i32,
    /// CPU to pin the loop thread to (none: not pinned).
    pub cpu: Option<usize>,
    /// Lock all memory (`mlockall`).
    pub lock_memory: bool,
    /// Receive window, fraction of the period.
    pub receive_deadline_fraction: f64,
    /// CPU wake-up latency held at `/dev/cpu_dma_latency` for the run, µs
    /// (0..=10_000_000; 0, the default, as cyclictest: no idle state with
    /// an exit latency); -1 leaves the file alone.
    pub cpu_dma_latency_us: i64,
}

/// Largest `realtime.cpu_dma_latency_us`, µs (10 s: beyond any idle
/// state's exit latency, i.e. no constraint).
pub const MAX_CPU_DMA_LATENCY_US: i64 = 10_000_000;

impl RealtimeConfig {
    /// The latency request to hold, µs; none for -1.
    pub fn cpu_dma_latency_request_us(&self) -> Option<u32> {
        u32::try_from(self.cpu_dma_latency_us).ok()
    }
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        RealtimeConfig {
            priority: 80,
            cpu: None,
            lock_memory: true,
            receive_deadline_fraction: 0.6,
            cpu_dma_latency_us: 0,
        }
    }
}

/// The whole file.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ServodConfig {
    /// Path of the shared rig file, relative to this file (none: Fig. 11).
    pub rig: Option<PathBuf>,
    /// The bus.
    pub can: CanConfig,
    /// CANopen node ids.
    pub nodes: NodeIds,
    /// The loop thread.
    pub realtime: RealtimeConfig,
    /// The controller.
    pub control: ControlConfig,
    /// The NMT master (boot, configuration, heartbeats of the nodes).
    pub canopen: crate::canopen::config::CanopenConfig,
    /// The control socket.
    pub control_socket: ControlSocketConfig,
    /// The Prometheus endpoint.
    pub metrics: MetricsConfig,
    /// The online model estimate.
    pub model_tracking: ModelTrackingConfig,
}

/// The `[model_tracking]` table: the online estimate of K_v and T_v
/// (`firmware_model::control::tracking`), run by the supervisor on the
/// loop's records.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelTrackingConfig {
    /// Estimate at all.
    pub enabled: bool,
    /// Memory of the forgetting, s (0.05..=600).
    pub memory_s: f64,
    /// Filtered piston speed below which a cycle teaches nothing, m/s
    /// (0..=1).
    pub min_velocity_m_s: f64,
    /// Relative difference from the schedule's K_v (or resolved T_v) that
    /// counts as drift: a warning, and a new schedule with `reschedule`
    /// ((0, 10]).
    pub drift_fraction: f64,
    /// Samples before the estimate is compared with the schedule (>= 10).
    pub min_samples: u64,
    /// On drift, a new schedule from the estimate (the gains chosen for
    /// the estimated K_v, T_v as for the model's).
    pub reschedule: bool,
}

impl Default for ModelTrackingConfig {
    fn default() -> Self {
        ModelTrackingConfig {
            enabled: true,
            memory_s: 2.0,
            min_velocity_m_s: 1e-5,
            drift_fraction: 0.25,
            min_samples: 1000,
            reschedule: false,
        }
    }
}

impl ModelTrackingConfig {
    fn validate(&self) -> Result<()> {
        let t = self;
        for (key, value, lo, hi) in [
            ("model_tracking.memory_s", t.memory_s, 0.05, 600.0),
            (
                "model_tracking.min_velocity_m_s",
                t.min_velocity_m_s,
                0.0,
                1.0,
            ),
        ] {
            if !(value.is_finite() && (lo..=hi).contains(&value)) {
                bail!(
                    "`{key}` = {} is out of range: must be in [{lo}, {hi}]",
                    shown(value)
                );
            }
        }
        if !(t.drift_fraction.is_finite() && t.drift_fraction > 0.0 && t.drift_fraction <= 10.0) {
            bail!(
                "`model_tracking.drift_fraction` = {} is out of range: must be in (0, 10]",
                shown(t.drift_fraction)
            );
        }
        if t.min_samples < 10 {
            bail!(
                "`model_tracking.min_samples` = {} is out of range: at least 10",
                t.min_samples
            );
        }
        Ok(())
    }
}

/// The `[metrics]` table.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct MetricsConfig {
    /// Serve `/metrics` at this `ADDR:PORT` (`--metrics-listen`
    /// overrides); none: no endpoint.
    pub listen: Option<std::net::SocketAddr>,
}

/// The `[control_socket]` table.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ControlSocketConfig {
    /// Where to serve it (`--control-socket` overrides); none: no socket.
    pub path: Option<PathBuf>,
}

/// Configuration and rig, validated.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The file's contents (or defaults).
    pub config: ServodConfig,
    /// The rig.
    pub rig: RigFile,
    /// Where the config came from (for reloads).
    pub path: Option<PathBuf>,
    /// The `--rig` given at start, which a reload keeps.
    pub rig_override: Option<PathBuf>,
}

impl ServodConfig {
    /// Checks every key.
    pub fn validate(&self) -> Result<()> {
        self.control.validate()?;
        self.model_tracking.validate()?;
        self.nodes.validate()?;
        self.canopen
            .plans(self.nodes.valve(), self.nodes.sensor())?;
        let rt = &self.realtime;
        if !(0..=99).contains(&rt.priority) {
            bail!(
                "`realtime.priority` = {} is out of range: must be 0 (normal scheduler) or 1..=99",
                rt.priority
            );
        }
        if !(rt.receive_deadline_fraction > 0.0 && rt.receive_deadline_fraction < 1.0) {
            bail!(
                "`realtime.receive_deadline_fraction` = {} is out of range: must be in (0, 1)",
                shown(rt.receive_deadline_fraction)
            );
        }
        if !(rt.cpu_dma_latency_us == -1
            || (0..=MAX_CPU_DMA_LATENCY_US).contains(&rt.cpu_dma_latency_us))
        {
            bail!(
                "`realtime.cpu_dma_latency_us` = {} is out of range: must be 0..={MAX_CPU_DMA_LATENCY_US} \
                 (µs held at /dev/cpu_dma_latency) or -1 (leave it alone)",
                rt.cpu_dma_latency_us
            );
        }
        if let Some(cpu) = rt.cpu {
            check_cpu("`realtime.cpu`", cpu)?;
        }
        check_iface_name(&self.can.iface).context("`can.iface`")?;
        if self
            .control_socket
            .path
            .as_ref()
            .is_some_and(|p| p.as_os_str().is_empty())
        {
            bail!("`control_socket.path` is empty: leave the key out for no socket");
        }
        let bitrate = self.can.bitrate_bps;
        if !(MIN_BITRATE_BPS..=MAX_BITRATE_BPS).contains(&bitrate) {
            bail!(
                "`can.bitrate_bps` = {} is out of range: classic CAN runs at \
                 {MIN_BITRATE_BPS} to {MAX_BITRATE_BPS} bit/s (ISO 11898)",
                shown(bitrate)
            );
        }
        match (self.can.fd, self.can.data_bitrate_bps) {
            (false, None) => {}
            (false, Some(d)) => bail!(
                "`can.data_bitrate_bps` = {} is set but `can.fd` is false: the data rate is CAN FD's; \
                 set `can.fd = true` or leave the key out",
                shown(d)
            ),
            (true, None) => bail!(
                "`can.fd = true` needs `can.data_bitrate_bps`, the data-phase bit rate \
                 ({} to {MAX_DATA_BITRATE_BPS} bit/s, e.g. 5000000.0)",
                shown(bitrate)
            ),
            (true, Some(d)) => {
                if !(d >= bitrate && d <= MAX_DATA_BITRATE_BPS) {
                    bail!(
                        "`can.data_bitrate_bps` = {} is out of range: CAN FD's data phase runs at \
                         the nominal `can.bitrate_bps` ({}) up to {MAX_DATA_BITRATE_BPS} bit/s (ISO 11898-1:2015)",
                        shown(d),
                        shown(bitrate)
                    );
                }
            }
        }
        if !(self.can.bus_load_limit > 0.0 && self.can.bus_load_limit <= 1.0) {
            bail!(
                "`can.bus_load_limit` = {} is out of range: must be in (0, 1]",
                shown(self.can.bus_load_limit)
            );
        }
        if self.can.tx_drop_fault_count == 0 {
            bail!("`can.tx_drop_fault_count` = 0 is out of range: at least 1 (drops in a row that fault the loop)");
        }
        let c = &self.control;
        for (key, value, most, why) in [
            (
                "control.damping_ratio",
                c.damping_ratio,
                10.0,
                "beyond that the gain is too small to move the actuator",
            ),
            (
                "control.delay_phase_budget_rad",
                c.delay_phase_budget_rad,
                std::f64::consts::FRAC_PI_2,
                "pi/2: the delay would take all of the loop's phase margin",
            ),
            (
                "control.delay_cycles",
                c.delay_cycles,
                100.0,
                "a feedback this late leaves no usable gain",
            ),
            (
                "control.ramp_down_s",
                c.ramp_down_s,
                60.0,
                "a stop must not take longer than a minute",
            ),
            (
                "control.supply_drift_fraction",
                c.supply_drift_fraction,
                1.0,
                "the pressure cannot drift by more than all of it",
            ),
        ] {
            // Finite and > 0 (or >= 0) is checked by ControlConfig::validate.
            if value > most {
                bail!(
                    "`{key}` = {} is out of range: at most {most} ({why})",
                    shown(value)
                );
            }
        }
        if c.overrun_fault_count > c.overrun_window_cycles {
            bail!(
                "`control.overrun_fault_count` = {} is more than `control.overrun_window_cycles` = {}: \
                 overruns could never make a fault; at most the window",
                c.overrun_fault_count,
                c.overrun_window_cycles
            );
        }
        if self.control.current_limit_a > 1.0 {
            bail!(
                "`control.current_limit_a` = {} is out of range: the protocol carries at most 1 A",
                shown(self.control.current_limit_a)
            );
        }
        Ok(())
    }
}

/// The slowest and fastest classic CAN bit rates, bit/s (and the range of
/// CAN FD's nominal rate).
const MIN_BITRATE_BPS: f64 = 1e3;
const MAX_BITRATE_BPS: f64 = 1e6;
/// The fastest CAN FD data-phase rate, bit/s (what ISO 11898-2:2016
/// transceivers with SIC are specified for).
const MAX_DATA_BITRATE_BPS: f64 = 8e6;
/// Longest interface name Linux takes (IFNAMSIZ − 1).
const MAX_IFACE_NAME: usize = 15;
/// Where Linux lists the CPUs present, e.g. `0-3`.
const CPUS_PRESENT: &str = "/sys/devices/system/cpu/present";

/// Checks a CAN interface name as Linux would take it (1..=15 bytes, no
/// `/`, no whitespace); returns it.
pub fn check_iface_name(name: &str) -> Result<String> {
    if name.is_empty() {
        bail!("the interface name is empty (e.g. can0, vcan0)");
    }
    if name.len() > MAX_IFACE_NAME {
        bail!(
            "interface name '{name}' has {} bytes: Linux names have at most {MAX_IFACE_NAME} (IFNAMSIZ)",
            name.len()
        );
    }
    if name.contains('/') || name.contains(char::is_whitespace) || name == "." || name == ".." {
        bail!("interface name '{name}' is not one Linux allows (no '/', no spaces)");
    }
    Ok(name.to_string())
}

/// Parses a Linux CPU list (`0-3,6`) into inclusive ranges.
fn parse_cpu_list(text: &str) -> Option<Vec<(usize, usize)>> {
    text.trim()
        .split(',')
        .map(|part| match part.split_once('-') {
            Some((a, b)) => Some((a.parse().ok()?, b.parse().ok()?)),
            None => part.parse().ok().map(|c| (c, c)),
        })
        .collect()
}

/// A CPU to pin to (`what` names the key or flag) must be one of this
/// machine's (when it says which).
pub fn check_cpu(what: &str, cpu: usize) -> Result<()> {
    let Some(present) = std::fs::read_to_string(CPUS_PRESENT)
        .ok()
        .and_then(|t| parse_cpu_list(&t).map(|ranges| (t, ranges)))
    else {
        return Ok(());
    };
    let (text, ranges) = present;
    if !ranges.iter().any(|&(a, b)| (a..=b).contains(&cpu)) {
        bail!(
            "{what} = {cpu} is not a CPU of this machine: it has CPUs {} ({CPUS_PRESENT})",
            text.trim()
        );
    }
    Ok(())
}

/// What the config and the rig must agree on: a position limit inside the
/// piston's end stops (beyond them the piston stops first and the limit
/// could never trip).
fn check_against_rig(config: &ServodConfig, rig: &RigFile) -> Result<()> {
    let limit = config.control.position_limit_m;
    let stroke = rig.plant.piston_stroke_m;
    if limit >= stroke {
        bail!(
            "`control.position_limit_m` = {} is out of range: must be below the rig's \
             `plant.piston_stroke_m` = {stroke} m (the end stops), or it can never trip",
            shown(limit)
        );
    }
    Ok(())
}

/// Parses config text (the rig path is resolved against `base`).
pub fn parse(
    text: &str,
    base: Option<&Path>,
    rig_override: Option<&Path>,
) -> Result<(ServodConfig, RigFile)> {
    let config: ServodConfig =
        toml::from_str(text).map_err(|e| anyhow::anyhow!("{}", e.to_string().trim_end()))?;
    config.validate()?;
    let rig_path = rig_override.map(Path::to_path_buf).or_else(|| {
        config.rig.as_ref().map(|p| {
            base.and_then(Path::parent)
                .map_or(p.clone(), |dir| dir.join(p))
        })
    });
    let rig = rig_load::load(rig_path.as_deref())?;
    check_against_rig(&config, &rig)?;
    Ok((config, rig))
}

/// Loads `--config` (or the defaults) and the rig.
pub fn load(path: Option<&Path>, rig_override: Option<&Path>) -> Result<Loaded> {
    let (config, rig) = match path {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading config {}", p.display()))?;
            parse(&text, Some(p), rig_override)
                .with_context(|| format!("in config {}", p.display()))?
        }
        None => {
            let config = ServodConfig::default();
            config.validate()?;
            let rig = rig_load::load(rig_override)?;
            check_against_rig(&config, &rig)?;
            (config, rig)
        }
    };
    Ok(Loaded {
        config,
        rig,
        path: path.map(Path::to_path_buf),
        rig_override: rig_override.map(Path::to_path_buf),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_lists_parse_as_linux_writes_them() {
        assert_eq!(parse_cpu_list("0-3,6\n"), Some(vec![(0, 3), (6, 6)]));
        assert_eq!(parse_cpu_list("0"), Some(vec![(0, 0)]));
        assert_eq!(parse_cpu_list("a-b"), None);
    }

    #[test]
    fn the_example_file_is_valid_and_equals_the_defaults() {
        let text = include_str!("../../../servod.example.toml");
        let (config, rig) = parse(text, None, None).unwrap();
        let mut expected = ServodConfig::default();
        expected.can.iface = "vcan0".into();
        assert_eq!(config, expected);
        assert_eq!(rig, RigFile::FIG11);
    }

    #[test]
    fn the_latency_request_is_0_by_default_and_minus_1_holds_none() {
        let request = |text: &str| {
            let (config, _) = parse(text, None, None).unwrap();
            config.realtime.cpu_dma_latency_request_us()
        };
        assert_eq!(request(""), Some(0));
        assert_eq!(request("[realtime]\ncpu_dma_latency_us = -1\n"), None);
        assert_eq!(
            request("[realtime]\ncpu_dma_latency_us = 10000000\n"),
            Some(10_000_000)
        );
    }

    #[test]
    fn errors_name_the_key() {
        let cases = [
            ("[control]\nloop_hz = -5\n", "control.loop_hz"),
            ("[control]\nloop_hzz = 5\n", "loop_hzz"),
            ("[realtime]\npriority = 120\n", "realtime.priority"),
            (
                "[realtime]\ncpu_dma_latency_us = -2\n",
                "`realtime.cpu_dma_latency_us` = -2",
            ),
            (
                "[realtime]\ncpu_dma_latency_us = 10000001\n",
                "`realtime.cpu_dma_latency_us` = 10000001",
            ),
            (
                "[control.dither]\nfrequency_hz = 300\n",
                "control.dither.frequency_hz",
            ),
            ("[can]\nbitrate_bps = 1e9\n", "`can.bitrate_bps` = 1e9"),
            (
                "[can]\ntx_drop_fault_count = 0\n",
                "`can.tx_drop_fault_count` = 0",
            ),
            ("[can]\nrecover = \"never\"\n", "expected `reset` or `auto`"),
            ("[control\n", "expected"),
            (
                "[control]\ndelay_cycles = 1e300\n",
                "`control.delay_cycles` = 1e300",
            ),
            (
                "[control]\nposition_limit_m = 0.06\n",
                "plant.piston_stroke_m",
            ),
        ];
        for (text, needle) in cases {
            let e = format!("{:#}", parse(text, None, None).unwrap_err());
            assert!(e.contains(needle), "{text:?}: {e}");
        }
    }
}
