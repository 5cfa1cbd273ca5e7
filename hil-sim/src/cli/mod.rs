//! The command line (clap derive; `--help` is generated from these doc
//! comments).

use std::path::PathBuf;

use clap::{Args, CommandFactory, FromArgMatches, Parser, Subcommand, ValueEnum};
use firmware_model::plant::Fidelity;
use hil_sim::fault_config::{
    Babble, ErrorFrameKind, ErrorInjection, FaultConfig, HeartbeatSilence, NodeReset, RigChange,
    SilentNodes,
};

mod values;

use values::*;
pub use values::{shown, MAX_DURATION_S, MAX_SYNC_PERIOD_US, MAX_WAIT_MS};

const ABOUT: &str = "The two-stage servo valve and actuator of Sawamura & Hanafusa's Fig. 11 \
as CANopen nodes on SocketCAN, for hardware-in-the-loop tests of a controller";

const LONG_ABOUT: &str = "\
The two-stage servo valve and actuator of Sawamura & Hanafusa (1961), Fig. 11, as CANopen
nodes on SocketCAN, for hardware-in-the-loop tests of a controller (servod).

Without a subcommand hil-sim plays the valve (node 0x10) and the position sensor (0x20) on
--iface: it answers every SYNC (0x080) with valve_status, actuator_position and
valve_pressures sampled at that SYNC (with its counter), applies each valve_command when it
arrives, sends a boot-up message and then heartbeats every 100 ms, and puts the valve in
FAULT (spool to centre, EMCY 0x8130) when the commands stop for --command-timeout-ms while
enabled. Frames of the wrong length or with unknown ids are counted and ignored.

Faults (drop, delay, noise, stuck sensor, silence, corrupted frames, an error frame) come
from the rig file's [faults] section and the fault options below, which override it.

Examples:
  hil-sim --iface vcan0                              # real time, Fig. 11 rig
  hil-sim --iface vcan0 --clock sync --record run.csv
  hil-sim --iface vcan0 --silent-after-s 5 --silent-nodes sensor
  hil-sim experiment frequency-response --m-omega 0.1,0.3,1,3,10,20 --json
  hil-sim bench

Logs go to stderr (RUST_LOG=debug for more). See docs/hil-sim.md.";

/// hil-sim: see `hil-sim --help`.
#[derive(Debug, Parser)]
#[command(
    name = "hil-sim",
    version,
    about = ABOUT,
    long_about = LONG_ABOUT,
    subcommand_negates_reqs = true,
    args_conflicts_with_subcommands = true
)]
pub struct Cli {
    /// Run the nodes on a CAN interface (when no subcommand is given).
    #[command(flatten)]
    pub run: RunArgs,
    /// Offline commands (no CAN).
    #[command(subcommand)]
    pub command: Option<Command>,
}

impl Cli {
    /// `Cli::parse()`, except that every option taking a value accepts one
    /// that starts with `-` and looks like a number (`--valve-node -1`),
    /// so that its parser says what range is allowed instead of clap's
    /// "unexpected argument '-1' found".
    pub fn parse_args() -> Cli {
        let matches =
            hil_sim::negative_numbers::allow_negative_numbers(Cli::command()).get_matches();
        Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit())
    }
}

/// Offline commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Experiments on the simulated rig, without CAN.
    Experiment {
        /// Which experiment.
        #[command(subcommand)]
        which: Experiment,
    },
    /// Benchmark: simulated seconds per wall-clock second with --clock sync.
    ///
    /// Runs the nodes in process (no CAN) with a SYNC and a valve_command
    /// every SYNC period, the valve ACTIVE, and prints how many simulated
    /// seconds pass per second of wall time, for each fidelity and two
    /// currents: a ±1.5 × rated sine at 20 Hz (the spool crosses centre and
    /// hits the stoppers) and a tiny one that keeps the spool within
    /// ±0.5 µm of centre (a position loop at rest, the `paper` model's
    /// stiffest regime); also the plant alone. Each case runs --repeat
    /// times, the runs of all cases alternated, and reports its least time;
    /// below the table, the slowest case's cost per cycle over the
    /// fastest's. Build with --release for meaningful figures.
    Bench(BenchArgs),
}

