//! `--record FILE.csv`: the simulated (true) state at each SYNC.
//!
//! One header line, then one line per SYNC:
//!
//! ```text
//! time_s,sync_counter,current_a,spool_m,position_m,velocity_m_s,supply_pressure_pa,pressure_a_pa,pressure_b_pa,enabled,state
//! 0.001000000,1,0.000000e0,0.000000000e0,0.000000000e0,0.000000000e0,1.961330e6,9.806650e5,9.806650e5,0,disabled
//! ```
//!
//! `time_s` is the plant time, `current_a` the torque-motor current that
//! drives the pilot (0 unless ACTIVE), `enabled` 1 in HOLD and ACTIVE,
//! `state` the valve's device state. Positions, velocity and pressures are
//! the true values, not the sensor readings.

use std::io::{self, Write};

use crate::node::{DeviceState, SyncSample};

/// The CSV header.
pub const HEADER: &str = "time_s,sync_counter,current_a,spool_m,position_m,velocity_m_s,\
supply_pressure_pa,pressure_a_pa,pressure_b_pa,enabled,state";

/// Writes SYNC samples as CSV lines.
#[derive(Debug)]
pub struct Recorder<W: Write> {
    out: W,
    rows: u64,
}

/// The device state as written in the CSV.
pub fn state_name(state: DeviceState) -> &'static str {
    match state {
        DeviceState::Disabled => "disabled",
        DeviceState::Hold => "hold",
        DeviceState::Active => "active",
        DeviceState::Fault => "fault",
    }
}

impl<W: Write> Recorder<W> {
    /// Writes the header to `out`.
    pub fn new(mut out: W) -> io::Result<Self> {
        writeln!(out, "{HEADER}")?;
        Ok(Recorder { out, rows: 0 })
    }

    /// Appends one sample.
    pub fn write(&mut self, s: &SyncSample) -> io::Result<()> {
        let o = &s.outputs;
        writeln!(
            self.out,
            "{:.9},{},{:e},{:.9e},{:.9e},{:.9e},{:.6e},{:.6e},{:.6e},{},{}",
            s.time_s,
            s.sync_counter.get(),
            s.current_a,
            o.spool_m,
            o.piston_position_m,
            o.piston_velocity_m_s,
            o.supply_pressure_pa,
            o.pressure_a_pa,
            o.pressure_b_pa,
            u8::from(s.enabled),
            state_name(s.state)
        )?;
        self.rows += 1;
        Ok(())
    }

    /// Rows written.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Flushes the writer.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}
