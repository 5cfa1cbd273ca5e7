//! The plant: a simulated two-stage servo valve and actuator, the apparatus
//! of the paper's Fig. 11, sans-IO and allocation-free.
//!
//! ```text
//! current, enabled ──► PilotStage ──► spool y ──► Hydraulics ──► x, v, p_a, p_b
//!   (torque motor + flapper-nozzle,     (Eq. 1 / Eq. 43, or the
//!    slew limit ∝ √p_pilot, stoppers)    compressible extension)
//!                                                   │
//!                                        Sensors ◄──┘ (offset, noise, quantization)
//! ```
//!
//! [`Plant::step`] advances by any `dt_s`, cut into equal internal steps no
//! longer than `plant.internal_step_s` (default 10 µs). Within each internal
//! step the current is held, the pilot is solved exactly
//! ([`PilotStage::advance`]) and the hydraulics follow its spool path
//! ([`Hydraulics`]); the `paper` hydraulics, exact on a straight spool
//! piece of any length, take the pilot's straight runs (slewing, resting)
//! across steps as one line. The sensors are read once at the end of the
//! call.
//!
//! To drive the hydraulics with a prescribed spool motion, as the paper's
//! analysis does, set [`Inputs::spool_override_m`], or use [`Hydraulics`]
//! on its own.
//!
//! Everything is in SI units with the unit in the name.

mod config;
mod hydraulics;
mod pilot;
mod sensors;

pub use config::{
    CompressibleConfig, Fidelity, PilotConfig, PlantConfig, PlantConfigError, PositionSensorConfig,
    PressureSensorConfig, SensorConfig, RK4_STABILITY_LIMIT,
};
pub use hydraulics::{
    CompressibleHydraulics, HydraulicState, Hydraulics, PaperHydraulics, MAX_HALVINGS,
    QUADRATURE_AGREEMENT, SPLIT_AGREEMENT, STIFFNESS_LIMIT,
};
pub use pilot::{PilotStage, SpoolPath, SETTLED_FRACTION, SPOOL_PATH_POINTS};
pub use sensors::{GaussianNoise, Measurements, Sensors, Xoshiro256StarStar};

use crate::rig::Rig;

/// What drives the plant during one [`Plant::step`] (held constant over it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inputs {
    /// Torque-motor current, A. Non-finite values are taken as 0 A.
    pub current_a: f64,
    /// The control word's enable bit. When false the current is ignored
    /// and the spool returns to its fail-safe centre.
    pub enabled: bool,
    /// Test and analysis hook: when set, the pilot is bypassed and the spool
    /// moves linearly from where it is to this position (clipped to the
    /// stoppers) over the step. A straight spool segment of the paper (step,
    /// ramp, plateau) is then reproduced exactly; a step input is a call
    /// with a tiny `dt_s`, or [`Plant::set_spool_m`].
    pub spool_override_m: Option<f64>,
}

impl Inputs {
    /// Disabled, no current: the fail-safe state.
    pub const DISABLED: Inputs = Inputs {
        current_a: 0.0,
        enabled: false,
        spool_override_m: None,
    };

    /// Enabled with the torque-motor current `current_a` (A).
    pub fn current(current_a: f64) -> Inputs {
        Inputs {
            current_a,
            enabled: true,
            spool_override_m: None,
        }
    }

    /// Spool prescribed: moves linearly to `spool_m` over the step.
    pub fn spool(spool_m: f64) -> Inputs {
        Inputs {
            current_a: 0.0,
            enabled: true,
            spool_override_m: Some(spool_m),
        }
    }
}

impl Default for Inputs {
    fn default() -> Self {
        Inputs::DISABLED
    }
}

