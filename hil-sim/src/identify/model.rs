//! The exact model of a test: the firmware-model plant (`paper` fidelity:
//! Eq. 1 solved piece by piece with the closed forms of Eqs. 4–12, the
//! pilot integrated exactly) of a candidate rig, driven by the currents
//! the test commanded, one SYNC period each, from rest with the spool
//! centred, sampled at every SYNC as the sensor samples the rig.

use firmware_model::plant::{Fidelity, Inputs, Plant, SensorConfig};
use firmware_model::rig_file::{RigFile, RigFileError};

use super::session::TestRecord;

/// The model's rig file for a candidate `file`: ideal sensors, the paper's
/// hydraulics, and end stops far enough away never to be met (the tests
/// stay within the position limits, so the rig's stops are never met
/// either).
pub fn model_file(file: &RigFile) -> RigFile {
    let mut f = file.clone();
    f.sensors = SensorConfig::IDEAL;
    f.plant.fidelity = Fidelity::Paper;
    f.plant.piston_stroke_m = f.plant.piston_stroke_m.max(10.0);
    f
}

/// The positions (from 0 at the start) the model gives at each SYNC of
/// `record`, `cycles + 1` values, appended to `out`; each command acts from
/// its recorded delay after the SYNC on (the previous one until then).
pub fn simulate(
    file: &RigFile,
    record: &TestRecord,
    period_s: f64,
    out: &mut Vec<f64>,
) -> Result<(), RigFileError> {
    let delays = record
        .command_delays_s
        .iter()
        .copied()
        .chain(core::iter::repeat(0.0));
    let commands = record.currents_a.iter().copied().zip(delays);
    simulate_commands(file, commands, period_s, out)
}

/// As [`simulate`] for the currents `currents_a`, one per SYNC period,
/// each from its SYNC on.
pub fn simulate_currents(
    file: &RigFile,
    currents_a: impl IntoIterator<Item = f64>,
    period_s: f64,
    out: &mut Vec<f64>,
) -> Result<(), RigFileError> {
    let commands = currents_a.into_iter().map(|c| (c, 0.0));
    simulate_commands(file, commands, period_s, out)
}

/// `(current A, delay s)` per SYNC period: the previous current (0 A
/// before the first) until the delay, then this one.
fn simulate_commands(
    file: &RigFile,
    commands: impl IntoIterator<Item = (f64, f64)>,
    period_s: f64,
    out: &mut Vec<f64>,
) -> Result<(), RigFileError> {
    let mut plant = Plant::try_from(&model_file(file))?;
    out.push(0.0);
    let mut previous = 0.0;
    for (current, delay_s) in commands {
        let delay = delay_s.clamp(0.0, period_s);
        if delay > 0.0 {
            plant.step(delay, &Inputs::current(previous));
        }
        let outputs = plant.step(period_s - delay, &Inputs::current(current));
        out.push(outputs.piston_position_m);
        previous = current;
    }
    Ok(())
}