/// Experiments.
#[derive(Debug, Subcommand)]
pub enum Experiment {
    /// The paper's Fig. 12: gain of the piston velocity's fundamental versus mΩ.
    ///
    /// At each mΩ the spool moves as the optimal trapezoid (height y_m = the
    /// spool stroke, y0 = y_m / 0.962617) at the frequency of that mΩ; the
    /// fundamental of the simulated piston velocity, normalized by the
    /// velocity scale of Eq. 2, is printed beside firmware-model's analytic
    /// trapezoid-method gain. Progress goes to stderr (a bar as well on a
    /// terminal). A point may take at most 1e9 plant steps (about a
    /// minute): mΩ from about 1e-4 to 1e5 with the defaults.
    FrequencyResponse(FrequencyResponseArgs),
}

/// `hil-sim experiment frequency-response`.
#[derive(Debug, Args)]
pub struct FrequencyResponseArgs {
    /// Normalized frequencies mΩ (Eq. 26), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "0.1,0.3,1,3,10,20", value_parser = positive)]
    pub m_omega: Vec<f64>,
    /// Rig file (TOML); default: the paper's Fig. 11 rig.
    #[arg(long, value_name = "FILE")]
    pub rig: Option<PathBuf>,
    /// Plant fidelity; default: the rig file's (paper).
    #[arg(long, value_enum)]
    pub fidelity: Option<FidelityArg>,
    /// How the spool is moved: the plant's spool override (the trapezoid
    /// exactly) or a rectangular current pulse train through the pilot
    /// stage (Sec. 6; the pilot pressure is set so that the slew limit makes
    /// the trapezoid's sides).
    #[arg(long, value_enum, default_value_t = DriveArg::Override)]
    pub drive: DriveArg,
    /// Whole periods to settle before measuring (at least 0.1 s is settled
    /// in any case).
    #[arg(long, default_value_t = 2, value_parser = whole_in::<u32>(0, 100_000))]
    pub settle_periods: u32,
    /// Whole periods measured.
    #[arg(long, default_value_t = 4, value_parser = whole_in::<u32>(1, 100_000))]
    pub measure_periods: u32,
    /// Velocity samples per period.
    #[arg(long, default_value_t = 2400, value_parser = whole_in::<usize>(12, 10_000_000))]
    pub samples_per_period: usize,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// No progress on stderr.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `hil-sim bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Rig file (TOML); default: the paper's Fig. 11 rig.
    #[arg(long, value_name = "FILE")]
    pub rig: Option<PathBuf>,
    /// Simulated seconds per fidelity and drive (at most 1e8 SYNC
    /// periods).
    #[arg(long, value_name = "S", default_value_t = 10.0, value_parser = positive)]
    pub sim_seconds: f64,
    /// SYNC period, µs (1..=1000000).
    #[arg(long, value_name = "US", default_value_t = 1000, value_parser = whole_in::<u64>(1, MAX_SYNC_PERIOD_US))]
    pub sync_period_us: u64,
    /// Runs of each case (1..=100), alternated across the cases; each
    /// figure is the case's least time, so that a burst of other work on
    /// the machine lands in one run and not in the figure.
    #[arg(long, value_name = "N", default_value_t = 5, value_parser = whole_in::<u32>(1, 100))]
    pub repeat: u32,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Running the nodes on a CAN interface.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// CAN interface to run on (vcan0, can0, …).
    #[arg(long, value_name = "IFACE", required = true)]
    pub iface: Option<String>,
    /// Rig file (TOML: [hydraulics], optional [pilot], [plant], [sensors],
    /// [faults]); default: the paper's Fig. 11 rig.
    #[arg(long, value_name = "FILE")]
    pub rig: Option<PathBuf>,
    /// Valve node id (1..=127, decimal or 0x hex).
    #[arg(long, value_name = "N", value_parser = parse_node_id, default_value = "0x10")]
    pub valve_node: u8,
    /// Position sensor node id.
    #[arg(long, value_name = "N", value_parser = parse_node_id, default_value = "0x20")]
    pub sensor_node: u8,
    /// Controller node id (the SYNC producer).
    #[arg(long, value_name = "N", value_parser = parse_node_id, default_value = "0x01")]
    pub controller_node: u8,
    /// What advances the plant: `wall` steps it to the monotonic time of
    /// each event (real time, what a controller under test should see);
    /// `sync` advances it by --sync-period-us at each SYNC and never
    /// otherwise (deterministic; runs as fast as the SYNCs come).
    #[arg(long, value_enum, default_value_t = ClockArg::Wall)]
    pub clock: ClockArg,
    /// Nominal SYNC period for --clock sync, µs (1..=1000000).
    #[arg(long, value_name = "US", default_value_t = 1000, value_parser = whole_in::<u64>(1, MAX_SYNC_PERIOD_US))]
    pub sync_period_us: u64,
    /// Receive timeout: an enabled valve without a valve_command for this
    /// long goes to FAULT (spool to centre, EMCY 0x8130). With --clock sync
    /// it counts SYNC periods: round(timeout / period) of them.
    #[arg(long, value_name = "MS", default_value_t = 20.0, value_parser = positive_up_to(MAX_WAIT_MS))]
    pub command_timeout_ms: f64,
    /// How a timeout FAULT is cleared: `command` = a rising edge of the
    /// control word's reset bit R (CiA 408); `auto` = the next command.
    #[arg(long, value_enum, default_value_t = FaultResetArg::Command)]
    pub fault_reset: FaultResetArg,
    /// After the boot-up messages: `pre-operational` (the default) = they
    /// wait, SDO only, for an NMT start, as CiA 301 devices do (servod,
    /// whose `[canopen] manage` is on by default, or any CANopen master);
    /// `auto-start` = both nodes enter NMT operational at once (for a
    /// controller that is no NMT master). After an NMT reset they always
    /// wait.
    #[arg(long, value_enum, default_value_t = NmtArg::PreOperational)]
    pub nmt: NmtArg,
    /// CAN FD mode, as servod's `can.fd = true`: the valve's answer to a
    /// SYNC in one `valve_feedback_fd` frame and `actuator_position`, both
    /// in the FD format with bit-rate switching (heartbeats, EMCY and SDO
    /// stay classic), its command taken as `valve_command_fd`. The interface's MTU must be 72
    /// (`ip link set IFACE mtu 72` on a vcan).
    #[arg(long)]
    pub fd: bool,
    /// Heartbeat producer time of both nodes, ms (wall time; 1..=65535,
    /// CiA 301's 16-bit producer heartbeat time).
    #[arg(long, value_name = "MS", default_value_t = 100, value_parser = whole_in::<u64>(1, 65_535))]
    pub heartbeat_ms: u64,
    /// Plant fidelity; default: the rig file's (paper).
    #[arg(long, value_enum)]
    pub fidelity: Option<FidelityArg>,
    /// Write the simulated state at each SYNC to this CSV file.
    #[arg(long, value_name = "FILE.csv")]
    pub record: Option<PathBuf>,
    /// Stop after this many seconds of wall time (default: run until
    /// SIGINT or SIGTERM).
    #[arg(long, value_name = "S", value_parser = non_negative_up_to(MAX_DURATION_S))]
    pub duration_s: Option<f64>,
    /// Fault injection.
    #[command(flatten)]
    pub faults: FaultArgs,
}

