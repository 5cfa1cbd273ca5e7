//! The paper's experiment (Sec. 6, Figs. 11–12) on the simulated rig, with
//! no CAN: the frequency response of the valve-controlled piston to a
//! trapezoidal spool motion, measured and set beside the analytic
//! trapezoid-method gain of [`FrequencyResponse::point`].
//!
//! At each mΩ:
//!
//! * the spool moves as the optimal trapezoid of Eq. 23 with height
//!   y_m = `spool_stroke_m` (the stoppers), i.e. the sinusoid of amplitude
//!   y₀ = y_m / 0.962617 ([`Trapezoid::optimal`]), at the angular frequency
//!   ω = [`Normalization::rad_s_from_m_omega`] for that y₀;
//! * the spool is driven either by the plant's spool override
//!   ([`Drive::Override`], the default) or, the physical way of Sec. 6, by
//!   a rectangular torque-motor current pulse train through the pilot stage
//!   ([`Drive::Current`]): the current reverses at θ = π − θ_s and
//!   2π − θ_s, the pilot slews at its limit and stops at the stoppers, and
//!   the pilot supply pressure is set so that the slew limit
//!   (∝ √p_pilot) gives the trapezoid's sides, y_m ω / θ_s;
//! * after settling, the fundamental of the piston velocity is measured
//!   over whole periods (composite Simpson on each straight piece of the
//!   input, with the corners as nodes) and normalized by the velocity scale
//!   of Eq. 2, dτ/dt · y₀.
//!
//! The piston starts at rest, centred on its excursion. Where the excursion
//! of a half period would not fit the rig's piston stroke with 20 % to
//! spare (low mΩ), the stroke is lengthened for that point and the point
//! says so ([`MeasuredPoint::piston_stroke_m`]); in `paper` fidelity the
//! stroke has no other effect, in `compressible` fidelity it also lengthens
//! the oil columns.

use core::f64::consts::{PI, TAU};

use firmware_model::analysis::frequency_response::{FrequencyResponse, FrequencyResponseError};
use firmware_model::analysis::normalize::Normalization;
use firmware_model::analysis::trapezoid::Trapezoid;
use firmware_model::plant::{Fidelity, HydraulicState, Inputs, Plant};
use firmware_model::rig_file::{RigFile, RigFileError};
use thiserror::Error;

/// How the spool is moved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Drive {
    /// The plant's spool override: the trapezoid exactly.
    #[default]
    Override,
    /// A rectangular current pulse train through the pilot stage.
    Current,
}

/// Settings of the measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExperimentConfig {
    /// How the spool is moved.
    pub drive: Drive,
    /// Whole periods run before measuring (at least).
    pub settle_periods: u32,
    /// Settle for at least this long, s (whole periods).
    pub settle_min_s: f64,
    /// Whole periods measured.
    pub measure_periods: u32,
    /// Velocity samples per period (rounded to even counts per piece).
    pub samples_per_period: usize,
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        ExperimentConfig {
            drive: Drive::Override,
            settle_periods: 2,
            settle_min_s: 0.1,
            measure_periods: 4,
            samples_per_period: 2400,
        }
    }
}

/// Why a point could not be measured.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum ExperimentError {
    /// The rig file (or the pilot pressure set for the current drive) is
    /// invalid.
    #[error(transparent)]
    Rig(#[from] RigFileError),
    /// The analytic point failed (bad mΩ).
    #[error(transparent)]
    Analytic(#[from] FrequencyResponseError),
    /// A setting is out of range.
    #[error("experiment setting `{field}` = {value} is out of range")]
    BadSetting {
        /// Which.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// The point (mΩ = `m_omega`) would take longer than [`MAX_PLANT_STEPS_PER_POINT`]
    /// allows (mΩ so high that the 0.1 s of settling is billions of
    /// periods, or so low that one period is billions of internal steps).
    #[error(
        "this point needs about {steps:.1e} plant steps ({periods:.3e} periods of \
         {period_s:.2e} s, {samples_per_period} samples each, internal step {internal_step_s:e} s); \
         the limit is {limit:.0e} steps a point (about a minute): choose an m_omega nearer 1, \
         or fewer periods or samples"
    )]
    TooLong {
        /// The point.
        m_omega: f64,
        /// Estimated plant steps.
        steps: f64,
        /// Periods settled and measured.
        periods: f64,
        /// The period, s.
        period_s: f64,
        /// Samples per period.
        samples_per_period: usize,
        /// The plant's internal step, s.
        internal_step_s: f64,
        /// [`MAX_PLANT_STEPS_PER_POINT`].
        limit: f64,
    },
    /// The simulation produced a non-finite velocity.
    #[error("the simulated piston velocity became non-finite at m_omega = {m_omega}")]
    NotFinite {
        /// The point.
        m_omega: f64,
    },
}

