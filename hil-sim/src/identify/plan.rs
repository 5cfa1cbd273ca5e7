//! The test plan of `servod identify`: which open-loop tests to run, with
//! which currents, for how many SYNC cycles, and where the closed-loop hold
//! puts the piston before each, all computed from the prior rig.
//!
//! * **Frequency response** (Sec. 6, Fig. 12): a rectangular current pulse
//!   train ±I through the pilot stage. I is far enough beyond the rated
//!   current that the spool still slews at the pilot's limit v_max when it
//!   reaches a stopper ([`firmware_model::plant::PilotStage`]), so the
//!   spool moves as a trapezoid of height y_m whose sides take y_m/v_max
//!   from centre to stopper: θ_s = ω y_m / v_max. The period is a whole,
//!   even number of SYNC cycles (the current changes at a SYNC); its
//!   frequency is the one that gives the requested mΩ (Eq. 26) on the prior
//!   rig, with y₀ = y_m / [`height_ratio`]`(θ_s)` (Eq. 20).
//! * **Step** (Eqs. 13–15): a current step to a fraction of the rated
//!   current (spool opening y = fraction · y_m), held for six of the prior's
//!   63 % times, then zero current (the spool recentres, the piston stops).
//!
//! Each test starts from rest with the spool centred. Its motion is
//! predicted on the prior's exact model (drift against a static load
//! included) and centred on the mid-stroke position: the hold reference is
//! mid minus the centre of the predicted range, and a plan whose test
//! would leave the position limit is refused before anything moves. With
//! a static load in the prior (P_l > 0) every step is run both ways.

use core::f64::consts::PI;

use firmware_model::analysis::normalize::Normalization;
use firmware_model::analysis::transfer_function;
use firmware_model::analysis::trapezoid::height_ratio;
use firmware_model::rig_file::{RigFile, RigFileError};
use thiserror::Error;

use super::model::simulate_currents;

/// What the operator sets (servod.toml's loop rate, the command line).
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// SYNC period of the identification, s (servod: 1 / control.loop_hz).
    pub period_s: f64,
    /// mΩ of the frequency-response points (Eq. 26, on the prior rig).
    pub m_omegas: Vec<f64>,
    /// Spool openings of the step tests, as fractions of y_m in (0, 1].
    pub step_openings: Vec<f64>,
    /// Whole periods run before measuring, per frequency point.
    pub settle_periods: u32,
    /// Whole periods measured, per frequency point.
    pub measure_periods: u32,
    /// Mid-stroke position the tests are centred on, m.
    pub mid_m: f64,
    /// Largest |x − mid| allowed during any test or hold, m.
    pub position_limit_m: f64,
    /// Largest |current| commanded, A (the amplitude limit).
    pub max_current_a: f64,
    /// Loop gain of the proportional hold between tests, 1/s.
    pub hold_gain_per_s: f64,
    /// The hold has settled when |x − reference| stays below this for
    /// [`Settings::hold_settled_cycles`] cycles, m.
    pub hold_tolerance_m: f64,
    /// Cycles the hold must stay within tolerance.
    pub hold_settled_cycles: u32,
    /// Longest a hold may take to settle, s.
    pub hold_timeout_s: f64,
}

impl Default for Settings {
    /// servod's defaults: 1 kHz, mΩ = 0.5, 1, 2, 4, openings 25/50/100 %.
    fn default() -> Self {
        Settings {
            period_s: 1e-3,
            m_omegas: vec![0.5, 1.0, 2.0, 4.0],
            step_openings: vec![0.25, 0.5, 1.0],
            settle_periods: 1,
            measure_periods: 2,
            mid_m: 0.0,
            position_limit_m: 0.02,
            max_current_a: 0.05,
            hold_gain_per_s: 40.0,
            hold_tolerance_m: 5e-6,
            hold_settled_cycles: 10,
            hold_timeout_s: 2.0,
        }
    }
}

/// Why no plan could be made.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlanError {
    /// A setting is out of its range.
    #[error("identify setting `{name}` = {value} is out of range: {range}")]
    Setting {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        range: &'static str,
    },
    /// The pulse train needs more current than the amplitude limit allows.
    #[error(
        "the tests need {needed_a} A (the Fig. 12 pulse train keeps the spool slewing to its \
         stoppers; a step commands its opening times the rated current), above the amplitude \
         limit {limit_a} A"
    )]
    CurrentLimit {
        /// The least current that works, A.
        needed_a: f64,
        /// The limit, A.
        limit_a: f64,
    },
    /// A point's period is too short for the loop rate or the pilot.
    #[error(
        "test `{test}`: the period {period_s} s is under {min_cycles} cycles of {cycle_s} s, or \
         too short for the spool to cross its stroke (theta_s = {ramp_angle_rad} rad > pi/2): \
         choose a lower m_omega or a faster loop"
    )]
    TooFast {
        /// The test.
        test: String,
        /// Its period, s.
        period_s: f64,
        /// The fewest cycles a period must have.
        min_cycles: u32,
        /// The SYNC period, s.
        cycle_s: f64,
        /// θ_s, rad.
        ramp_angle_rad: f64,
    },
    /// A test's predicted excursion does not fit the position limits.
    #[error(
        "test `{test}` would move the piston {excursion_m} m (predicted on the prior rig), more \
         than the position limit allows ({limit_m} m each side of mid-stroke, 20 % margin): \
         raise the position limit or choose a higher m_omega / smaller opening"
    )]
    Excursion {
        /// The test.
        test: String,
        /// Predicted excursion, m.
        excursion_m: f64,
        /// The limit, m.
        limit_m: f64,
    },
    /// The prior's model could not be built.
    #[error("test `{test}`: the prior's model: {source}")]
    Model {
        /// The test.
        test: String,
        /// Why.
        source: RigFileError,
    },
}