/// Fault options; each overrides the same key of the rig file's [faults].
#[derive(Debug, Args)]
#[command(
    next_help_heading = "Fault injection (override the rig file's [faults]; times are simulated seconds)"
)]
pub struct FaultArgs {
    /// Seed of the drop, corruption and noise draws.
    #[arg(long, value_name = "N", value_parser = whole_in::<u64>(0, u64::MAX))]
    pub fault_seed: Option<u64>,
    /// When drop, delay, noise and corruption start, s.
    #[arg(long, value_name = "S", value_parser = non_negative)]
    pub faults_after_s: Option<f64>,
    /// Fraction of feedback frames (valve_status, actuator_position,
    /// valve_pressures) to drop, 0..=1.
    #[arg(long, value_name = "F", value_parser = fraction)]
    pub drop_fraction: Option<f64>,
    /// Hold feedback frames back by this much wall time, ms.
    #[arg(long, value_name = "MS", value_parser = non_negative_up_to(MAX_WAIT_MS))]
    pub delay_ms: Option<f64>,
    /// Extra Gaussian noise on the reported actuator position, m (std).
    #[arg(long, value_name = "M", value_parser = non_negative)]
    pub position_noise_std_m: Option<f64>,
    /// Extra Gaussian noise on the reported spool position, m (std).
    #[arg(long, value_name = "M", value_parser = non_negative)]
    pub spool_noise_std_m: Option<f64>,
    /// Extra Gaussian noise on each reported pressure, Pa (std).
    #[arg(long, value_name = "PA", value_parser = non_negative)]
    pub pressure_noise_std_pa: Option<f64>,
    /// Fraction of feedback frames replaced by malformed ones (wrong length
    /// or a value the codec rejects), 0..=1.
    #[arg(long, value_name = "F", value_parser = fraction)]
    pub corrupt_fraction: Option<f64>,
    /// Freeze the position sensor at this time: it keeps reporting the last
    /// position it read.
    #[arg(long, value_name = "S", value_parser = non_negative)]
    pub freeze_position_after_s: Option<f64>,
    /// Nodes stop sending anything (heartbeats included) at this time.
    #[arg(long, value_name = "S", value_parser = non_negative)]
    pub silent_after_s: Option<f64>,
    /// Which nodes fall silent.
    #[arg(long, value_enum)]
    pub silent_nodes: Option<SilentNodesArg>,
    /// Send one CAN error frame at this time (an EMCY instead where the
    /// interface refuses error frames).
    #[arg(long, value_name = "S", value_parser = non_negative)]
    pub error_frame_at_s: Option<f64>,
    /// What the error frame of --error-frame-at-s reports (a class of
    /// --error-frame).
    #[arg(long, value_name = "KIND", value_parser = parse_error_frame_kind)]
    pub error_frame_kind: Option<ErrorFrameKind>,
    /// Inject a CAN error frame, as the kernel reports it, at simulated
    /// time S: KIND[:DETAIL]@S, repeatable. KIND: warning, error-passive,
    /// error-active, bus-off, restarted, no-ack, protocol, lost-arbitration,
    /// tx-timeout, rx-overflow, tx-overflow. DETAIL: protocol's location
    /// (e.g. protocol:0x0a@2), lost-arbitration's bit, or the transmit
    /// error counter of warning, error-passive and bus-off. Added to the
    /// rig file's [[faults.error_frames]].
    #[arg(long, value_name = "KIND@S", value_parser = parse_error_injection)]
    pub error_frame: Vec<ErrorInjection>,
    /// One node's heartbeats stop at this simulated time (its other frames
    /// keep coming): NODE@S, NODE = sensor, valve or all.
    #[arg(long, value_name = "NODE@S", value_parser = parse_heartbeat_silence)]
    pub heartbeat_silence: Option<HeartbeatSilence>,
    /// A node resets at this simulated time, as a device whose supply
    /// dipped (boot-up message, pre-operational, power-on values): NODE@S,
    /// NODE = valve, sensor or all; repeatable. Added to the rig file's
    /// [[faults.node_resets]].
    #[arg(long, value_name = "NODE@S", value_parser = parse_node_reset)]
    pub node_reset: Vec<NodeReset>,
    /// The rig itself changes at this simulated time, the plant keeping
    /// its motion: KEY=VALUE@S, KEY = load_mass_kg (kg) or
    /// supply_pressure_pa (Pa), e.g. load_mass_kg=40@3; repeatable. Added
    /// to the rig file's [[faults.rig_changes]] (what servod's
    /// [model_tracking] follows).
    #[arg(long, value_name = "KEY=VALUE@S", value_parser = parse_rig_change)]
    pub rig_change: Vec<RigChange>,
    /// A babbling node: a flood of 8-byte frames with a high-priority id
    /// making this bus load (fraction of the bit time, (0, 1]) from
    /// simulated time S for D seconds of wall time: LOAD@S[:D] (default D
    /// 1 s); see also --babble-id, --babble-max-frames, --babble-bitrate-bps.
    #[arg(long, value_name = "LOAD@S[:D]", value_parser = parse_babble)]
    pub babble: Option<Babble>,
    /// The babbler's 11-bit id (default 0x001).
    #[arg(long, value_name = "ID", value_parser = parse_babble_id, requires = "babble")]
    pub babble_id: Option<u16>,
    /// The most frames the babbler sends (default 100000).
    #[arg(long, value_name = "N", value_parser = whole_in::<u64>(1, Babble::MAX_FRAMES), requires = "babble")]
    pub babble_max_frames: Option<u64>,
    /// The bus's bit rate the babbler's load is computed for (default 1000000).
    #[arg(long, value_name = "BPS", value_parser = whole_in::<u32>(1, 8_000_000), requires = "babble")]
    pub babble_bitrate_bps: Option<u32>,
}