/// One point of Fig. 12.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredPoint {
    /// mΩ of Eq. 26.
    pub m_omega: f64,
    /// Input frequency, Hz.
    pub frequency_hz: f64,
    /// Fundamental of the simulated q per unit y₀.
    pub measured_gain: f64,
    /// Its phase relative to the input's fundamental, rad.
    pub measured_phase_rad: f64,
    /// [`FrequencyResponse::point`]'s gain q₁.
    pub analytic_gain: f64,
    /// [`FrequencyResponse::point`]'s phase φ₁, rad.
    pub analytic_phase_rad: f64,
    /// Piston stroke used, m (the rig's unless it had to be lengthened).
    pub piston_stroke_m: f64,
    /// Whether the stroke was lengthened for this point.
    pub stroke_lengthened: bool,
    /// Largest |x| reached while measuring, m.
    pub max_excursion_m: f64,
    /// Lowest chamber pressure while measuring (gauge), Pa. In `paper`
    /// fidelity the incompressible model's implied pressure, which falls
    /// below vacuum where a real rig would cavitate.
    pub min_chamber_pressure_pa: f64,
    /// Highest chamber pressure while measuring (gauge), Pa.
    pub max_chamber_pressure_pa: f64,
    /// Periods settled before measuring.
    pub settle_periods: u32,
}

impl MeasuredPoint {
    /// (measured − analytic) / analytic.
    pub fn relative_difference(&self) -> f64 {
        (self.measured_gain - self.analytic_gain) / self.analytic_gain
    }
}

/// The rectangular current pulse train that makes the pilot move the spool
/// as the optimal trapezoid at one mΩ (Sec. 6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PulseTrain {
    /// Pilot supply pressure that gives the needed slew limit, Pa.
    pub pilot_supply_pressure_pa: f64,
    /// The slew limit at that pressure, m/s: y_m ω / θ_s.
    pub slew_limit_m_s: f64,
    /// Pulse amplitude, A: far enough beyond the rated current that the
    /// spool still slews when it reaches the stopper.
    pub current_a: f64,
    /// Angular frequency, rad/s.
    pub omega_rad_s: f64,
    /// The trapezoid's ramp angle θ_s, rad.
    pub ramp_angle_rad: f64,
}

impl PulseTrain {
    /// The pulse train for `file` at mΩ (the frequency as in
    /// [`Normalization::rad_s_from_m_omega`] with y₀ = y_m/0.962617).
    pub fn for_m_omega(file: &RigFile, m_omega: f64) -> PulseTrain {
        let trapezoid = Trapezoid::optimal();
        let rig = &file.hydraulics;
        let y_m = rig.spool_stroke_m;
        let n = Normalization::new(rig, y_m / trapezoid.height_ratio);
        let omega = n.rad_s_from_m_omega(m_omega);
        let slew = y_m * omega / trapezoid.ramp_angle_rad;
        let pilot = &file.pilot;
        let ratio = slew / pilot.max_spool_speed_m_s;
        let pressure = pilot.reference_pressure_pa * ratio * ratio;
        // K_i·I − y_m must exceed the linear band v·T when the spool hits
        // the stopper; twice that margin.
        let band = slew * pilot.time_constant_s / y_m;
        let current = pilot.rated_current_a * 2.0 * (1.0 + band);
        PulseTrain {
            pilot_supply_pressure_pa: pressure,
            slew_limit_m_s: slew,
            current_a: current,
            omega_rad_s: omega,
            ramp_angle_rad: trapezoid.ramp_angle_rad,
        }
    }

