//! `servod identify`'s core, sans-IO: the paper's experiment (Sec. 6,
//! Fig. 12) and step tests (Eq. 15) run open loop from a master that
//! produces the SYNC, the least-squares fit of the exact model to what the
//! position sensor reported, and the figures set beside the analysis.
//!
//! * [`plan`]: the tests, their currents and lengths, from the prior rig;
//! * [`session`]: the state machine of one cycle (hold, quiet, test,
//!   limits and faults → the safe state);
//! * [`bus`]: the [`bus::CycleBus`] trait, the loop over it, and
//!   [`bus::PairBus`], the in-process plant behind the codec;
//! * [`fundamental`]: the measured and predicted frequency-response
//!   points and step figures;
//! * [`model`], [`fit`]: the exact model of a test and the fit of the two
//!   combinations that position determines (see [`fit`] for why two).
//!
//! It lives here rather than in firmware-model because it keeps the
//! records of whole tests (thousands of samples, `Vec`) and runs the plant
//! many times per fit: firmware-model is allocation-free.

pub mod bus;
pub mod fit;
pub mod fundamental;
pub mod model;
pub mod plan;
pub mod session;

use firmware_model::analysis::frequency_response::FrequencyResponseError;
use firmware_model::rig_file::RigFile;

use firmware_model::analysis::transfer_function::{self, FirstOrder};
use firmware_model::analysis::trapezoid::Trapezoid;
use fit::{Estimate, Fit, FitError, FitSettings};
use fundamental::{FrequencyPoint, StepFigures};
use session::TestRecord;

/// A frequency point measured and as predicted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointComparison {
    /// The test's nominal mΩ (on the prior).
    pub m_omega_nominal: f64,
    /// mΩ on the fitted rig (Eq. 26, y₀ of the point).
    pub m_omega_fitted: f64,
    /// Measured.
    pub measured: FrequencyPoint,
    /// The fitted rig's analysis.
    pub fitted: FrequencyPoint,
    /// The prior's analysis.
    pub prior: FrequencyPoint,
    /// One sigma of the measured gain, 1/s
    /// ([`fundamental::point_uncertainty`]).
    pub gain_sigma_per_s: f64,
    /// One sigma of the measured phase, rad.
    pub phase_sigma_rad: f64,
}

/// A step measured and as the fitted model gives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepComparison {
    /// Measured.
    pub measured: StepFigures,
    /// The same figures of the fitted model's response.
    pub fitted: StepFigures,
}

/// The equivalent first-order transfer function of Eq. 33 for the
/// full-stroke sinusoid (y₀ = y_m / 0.962 6, the optimal trapezoid's
/// height ratio), with one-sigma uncertainties from the fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Equivalent {
    /// K_v = V/√2, 1/s (σ from V's).
    pub kv_per_s: Estimate,
    /// T_v = c y₀/3, s (σ from c's).
    pub tv_s: Estimate,
}

/// Eq. 33 of `file` at the full-stroke sinusoid.
pub fn eq33(file: &RigFile) -> FirstOrder {
    let y0 = file.hydraulics.spool_stroke_m / Trapezoid::optimal().height_ratio;
    transfer_function::sinusoid(&file.hydraulics, y0)
}

/// Everything `servod identify` reports.
#[derive(Debug, Clone, PartialEq)]
pub struct Identification {
    /// The fit.
    pub fit: Fit,
    /// Eq. 33 of the fitted rig.
    pub equivalent: Equivalent,
    /// Eq. 33 of the prior.
    pub prior_equivalent: FirstOrder,
    /// The frequency points.
    pub points: Vec<PointComparison>,
    /// The steps.
    pub steps: Vec<StepComparison>,
}

/// Why the records could not be analysed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnalysisError {
    /// The fit failed.
    #[error(transparent)]
    Fit(#[from] FitError),
    /// A point's analysis failed.
    #[error("the analysis of a frequency point failed: {0}")]
    Point(#[from] FrequencyResponseError),
}

/// Fits `records` around `prior` and sets the measured figures beside the
/// fitted and the prior's.
pub fn analyse(
    prior: &RigFile,
    records: &[TestRecord],
    period_s: f64,
    settings: &FitSettings,
    progress: impl FnMut(u32, f64),
) -> Result<Identification, AnalysisError> {
    let fit = fit::fit(prior, records, period_s, settings, progress)?;
    let mut points = Vec::new();
    let mut steps = Vec::new();
    for (record, model) in records.iter().zip(&fit.model_positions_m) {
        if let Some(measured) = fundamental::measured_point(record, period_s, prior) {
            let omega = 2.0 * core::f64::consts::PI * measured.frequency_hz;
            let fitted = fundamental::predicted_point(&fit.rig, omega, prior)?;
            let n = firmware_model::analysis::normalize::Normalization::new(
                &fit.rig.hydraulics,
                fitted.y0_m,
            );
            let m_omega_nominal = match record.test.kind {
                plan::TestKind::Frequency {
                    m_omega_nominal, ..
                } => m_omega_nominal,
                plan::TestKind::Step { .. } => f64::NAN,
            };
            let (gain_sigma_per_s, phase_sigma_rad) = fundamental::point_uncertainty(
                record,
                model,
                period_s,
                prior,
                fit.residual_rms_m,
                &fitted,
            )
            .unwrap_or((f64::NAN, f64::NAN));
            points.push(PointComparison {
                gain_sigma_per_s,
                phase_sigma_rad,
                m_omega_nominal,
                m_omega_fitted: n.m_omega_from_rad_s(omega),
                measured,
                fitted,
                prior: fundamental::predicted_point(prior, omega, prior)?,
            });
        }
        let measured = fundamental::step_figures(record, &record.positions_m, period_s);
        let fitted = fundamental::step_figures(record, model, period_s);
        if let (Some(measured), Some(fitted)) = (measured, fitted) {
            steps.push(StepComparison { measured, fitted });
        }
    }
    let e = eq33(&fit.rig);
    let v = fit.velocity_scale_per_s;
    let c = fit.mass_time_s_per_m;
    let equivalent = Equivalent {
        kv_per_s: Estimate {
            value: e.gain_per_s,
            sigma: e.gain_per_s * v.sigma / v.value,
        },
        tv_s: Estimate {
            value: e.time_constant_s,
            sigma: e.time_constant_s * c.sigma / c.value,
        },
    };
    Ok(Identification {
        fit,
        equivalent,
        prior_equivalent: eq33(prior),
        points,
        steps,
    })
}