/// The plant's true state and its sensor readings after a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outputs {
    /// Simulated time since [`Plant::new`], s.
    pub time_s: f64,
    /// True spool position y, m.
    pub spool_m: f64,
    /// True piston position x, m.
    pub piston_position_m: f64,
    /// True piston velocity v, m/s.
    pub piston_velocity_m_s: f64,
    /// True supply pressure p_s (an ideal supply), Pa.
    pub supply_pressure_pa: f64,
    /// True chamber A pressure, Pa (see [`Hydraulics::state`]).
    pub pressure_a_pa: f64,
    /// True chamber B pressure, Pa.
    pub pressure_b_pa: f64,
    /// What the sensors report.
    pub measured: Measurements,
}

/// Straight spool pieces of the pilot not yet handed to the hydraulics: one
/// line from `start_m` to `end_m` over `duration_s`.
#[derive(Debug, Clone, Copy)]
struct Run {
    duration_s: f64,
    start_m: f64,
    end_m: f64,
}

impl Run {
    /// Whether the straight piece from `y0` to `y1` continues this line: it
    /// starts where the run ends and moves the same way (both at rest, or
    /// both slewing in one direction, i.e. at the same ± v_max).
    fn continued_by(&self, y0: f64, y1: f64) -> bool {
        let sign = |d: f64| (d > 0.0) as i8 - (d < 0.0) as i8;
        y0 == self.end_m && sign(y1 - y0) == sign(self.end_m - self.start_m)
    }
}

/// The pieces on their way to the `paper` model, split into pieces of one
/// spool sign and handed over [`hydraulics::BATCH_PIECES`] at a time
/// ([`Hydraulics::advance_one_sign_pieces`]).
struct Pieces<'a> {
    hydraulics: &'a mut Hydraulics,
    buffer: [(f64, f64, f64); hydraulics::BATCH_PIECES],
    len: usize,
    /// Where the last piece pushed ends.
    spool_end_m: f64,
}

impl<'a> Pieces<'a> {
    fn new(hydraulics: &'a mut Hydraulics) -> Self {
        Pieces {
            spool_end_m: hydraulics.spool_m(),
            hydraulics,
            buffer: [(0.0, 0.0, 0.0); hydraulics::BATCH_PIECES],
            len: 0,
        }
    }

    /// The piece (duration, start, end), after those before it.
    #[inline(always)]
    fn push(&mut self, (h, y0, y1): (f64, f64, f64)) {
        self.spool_end_m = y1;
        hydraulics::split_by_sign(h, y0, y1, |h, y0, y1| {
            if self.len == self.buffer.len() {
                self.flush();
            }
            self.buffer[self.len] = (h, y0, y1);
            self.len += 1;
        });
    }

    /// Everything pushed is integrated.
    fn flush(&mut self) {
        self.hydraulics
            .advance_one_sign_pieces(&self.buffer[..self.len], self.spool_end_m);
        self.len = 0;
    }
}

/// Where the pilot's pieces go: straight into the hydraulics, or into a
/// batch of [`Pieces`].
trait PieceSink {
    /// The piece (duration, start, end), after those before it.
    fn push(&mut self, piece: (f64, f64, f64));
}

impl PieceSink for Hydraulics {
    #[inline(always)]
    fn push(&mut self, (h, y0, y1): (f64, f64, f64)) {
        self.advance(h, y0, y1);
    }
}

impl PieceSink for Pieces<'_> {
    #[inline(always)]
    fn push(&mut self, piece: (f64, f64, f64)) {
        Pieces::push(self, piece);
    }
}

/// `n` internal steps of `h` of the pilot with `inputs`, its path handed to
/// `sink` piece by piece; with `merge`, its straight pieces (slewing, at
/// rest) that continue one another as one line.
#[inline(always)]
fn pilot_pieces(
    pilot: &mut PilotStage,
    sink: &mut impl PieceSink,
    merge: bool,
    n: usize,
    h: f64,
    inputs: &Inputs,
) {
    let target_m = pilot.commanded_spool_m(inputs.current_a, inputs.enabled);
    let mut run: Option<Run> = None;
    for _ in 0..n {
        if let Some((y0, y1, straight)) = pilot.fast_step(h, target_m) {
            feed(sink, &mut run, (h, y0, y1), straight && merge);
            continue;
        }
        let path = pilot.advance(h, inputs.current_a, inputs.enabled);
        for (duration, y0, y1, straight) in path.pieces() {
            feed(sink, &mut run, (duration, y0, y1), straight && merge);
        }
    }
    if let Some(r) = run {
        sink.push((r.duration_s, r.start_m, r.end_m));
    }
}