    /// `file` with the pilot supply pressure of this pulse train.
    pub fn apply(&self, file: &RigFile) -> RigFile {
        let mut f = file.clone();
        f.pilot.supply_pressure_pa = self.pilot_supply_pressure_pa;
        f
    }

    /// The current at phase θ (rad): +I on [−θ_s, π − θ_s), −I on
    /// [π − θ_s, 2π − θ_s), periodic.
    pub fn current_at(&self, theta_rad: f64) -> f64 {
        let phase = (theta_rad + self.ramp_angle_rad).rem_euclid(TAU);
        if phase < PI {
            self.current_a
        } else {
            -self.current_a
        }
    }
}

/// The phases (rad) at which the input's straight pieces meet over one
/// period: 0, θ_s, π − θ_s, π, π + θ_s, 2π − θ_s, 2π (π splits the
/// falling side where the valve closes and the velocity has a kink).
pub fn period_breakpoints_rad(ramp_angle_rad: f64) -> [f64; 7] {
    let t = ramp_angle_rad;
    [0.0, t, PI - t, PI, PI + t, TAU - t, TAU]
}

/// Runs the rig of `file` through `periods` whole periods of the trapezoid
/// at mΩ, calling `sample(period_index, theta_rad, weight, plant_outputs)`
/// at every node of the composite Simpson rule (weights for ∫ dθ over each
/// piece, the piece's first node included with the weight of its left end).
/// Returns the plant.
fn run_periods(
    plant: &mut Plant,
    drive: &DriveParams,
    periods: u32,
    samples_per_period: usize,
    mut sample: impl FnMut(u32, f64, f64, &firmware_model::plant::Outputs),
) {
    let breaks = period_breakpoints_rad(drive.ramp_angle_rad);
    for p in 0..periods {
        for piece in breaks.windows(2) {
            let (a, b) = (piece[0], piece[1]);
            let mut n = ((samples_per_period as f64 * (b - a) / TAU).round() as usize).max(2);
            n += n % 2;
            let h = (b - a) / n as f64;
            // Left end of the piece, from the state now.
            let outputs = plant.step(0.0, &drive.inputs(a, a));
            sample(p, a, h / 3.0, &outputs);
            for j in 1..=n {
                let theta0 = a + h * (j - 1) as f64;
                let theta = if j == n { b } else { a + h * j as f64 };
                let outputs = plant.step(h / drive.omega_rad_s, &drive.inputs(theta0, theta));
                let w = if j == n {
                    h / 3.0
                } else if j % 2 == 1 {
                    4.0 * h / 3.0
                } else {
                    2.0 * h / 3.0
                };
                sample(p, theta, w, &outputs);
            }
        }
    }
}

/// What drives the spool over a step from θ₀ to θ₁.
#[derive(Debug, Clone, Copy)]
struct DriveParams {
    drive: Drive,
    y0_m: f64,
    trapezoid: Trapezoid,
    pulses: PulseTrain,
    omega_rad_s: f64,
    ramp_angle_rad: f64,
}

impl DriveParams {
    fn inputs(&self, theta0: f64, theta1: f64) -> Inputs {
        match self.drive {
            Drive::Override => Inputs::spool(self.y0_m * self.trapezoid.value(theta1)),
            // Constant over the step: steps never straddle a switch, since
            // the switching phases are breakpoints. The midpoint decides.
            Drive::Current => Inputs::current(self.pulses.current_at(0.5 * (theta0 + theta1))),
        }
    }
}

