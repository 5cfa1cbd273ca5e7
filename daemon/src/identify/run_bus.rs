//! servod's own bus (`run::bus::Bus`: SocketCAN, or the in-process
//! loopback) as identify's `CycleBus`: the SYNC at absolute times k·T on
//! CLOCK_MONOTONIC, the answers of that SYNC read until the receive window
//! closes (or both are in), the command, the next SYNC. The same session
//! and fit as `--simulate`; only the frames' way differs.

use firmware_model::protocol::{
    Codec, ControlWord, Message, NodeIds, SyncCounter, SyncObject, ValveCommand,
};
use hil_sim::identify::session::Feedback;

use firmware_model::protocol::bus_load::frame_bits;

use crate::run::bus::{Bus, RxKind, SendOutcome};
use crate::run::rt_sys::{self, Nanos};

/// Why a cycle could not go on the bus.
#[derive(Debug)]
pub enum RunBusError {
    /// A frame could not be encoded (a current beyond the signal).
    Encode {
        /// Which frame.
        what: &'static str,
        /// Why.
        source: firmware_model::protocol::EmitError,
    },
    /// The interface dropped a frame (transmit queue full, bus off).
    Dropped {
        /// The interface.
        iface: String,
        /// Which frame.
        what: &'static str,
    },
}

impl std::fmt::Display for RunBusError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunBusError::Encode { what, source } => write!(f, "encoding {what}: {source}"),
            RunBusError::Dropped { iface, what } => write!(
                f,
                "{iface} dropped the {what} (transmit queue full or bus unavailable)"
            ),
        }
    }
}

/// The messages say everything (the encoder's reason included): no
/// source, so that a chain prints it once.
impl std::error::Error for RunBusError {}

/// identify's master on one of servod's buses.
pub struct RunBus<B: Bus> {
    bus: B,
    codec: Codec,
    fd: bool,
    period_ns: Nanos,
    window_ns: Nanos,
    next_sync_ns: Nanos,
    counter: SyncCounter,
    /// When this cycle's SYNC was handed to the bus.
    sync_sent_ns: Nanos,
    /// `None`: the nodes apply a command to the whole cycle of its SYNC
    /// (hil-sim `--clock sync`): no delay. `Some(bit/s)`: from its arrival.
    bitrate_bps: Option<f64>,
}

impl<B: Bus> RunBus<B> {
    /// `bus` with the node ids `nodes` (FD frames with `fd`), SYNCs every
    /// `period_s` from one period after now, the answers awaited for
    /// `window_fraction` of a period; with `bitrate_bps` (`can.bitrate_bps`)
    /// the nodes apply a command from its arrival (a wall-clock rig) and
    /// the frames are timed for its delay, without it from its SYNC on.
    pub fn new(
        bus: B,
        nodes: NodeIds,
        fd: bool,
        period_s: f64,
        window_fraction: f64,
        bitrate_bps: Option<f64>,
    ) -> Self {
        let period_ns = (period_s * 1e9).round() as Nanos;
        RunBus {
            bus,
            codec: Codec::new(nodes),
            fd,
            period_ns,
            window_ns: (period_ns as f64 * window_fraction) as Nanos,
            next_sync_ns: rt_sys::now_ns() + period_ns,
            counter: SyncCounter::FIRST,
            sync_sent_ns: 0,
            bitrate_bps,
        }
    }

    fn send(&mut self, message: &Message, what: &'static str) -> Result<(), RunBusError> {
        let frame = self
            .codec
            .emit(message)
            .map_err(|source| RunBusError::Encode { what, source })?;
        match self.bus.send(&frame) {
            SendOutcome::Sent => Ok(()),
            SendOutcome::Dropped => Err(RunBusError::Dropped {
                iface: self.bus.iface().to_owned(),
                what,
            }),
        }
    }
}

impl<B: Bus> hil_sim::identify::bus::CycleBus for RunBus<B> {
    type Error = RunBusError;