/// What one test does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TestKind {
    /// The Fig. 12 pulse train.
    Frequency {
        /// The mΩ asked for (on the prior).
        m_omega_nominal: f64,
        /// Cycles of each half period.
        half_period_cycles: u32,
    },
    /// A current step (Eq. 15).
    Step {
        /// Spool opening / y_m.
        opening: f64,
        /// Cycles the current is held (then zero).
        held_cycles: u32,
    },
}

/// Zero-current cycles that end a step test (the spool recentres).
pub const STEP_TAIL_CYCLES: u32 = 3;

/// One open-loop test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Test {
    /// What it does.
    pub kind: TestKind,
    /// The current amplitude, A.
    pub current_a: f64,
    /// Commands it sends (one a cycle).
    pub cycles: u32,
    /// First cycle measured (frequency tests: after the settling periods).
    pub measure_from: u32,
    /// Where the hold puts the piston before it, m.
    pub start_m: f64,
    /// Excursion predicted on the prior, m.
    pub predicted_excursion_m: f64,
}

impl Test {
    /// A name for messages, with the paper's figure or equation.
    pub fn name(&self) -> String {
        match self.kind {
            TestKind::Frequency {
                m_omega_nominal, ..
            } => format!("frequency response at m_omega = {m_omega_nominal} (Fig. 12)"),
            TestKind::Step { opening, .. } => {
                format!("step at {:.0} % opening (Eq. 15)", opening * 100.0)
            }
        }
    }

    /// The current of command `cycle` (0-based), A.
    pub fn current_at(&self, cycle: u32) -> f64 {
        match self.kind {
            TestKind::Frequency {
                half_period_cycles, ..
            } => {
                if (cycle / half_period_cycles).is_multiple_of(2) {
                    self.current_a
                } else {
                    -self.current_a
                }
            }
            TestKind::Step { held_cycles, .. } => {
                if cycle < held_cycles {
                    self.current_a
                } else {
                    0.0
                }
            }
        }
    }

    /// The angular frequency of a frequency test, rad/s.
    pub fn omega_rad_s(&self, period_s: f64) -> Option<f64> {
        match self.kind {
            TestKind::Frequency {
                half_period_cycles, ..
            } => Some(PI / (f64::from(half_period_cycles) * period_s)),
            TestKind::Step { .. } => None,
        }
    }
}

/// The plan: the tests in the order they run.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The settings it was made with.
    pub settings: Settings,
    /// The tests.
    pub tests: Vec<Test>,
}

/// The trapezoid of a pulse train at ω through a pilot slewing at
/// `slew_m_s` with stoppers at ± `stroke_m`: (θ_s, y₀).
pub fn pulse_trapezoid(omega_rad_s: f64, stroke_m: f64, slew_m_s: f64) -> (f64, f64) {
    let ramp = omega_rad_s * stroke_m / slew_m_s;
    (ramp, stroke_m / height_ratio(ramp))
}

fn check(name: &'static str, value: f64, ok: bool, range: &'static str) -> Result<(), PlanError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(PlanError::Setting { name, value, range })
    }
}

/// Simulates `test` on the prior's exact model, and puts its predicted
/// excursion about mid-stroke: the hold reference is mid minus the centre
/// of the predicted range. Refuses a test whose half range would exceed
/// 80 % of the position limit.
fn centre(prior: &RigFile, test: &mut Test, s: &Settings) -> Result<(), PlanError> {
    let mut xs = Vec::with_capacity(test.cycles as usize + 1);
    let currents = (0..test.cycles).map(|j| test.current_at(j));
    simulate_currents(prior, currents, s.period_s, &mut xs).map_err(|e| PlanError::Model {
        test: test.name(),
        source: e,
    })?;
    let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    test.predicted_excursion_m = hi - lo;
    test.start_m = s.mid_m - 0.5 * (lo + hi);
    let fits = 0.5 * (hi - lo) <= 0.8 * s.position_limit_m;
    if !fits {
        return Err(PlanError::Excursion {
            test: test.name(),
            excursion_m: hi - lo,
            limit_m: s.position_limit_m,
        });
    }
    Ok(())
}

/// The fewest cycles of a frequency test's period.
pub const MIN_CYCLES_PER_PERIOD: u32 = 10;