/// The piston's travel over one half period of the trapezoid of
/// `response` at mΩ on the rig of `n` (y₀ of `n`), m: the analytic
/// displacement ∫q dθ of the half wave in units of y₀, θ time base,
/// converted with dθ = Ω dτ (ξ = ∫q dτ = ∫q dθ · m/mΩ).
pub fn half_period_excursion_m(
    response: &FrequencyResponse,
    n: &Normalization,
    m_omega: f64,
) -> Result<f64, FrequencyResponseError> {
    let half = response.half_period(m_omega)?;
    let xi_half: f64 = half.displacements().iter().sum::<f64>() * n.m() / m_omega;
    Ok(n.displacement_from_xi(xi_half))
}

/// The most plant steps (samples plus internal steps) one point may take:
/// about a minute of a release build (which does some 1.5e7 a second).
pub const MAX_PLANT_STEPS_PER_POINT: f64 = 1e9;

/// Measures one point of Fig. 12 on the rig of `file` (its fidelity).
pub fn measure_point(
    file: &RigFile,
    m_omega: f64,
    config: &ExperimentConfig,
) -> Result<MeasuredPoint, ExperimentError> {
    measure_point_with_progress(file, m_omega, config, |_, _| {})
}

/// [`measure_point`], calling `progress(periods_done, periods_total)`
/// after each simulated period (settling and measuring).
pub fn measure_point_with_progress(
    file: &RigFile,
    m_omega: f64,
    config: &ExperimentConfig,
    mut progress: impl FnMut(u64, u64),
) -> Result<MeasuredPoint, ExperimentError> {
    if config.measure_periods == 0 {
        return Err(ExperimentError::BadSetting {
            field: "measure_periods",
            value: 0.0,
        });
    }
    if config.samples_per_period < 12 {
        return Err(ExperimentError::BadSetting {
            field: "samples_per_period",
            value: config.samples_per_period as f64,
        });
    }
    if !(config.settle_min_s.is_finite() && config.settle_min_s >= 0.0) {
        return Err(ExperimentError::BadSetting {
            field: "settle_min_s",
            value: config.settle_min_s,
        });
    }
    let trapezoid = Trapezoid::optimal();
    let rig = file.hydraulics;
    let y0 = rig.spool_stroke_m / trapezoid.height_ratio;
    let n = Normalization::new(&rig, y0);
    let omega = n.rad_s_from_m_omega(m_omega);
    let period_s = TAU / omega;
    // In f64 first: at a high mΩ the settling time is more periods than
    // a u32 holds. Checked before the analysis, which would fail less
    // clearly at such an mΩ.
    let settle_periods_f =
        f64::from(config.settle_periods).max((config.settle_min_s / period_s).ceil());
    let periods = settle_periods_f + f64::from(config.measure_periods);
    let internal_step_s = file.plant.internal_step_s;
    let steps = periods * (config.samples_per_period as f64 + period_s / internal_step_s);
    if steps.is_nan() || steps > MAX_PLANT_STEPS_PER_POINT {
        return Err(ExperimentError::TooLong {
            m_omega,
            steps,
            periods,
            period_s,
            samples_per_period: config.samples_per_period,
            internal_step_s,
            limit: MAX_PLANT_STEPS_PER_POINT,
        });
    }
    // Below the limit, the periods fit a u32 (1e9 steps, ≥ 12 a period).
    let settle_periods = settle_periods_f as u32;
    let total = periods as u64;
    let analytic = FrequencyResponse::new().point(m_omega)?;
    let pulses = PulseTrain::for_m_omega(file, m_omega);

    // Excursion of a half period and the stroke it needs.
    let excursion_m = half_period_excursion_m(&FrequencyResponse::new(), &n, m_omega)?;
    let mut sim_file = match config.drive {
        Drive::Override => file.clone(),
        Drive::Current => pulses.apply(file),
    };
    let needed_stroke_m = 0.6 * excursion_m;
    let stroke_lengthened = needed_stroke_m > sim_file.plant.piston_stroke_m;
    if stroke_lengthened {
        sim_file.plant.piston_stroke_m = needed_stroke_m;
    }
    let mut plant = Plant::try_from(&sim_file)?;
    let start = plant.hydraulics().state();
    plant.hydraulics_mut().set_state(HydraulicState {
        piston_position_m: -0.5 * excursion_m,
        ..start
    });

    let drive = DriveParams {
        drive: config.drive,
        y0_m: y0,
        trapezoid,
        pulses,
        omega_rad_s: omega,
        ramp_angle_rad: trapezoid.ramp_angle_rad,
    };
    run_periods(
        &mut plant,
        &drive,
        settle_periods,
        config.samples_per_period,
        |p, _, _, _| progress(u64::from(p), total),
    );
    let (mut a1, mut b1) = (0.0, 0.0);
    let mut finite = true;
    let mut max_excursion_m: f64 = 0.0;
    let (mut p_min, mut p_max) = (f64::INFINITY, f64::NEG_INFINITY);
    run_periods(
        &mut plant,
        &drive,
        config.measure_periods,
        config.samples_per_period,
        |p, theta, w, out| {
            progress(u64::from(settle_periods + p), total);
            let q = n.q_from_velocity(out.piston_velocity_m_s);
            finite &= q.is_finite();
            max_excursion_m = max_excursion_m.max(out.piston_position_m.abs());
            p_min = p_min.min(out.pressure_a_pa.min(out.pressure_b_pa));
            p_max = p_max.max(out.pressure_a_pa.max(out.pressure_b_pa));
            a1 += w * q * theta.sin();
            b1 += w * q * theta.cos();
        },
    );
    if !finite {
        return Err(ExperimentError::NotFinite { m_omega });
    }
    let norm = 1.0 / (PI * f64::from(config.measure_periods));
    let (a1, b1) = (a1 * norm, b1 * norm);
    Ok(MeasuredPoint {
        m_omega,
        frequency_hz: omega / TAU,
        measured_gain: a1.hypot(b1),
        measured_phase_rad: b1.atan2(a1),
        analytic_gain: analytic.gain,
        analytic_phase_rad: analytic.phase_rad,
        piston_stroke_m: sim_file.plant.piston_stroke_m,
        stroke_lengthened,
        max_excursion_m,
        min_chamber_pressure_pa: p_min,
        max_chamber_pressure_pa: p_max,
        settle_periods,
    })
}