impl FaultArgs {
    /// `base` (the rig file's section) with the options given here.
    pub fn apply(&self, mut base: FaultConfig) -> FaultConfig {
        if let Some(v) = self.fault_seed {
            base.seed = v;
        }
        if let Some(v) = self.faults_after_s {
            base.after_s = v;
        }
        if let Some(v) = self.drop_fraction {
            base.drop_fraction = v;
        }
        if let Some(v) = self.delay_ms {
            base.delay_s = v * 1e-3;
        }
        if let Some(v) = self.position_noise_std_m {
            base.position_noise_std_m = v;
        }
        if let Some(v) = self.spool_noise_std_m {
            base.spool_noise_std_m = v;
        }
        if let Some(v) = self.pressure_noise_std_pa {
            base.pressure_noise_std_pa = v;
        }
        if let Some(v) = self.corrupt_fraction {
            base.corrupt_fraction = v;
        }
        if let Some(v) = self.freeze_position_after_s {
            base.freeze_position_after_s = Some(v);
        }
        if let Some(v) = self.silent_after_s {
            base.silent_after_s = Some(v);
        }
        if let Some(v) = self.silent_nodes {
            base.silent_nodes = v.into();
        }
        if let Some(v) = self.error_frame_at_s {
            base.error_frame_at_s = Some(v);
        }
        if let Some(v) = self.error_frame_kind {
            base.error_frame_kind = v;
        }
        base.error_frames.extend(self.error_frame.iter().copied());
        if let Some(v) = self.heartbeat_silence {
            base.heartbeat_silence = Some(v);
        }
        base.node_resets.extend(self.node_reset.iter().copied());
        base.rig_changes.extend(self.rig_change.iter().copied());
        if let Some(mut b) = self.babble {
            if let Some(id) = self.babble_id {
                b.id = id;
            }
            if let Some(n) = self.babble_max_frames {
                b.max_frames = n;
            }
            if let Some(bps) = self.babble_bitrate_bps {
                b.bitrate_bps = bps;
            }
            base.babble = Some(b);
        }
        base
    }
}