/// Hands the piece (duration, start, end) on, or, when it is `straight`
/// (to be merged) and continues the pending `run`, adds it to the run; a
/// piece that does not continue it hands the run over first.
#[inline(always)]
fn feed(
    sink: &mut impl PieceSink,
    run: &mut Option<Run>,
    (duration_s, y0, y1): (f64, f64, f64),
    straight: bool,
) {
    if let Some(r) = run.as_mut() {
        if straight && r.continued_by(y0, y1) {
            r.duration_s += duration_s;
            r.end_m = y1;
            return;
        }
        sink.push((r.duration_s, r.start_m, r.end_m));
        *run = None;
    }
    if straight {
        *run = Some(Run {
            duration_s,
            start_m: y0,
            end_m: y1,
        });
    } else {
        sink.push((duration_s, y0, y1));
    }
}

/// The simulated valve + actuator + sensors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plant {
    rig: Rig,
    pilot: PilotStage,
    hydraulics: Hydraulics,
    sensors: Sensors,
    time_s: f64,
}

impl Plant {
    /// The plant of `rig` (which must be valid, [`Rig::validate`]) with the
    /// pilot stage `pilot`, the hydraulic model `config` and the sensors
    /// `sensors`, at rest: spool centred, piston at centre, time 0. The
    /// three sections are checked first (against `rig`); the error names
    /// the key. From a whole rig file, `Plant::try_from(&rig_file)` checks
    /// the rig too.
    pub fn new(
        rig: &Rig,
        pilot: &PilotConfig,
        config: &PlantConfig,
        sensors: &SensorConfig,
    ) -> Result<Plant, PlantConfigError> {
        pilot.validate()?;
        config.validate(rig)?;
        sensors.validate()?;
        Ok(Plant {
            rig: *rig,
            pilot: PilotStage::new(rig, pilot),
            hydraulics: Hydraulics::new(rig, config),
            sensors: Sensors::new(sensors),
            time_s: 0.0,
        })
    }

    /// The rig being simulated.
    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// The pilot stage (spool state and its parameters).
    pub fn pilot(&self) -> &PilotStage {
        &self.pilot
    }

    /// The main stage (piston state).
    pub fn hydraulics(&self) -> &Hydraulics {
        &self.hydraulics
    }

    /// The rig changes under the running plant (a load of another mass
    /// coupled on, the supply sagging): `rig` (valid, [`Rig::validate`])
    /// from now on with the hydraulic model `config`; position, velocity,
    /// spool and time are kept.
    pub fn change_rig(&mut self, rig: &Rig, config: &PlantConfig) {
        let state = self.hydraulics.state();
        self.rig = *rig;
        self.hydraulics = Hydraulics::new(rig, config);
        self.hydraulics.set_state(state);
    }