/// One sample of [`pulse_train_trace`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TracePoint {
    /// Plant time, s.
    pub time_s: f64,
    /// Spool position, m.
    pub spool_m: f64,
    /// Piston velocity, m/s.
    pub piston_velocity_m_s: f64,
}

/// The spool and piston trace of the current pulse train at mΩ over
/// `periods` periods, at every sample, from the spool at rest at centre.
/// For checking the pilot's trapezoid (the ramp time the slew limit
/// predicts) and the piston against the exact solution.
pub fn pulse_train_trace(
    file: &RigFile,
    m_omega: f64,
    periods: u32,
    samples_per_period: usize,
) -> Result<(PulseTrain, Vec<TracePoint>), ExperimentError> {
    let pulses = PulseTrain::for_m_omega(file, m_omega);
    let sim_file = pulses.apply(file);
    let mut plant = Plant::try_from(&sim_file)?;
    let trapezoid = Trapezoid::optimal();
    let drive = DriveParams {
        drive: Drive::Current,
        y0_m: file.hydraulics.spool_stroke_m / trapezoid.height_ratio,
        trapezoid,
        pulses,
        omega_rad_s: pulses.omega_rad_s,
        ramp_angle_rad: trapezoid.ramp_angle_rad,
    };
    let mut trace = Vec::new();
    let mut last_t = f64::NEG_INFINITY;
    run_periods(
        &mut plant,
        &drive,
        periods,
        samples_per_period,
        |_, _, _, out| {
            if out.time_s > last_t {
                trace.push(TracePoint {
                    time_s: out.time_s,
                    spool_m: out.spool_m,
                    piston_velocity_m_s: out.piston_velocity_m_s,
                });
                last_t = out.time_s;
            }
        },
    );
    Ok((pulses, trace))
}

/// The fidelity name as on the command line.
pub fn fidelity_name(fidelity: Fidelity) -> &'static str {
    match fidelity {
        Fidelity::Paper => "paper",
        Fidelity::Compressible => "compressible",
    }
}