    fn sync(&mut self) -> Result<Feedback, RunBusError> {
        rt_sys::sleep_until(self.next_sync_ns);
        let counter = self.counter;
        self.sync_sent_ns = rt_sys::now_ns();
        self.send(&Message::Sync(SyncObject { counter }), "SYNC")?;
        // A SYNC sent late (this thread is not real-time) still gets its
        // whole window.
        let deadline = (self.next_sync_ns + self.window_ns).max(rt_sys::now_ns() + self.window_ns);
        let mut feedback = Feedback::default();
        while !feedback.is_complete() {
            let Some(rx) = self.bus.recv_until(deadline) else {
                break;
            };
            if rx.kind != RxKind::Data {
                continue;
            }
            // Frames of other cycles, other messages and bad frames are
            // not this cycle's feedback.
            if let Ok(message) = self.codec.parse(rx.id, rx.data()) {
                feedback.take(&message, counter);
            }
        }
        Ok(feedback)
    }

    /// The delay is the time between handing the SYNC and the command to
    /// the bus, plus the difference of their (classic, worst-case stuffed)
    /// wire times at `can.bitrate_bps`: each acts when it has arrived. The
    /// nodes' own processing time is not known here.
    fn command(&mut self, control_word: ControlWord, current_a: f64) -> Result<f64, RunBusError> {
        let command = ValveCommand {
            control_word,
            current_setpoint_a: current_a,
            sync_counter: self.counter,
        };
        let message = command.into_message(self.fd);
        let sent_ns = rt_sys::now_ns();
        self.send(&message, "valve_command")?;
        self.counter = self.counter.next();
        self.next_sync_ns += self.period_ns;
        let Some(bitrate_bps) = self.bitrate_bps else {
            return Ok(0.0);
        };
        let wire_bits = f64::from(frame_bits(message.layout().len)) - f64::from(frame_bits(0));
        Ok(sent_ns.saturating_sub(self.sync_sent_ns) as f64 * 1e-9 + wire_bits / bitrate_bps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use firmware_model::rig_file::RigFile;
    use hil_sim::fault_config::FaultConfig;
    use hil_sim::identify::fit::FitSettings;
    use hil_sim::identify::plan::{Plan, Settings};
    use hil_sim::identify::session::Session;
    use hil_sim::identify::{analyse, bus, eq33};

    use crate::run::loopback;

    /// The `--iface` path on servod's in-process loopback bus (hil-sim's
    /// node on its own thread, `--clock sync`), in wall-clock time at
    /// 500 Hz: the same session and fit as `--simulate`.
    #[test]
    fn the_session_runs_on_servods_own_bus() {
        let mut truth = RigFile::FIG11;
        truth.hydraulics.load_mass_kg *= 2.0;
        let prior = RigFile::FIG11;
        let period_s = 2e-3;
        let nodes = NodeIds::DEFAULT;
        let (link, rig) =
            loopback::pair_with_faults(truth.clone(), nodes, period_s, FaultConfig::NONE).unwrap();
        let settings = Settings {
            period_s,
            m_omegas: vec![1.0],
            step_openings: vec![0.5],
            ..Settings::default()
        };
        let plan = Plan::new(&prior, &settings).unwrap();
        let mut cycle_bus = RunBus::new(link, nodes, false, period_s, 0.9, None);
        let records = bus::run(&mut cycle_bus, Session::new(plan, &prior), |_| {}).unwrap();
        drop(rig);
        let id = analyse(
            &prior,
            &records,
            period_s,
            &FitSettings::default(),
            |_, _| {},
        )
        .unwrap();
        let (f, t) = (eq33(&id.fit.rig), eq33(&truth));
        assert!(
            (f.gain_per_s / t.gain_per_s - 1.0).abs() < 0.05,
            "{f:?} vs {t:?}"
        );
        assert!(
            (f.time_constant_s / t.time_constant_s - 1.0).abs() < 0.05,
            "{f:?} vs {t:?}"
        );
    }
}