    /// Mutable access to the main stage, e.g. to set an initial state.
    pub fn hydraulics_mut(&mut self) -> &mut Hydraulics {
        &mut self.hydraulics
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Moves the spool to `spool_m` instantly (clipped to the stoppers): a
    /// true step input (Eq. 13).
    pub fn set_spool_m(&mut self, spool_m: f64) {
        self.pilot.set_spool_m(spool_m);
    }

    /// Advances by `dt_s` with `inputs` held, and reads the sensors. A
    /// non-positive or non-finite `dt_s` advances nothing (the sensors are
    /// still read). Cost: ⌈dt/h⌉ internal steps of the pilot; as many
    /// hydraulic pieces, except that the `paper` model takes the pilot's
    /// straight pieces that continue one another (a spool slewing, or at
    /// rest) as one line.
    pub fn step(&mut self, dt_s: f64, inputs: &Inputs) -> Outputs {
        if dt_s > 0.0 && dt_s.is_finite() {
            let n = hydraulics::step_count(dt_s, self.hydraulics.internal_step_s());
            let h = dt_s / n as f64;
            match inputs.spool_override_m {
                Some(target) => {
                    let start = self.pilot.spool_m();
                    self.pilot.set_spool_m(target);
                    self.hydraulics.step(dt_s, start, self.pilot.spool_m());
                }
                None => {
                    // The pilot's straight pieces (slewing, at rest) that
                    // continue one another are handed over as one line when
                    // the hydraulics are exact on a line of any length (the
                    // `paper` model, which takes them in batches); the
                    // chords of the exponential approach one by one.
                    if self.hydraulics.exact_on_any_line() {
                        let mut pieces = Pieces::new(&mut self.hydraulics);
                        pilot_pieces(&mut self.pilot, &mut pieces, true, n, h, inputs);
                        pieces.flush();
                    } else {
                        pilot_pieces(&mut self.pilot, &mut self.hydraulics, false, n, h, inputs);
                    }
                }
            }
            self.time_s += dt_s;
        }
        self.outputs()
    }

    /// The true state now, with a fresh sensor reading.
    fn outputs(&mut self) -> Outputs {
        let state = self.hydraulics.state();
        let truth = Measurements {
            spool_m: self.pilot.spool_m(),
            piston_position_m: state.piston_position_m,
            supply_pressure_pa: self.rig.supply_pressure_pa,
            pressure_a_pa: state.pressure_a_pa,
            pressure_b_pa: state.pressure_b_pa,
        };
        Outputs {
            time_s: self.time_s,
            spool_m: truth.spool_m,
            piston_position_m: state.piston_position_m,
            piston_velocity_m_s: state.piston_velocity_m_s,
            supply_pressure_pa: truth.supply_pressure_pa,
            pressure_a_pa: state.pressure_a_pa,
            pressure_b_pa: state.pressure_b_pa,
            measured: self.sensors.sample(&truth),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::config::PlantConfig;

    #[test]
    fn the_paper_models_batches_are_its_pieces_one_by_one_to_the_bit() {
        // Pieces that cross y = 0, touch it, rest on it, have no length or
        // a NaN length, and more than a batch of them, from a moving piston.
        let rig = Rig::FIG11;
        let mut pieces = [(0.0, 0.0, 0.0); 3 * hydraulics::BATCH_PIECES + 5];
        let mut y = 2e-6;
        for (k, piece) in pieces.iter_mut().enumerate() {
            let next = match k % 7 {
                0 => -y,
                1 => 0.0,
                2 => 0.0,
                _ => y + 1e-6 * (k as f64).sin(),
            };
            let h = match k % 11 {
                4 => 0.0,
                9 => f64::NAN,
                _ => 1e-5 * (1.0 + 0.1 * (k % 3) as f64),
            };
            *piece = (h, y, next);
            y = next;
        }
        let mut start = Hydraulics::new(&rig, &PlantConfig::DEFAULT);
        start.set_state(HydraulicState {
            piston_position_m: 1e-3,
            piston_velocity_m_s: 2e-3,
            pressure_a_pa: 0.0,
            pressure_b_pa: 0.0,
        });
        let (mut batched, mut one_by_one) = (start, start);
        assert!(batched.exact_on_any_line());
        let mut through = Pieces::new(&mut batched);
        for &piece in &pieces {
            through.push(piece);
        }
        through.flush();
        for &(h, y0, y1) in &pieces {
            one_by_one.advance(h, y0, y1);
        }
        let bits = |h: &Hydraulics| {
            let s = h.state();
            [
                s.piston_position_m.to_bits(),
                s.piston_velocity_m_s.to_bits(),
                h.spool_m().to_bits(),
            ]
        };
        assert_eq!(bits(&batched), bits(&one_by_one));
        assert_ne!(bits(&batched), bits(&start), "the pieces moved nothing");
    }
}
