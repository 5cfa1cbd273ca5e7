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
/// `record`, `cycles + 1` values, appended to `out`.
pub fn simulate(
    file: &RigFile,
    record: &TestRecord,
    period_s: f64,
    out: &mut Vec<f64>,
) -> Result<(), RigFileError> {
    simulate_currents(file, record.currents_a.iter().copied(), period_s, out)
}

/// As [`simulate`] for the currents `currents_a`, one per SYNC period.
pub fn simulate_currents(
    file: &RigFile,
    currents_a: impl IntoIterator<Item = f64>,
    period_s: f64,
    out: &mut Vec<f64>,
) -> Result<(), RigFileError> {
    let mut plant = Plant::try_from(&model_file(file))?;
    out.push(0.0);
    for current in currents_a {
        let outputs = plant.step(period_s, &Inputs::current(current));
        out.push(outputs.piston_position_m);
    }
    Ok(())
}