/// `--clock`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ClockArg {
    /// Physics in real time.
    Wall,
    /// Each SYNC advances the plant by the nominal period.
    Sync,
}

/// `--fault-reset`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FaultResetArg {
    /// Rising edge of the control word's reset bit.
    Command,
    /// The next valid command.
    Auto,
}

/// `--nmt`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum NmtArg {
    /// Operational right after the boot-up.
    AutoStart,
    /// Pre-operational until an NMT start.
    PreOperational,
}

/// `--fidelity`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FidelityArg {
    /// Incompressible oil, exactly Eq. 1 / Eq. 43.
    Paper,
    /// Chamber pressures, bulk modulus, leakage, stiction.
    Compressible,
}

impl From<FidelityArg> for Fidelity {
    fn from(f: FidelityArg) -> Fidelity {
        match f {
            FidelityArg::Paper => Fidelity::Paper,
            FidelityArg::Compressible => Fidelity::Compressible,
        }
    }
}

/// `--drive`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DriveArg {
    /// The plant's spool override.
    Override,
    /// A rectangular current pulse train through the pilot.
    Current,
}

/// `--silent-nodes`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SilentNodesArg {
    /// The position sensor only.
    Sensor,
    /// The valve only.
    Valve,
    /// Both.
    All,
}

impl From<SilentNodesArg> for SilentNodes {
    fn from(s: SilentNodesArg) -> SilentNodes {
        match s {
            SilentNodesArg::Sensor => SilentNodes::Sensor,
            SilentNodesArg::Valve => SilentNodes::Valve,
            SilentNodesArg::All => SilentNodes::All,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn cli_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn node_ids() {
        assert_eq!(parse_node_id("0x10"), Ok(16));
        assert_eq!(parse_node_id("32"), Ok(32));
        assert!(parse_node_id("0").is_err());
        assert!(parse_node_id("128").is_err());
        assert!(parse_node_id("valve").is_err());
    }

    #[test]
    fn ranges() {
        assert_eq!(whole_in::<u32>(1, 10)("10"), Ok(10));
        assert!(whole_in::<u32>(1, 10)("11").is_err());
        assert!(whole_in::<u32>(1, 10)("-1").is_err());
        assert_eq!(fraction("1"), Ok(1.0));
        assert!(fraction("1.01").is_err());
        assert!(non_negative("NaN").is_err());
        assert!(positive("0").is_err());
        assert_eq!(non_negative_up_to(5.0)("5"), Ok(5.0));
        assert!(non_negative_up_to(5.0)("5.5").is_err());
    }
}