impl Plan {
    /// The plan for `prior` with `settings` (the largest current the codec
    /// carries is the caller's `max_current_a` bound).
    pub fn new(prior: &RigFile, settings: &Settings) -> Result<Plan, PlanError> {
        let s = settings;
        check(
            "period_s",
            s.period_s,
            s.period_s > 0.0 && s.period_s <= 0.1,
            "in (0, 0.1] s",
        )?;
        for &m in &s.m_omegas {
            check("m_omega", m, m > 0.0, "> 0")?;
        }
        for &o in &s.step_openings {
            check("step_opening", o, o > 0.0 && o <= 1.0, "in (0, 1]")?;
        }
        check(
            "measure_periods",
            f64::from(s.measure_periods),
            s.measure_periods >= 1,
            ">= 1",
        )?;
        check("mid_m", s.mid_m, true, "finite")?;
        let limit = s.position_limit_m;
        check("position_limit_m", limit, limit > 0.0, "> 0 m")?;
        check(
            "max_current_a",
            s.max_current_a,
            s.max_current_a > 0.0,
            "> 0 A",
        )?;
        check(
            "hold_gain_per_s",
            s.hold_gain_per_s,
            s.hold_gain_per_s > 0.0,
            "> 0 1/s",
        )?;
        check(
            "hold_tolerance_m",
            s.hold_tolerance_m,
            s.hold_tolerance_m > 0.0,
            "> 0 m",
        )?;
        check(
            "hold_timeout_s",
            s.hold_timeout_s,
            s.hold_timeout_s > 0.0,
            "> 0 s",
        )?;
        if s.m_omegas.is_empty() && s.step_openings.is_empty() {
            return Err(PlanError::Setting {
                name: "m_omega",
                value: 0.0,
                range: "at least one frequency point or step opening",
            });
        }
        let rig = prior.hydraulics;
        let pilot = &prior.pilot;
        let y_m = rig.spool_stroke_m;
        let slew = pilot.slew_limit_m_s();
        let band = slew * pilot.time_constant_s / y_m;
        let needed = pilot.rated_current_a * (1.0 + band);
        let current = (2.0 * needed).min(s.max_current_a);
        let mut tests = Vec::new();
        for &m_omega in &s.m_omegas {
            // ω and θ_s depend on each other through y₀: a few rounds.
            let mut y0 = y_m;
            let mut omega = 0.0;
            for _ in 0..4 {
                omega = Normalization::new(&rig, y0).rad_s_from_m_omega(m_omega);
                y0 = pulse_trapezoid(omega, y_m, slew).1;
            }
            let half = (PI / (omega * s.period_s)).round().max(1.0) as u32;
            let mut test = Test {
                kind: TestKind::Frequency {
                    m_omega_nominal: m_omega,
                    half_period_cycles: half,
                },
                current_a: current,
                cycles: 2 * half * (s.settle_periods + s.measure_periods),
                measure_from: 2 * half * s.settle_periods,
                start_m: s.mid_m,
                predicted_excursion_m: 0.0,
            };
            if current <= needed * 1.01 {
                return Err(PlanError::CurrentLimit {
                    needed_a: needed * 1.01,
                    limit_a: s.max_current_a,
                });
            }
            let omega = test.omega_rad_s(s.period_s).unwrap_or(omega);
            let ramp = pulse_trapezoid(omega, y_m, slew).0;
            if 2 * half < MIN_CYCLES_PER_PERIOD || ramp > PI / 2.0 {
                return Err(PlanError::TooFast {
                    test: test.name(),
                    period_s: 2.0 * f64::from(half) * s.period_s,
                    min_cycles: MIN_CYCLES_PER_PERIOD,
                    cycle_s: s.period_s,
                    ramp_angle_rad: ramp,
                });
            }
            centre(prior, &mut test, s)?;
            tests.push(test);
        }
        // Against a static load, steps both ways (with and against it):
        // λ shows only in the difference (Eqs. 43–45).
        let signs: &[f64] = if rig.static_load_n > 0.0 {
            &[1.0, -1.0]
        } else {
            &[1.0]
        };
        for &magnitude in &s.step_openings {
            for &sign in signs {
                let opening = sign * magnitude;
                let y = magnitude * y_m;
                let first_order = transfer_function::step(&rig, y);
                let held_s = 6.0 * first_order.time_constant_s + 2.0 * y / slew;
                let held = ((held_s / s.period_s).ceil() as u32).max(10);
                let step_current = magnitude * pilot.rated_current_a;
                if step_current > s.max_current_a {
                    return Err(PlanError::CurrentLimit {
                        needed_a: step_current,
                        limit_a: s.max_current_a,
                    });
                }
                let mut test = Test {
                    kind: TestKind::Step {
                        opening,
                        held_cycles: held,
                    },
                    current_a: sign * step_current,
                    cycles: held + STEP_TAIL_CYCLES,
                    measure_from: 0,
                    start_m: s.mid_m,
                    predicted_excursion_m: 0.0,
                };
                centre(prior, &mut test, s)?;
                tests.push(test);
            }
        }
        Ok(Plan {
            settings: settings.clone(),
            tests,
        })
    }

    /// Cycles of all tests (holds not counted).
    pub fn test_cycles(&self) -> u64 {
        self.tests.iter().map(|t| u64::from(t.cycles)).sum()
    }
}
