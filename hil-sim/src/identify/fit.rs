//! The least-squares fit of the exact model to the tests' positions
//! (Levenberg–Marquardt, two parameters, hand-written).
//!
//! **What position alone determines (Eq. 2).** With Δ = p_s − F_l/A_a the
//! normalization q = A_a v/(K_q y₀ √Δ), τ = K_q √Δ t/A_a, m = K_q² y₀ M_l/A_a³
//! turns Eq. 1 into Eq. 3, which has no parameter but m. A piston position
//! record x(t) for a known spool motion y(t) is therefore fixed by two
//! combinations only:
//!
//! * the velocity scale V = K_q √Δ / A_a (1/s; v = V y q, K_v = V/√2 of
//!   Eqs. 15, 33), and
//! * the mass time c = m/(V y₀) = K_q M_l / (A_a² √Δ) (s/m; the step's
//!   63 % time is 0.527 c y, Eq. 15, and T_v = c y₀/3, Eq. 33).
//!
//! C_q, b, ρ, A_a, p_s, F_l and M_l enter only through V and c; without a
//! static load (P_l = 0) the friction ratio F_l/(A_a p_s) is not separable
//! from p_s (Eqs. 43–46 need λ = P_l/(A_a Δ) ≠ 0). The fit varies
//! ln V and ln c; the fitted rig file carries them as the orifice width b
//! (V ∝ b) and the load mass M_l (c ∝ b M_l), every other key kept at the
//! prior's value. The offset of each test's positions is profiled out
//! (its least-squares value is the residuals' mean).
//!
//! The one-sigma uncertainties are √diag(s² (JᵀJ)⁻¹), with s² the residual
//! variance over N − 2 − (tests) degrees of freedom and J the Jacobian at
//! the solution (forward differences).

use firmware_model::rig_file::{RigFile, RigFileError};
use thiserror::Error;

use super::model::simulate;
use super::session::TestRecord;

/// Settings of the fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitSettings {
    /// Most Levenberg–Marquardt iterations.
    pub max_iterations: u32,
    /// Converged when no parameter (ln V, ln c) moves by more than this.
    pub tolerance: f64,
}

impl Default for FitSettings {
    fn default() -> Self {
        FitSettings {
            max_iterations: 40,
            tolerance: 1e-7,
        }
    }
}

/// The physical range the fitted rig must lie in.
pub const ORIFICE_WIDTH_RANGE_M: (f64, f64) = (1e-6, 0.1);
/// The load mass's physical range, kg.
pub const LOAD_MASS_RANGE_KG: (f64, f64) = (1e-3, 1e5);

/// Why the fit failed. No rig file is written from a failed fit.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FitError {
    /// Not converged.
    #[error(
        "the fit did not converge in {iterations} iterations (last step {step:e} in ln V, ln c; \
         tolerance {tolerance:e})"
    )]
    NotConverged {
        /// Iterations run.
        iterations: u32,
        /// The last step's largest component.
        step: f64,
        /// The tolerance.
        tolerance: f64,
    },
    /// A fitted parameter left its physical range.
    #[error("the fitted `{key}` = {value} is outside the physical range [{min}, {max}]")]
    OutOfRange {
        /// The rig-file key.
        key: &'static str,
        /// The value.
        value: f64,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
    },
    /// Too few samples for the parameters and the offsets.
    #[error("{samples} samples cannot determine 2 parameters and {tests} offsets")]
    TooFewSamples {
        /// Samples.
        samples: usize,
        /// Tests.
        tests: usize,
    },
    /// A candidate rig was invalid (a parameter left the rig file's ranges).
    #[error("a candidate rig is invalid: {0}")]
    Rig(#[from] RigFileError),
    /// The model gave a non-finite position.
    #[error("the model gave a non-finite position (ln V = {ln_v}, ln c = {ln_c} from the prior)")]
    NotFinite {
        /// ln V − ln V_prior.
        ln_v: f64,
        /// ln c − ln c_prior.
        ln_c: f64,
    },
}

/// A fitted value with its one-sigma uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The value.
    pub value: f64,
    /// One sigma, same unit.
    pub sigma: f64,
}

/// The result of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    /// The fitted rig file (the prior with b and M_l replaced).
    pub rig: RigFile,
    /// V = K_q √Δ / A_a, 1/s.
    pub velocity_scale_per_s: Estimate,
    /// c = K_q M_l / (A_a² √Δ), s/m.
    pub mass_time_s_per_m: Estimate,
    /// Correlation of ln V and ln c.
    pub correlation: f64,
    /// RMS of the residuals, m.
    pub residual_rms_m: f64,
    /// Largest |residual|, m.
    pub residual_max_m: f64,
    /// Samples used.
    pub samples: usize,
    /// Degrees of freedom.
    pub degrees_of_freedom: usize,
    /// Iterations.
    pub iterations: u32,
    /// The model's positions of each test at the solution (from 0), m.
    pub model_positions_m: Vec<Vec<f64>>,
}

/// c = K_q M_l / (A_a² √Δ) of a rig, s/m (Eq. 2's m / (τ-per-second · y₀)).
pub fn mass_time_s_per_m(file: &RigFile) -> f64 {
    let r = &file.hydraulics;
    let a = r.piston_area_m2;
    r.orifice_coefficient() * r.load_mass_kg / (a * a * r.effective_pressure_pa().sqrt())
}

/// The prior with ln V and ln c moved by `p` (b ∝ V, M_l ∝ c/V).
pub fn candidate(prior: &RigFile, p: [f64; 2]) -> RigFile {
    let mut f = prior.clone();
    f.hydraulics.orifice_width_m = prior.hydraulics.orifice_width_m * p[0].exp();
    f.hydraulics.load_mass_kg = prior.hydraulics.load_mass_kg * (p[1] - p[0]).exp();
    f
}

struct Problem<'a> {
    prior: &'a RigFile,
    records: &'a [TestRecord],
    period_s: f64,
}

impl Problem<'_> {
    /// Residuals (measured − x₀ − model, less each test's mean) and the
    /// model's positions.
    fn residuals(&self, p: [f64; 2]) -> Result<(Vec<f64>, Vec<Vec<f64>>), FitError> {
        let file = candidate(self.prior, p);
        let mut all = Vec::new();
        let mut models = Vec::with_capacity(self.records.len());
        for record in self.records {
            let mut model = Vec::with_capacity(record.positions_m.len());
            simulate(&file, record, self.period_s, &mut model)?;
            let x0 = record.positions_m[0];
            let start = all.len();
            for (x, m) in record.positions_m.iter().zip(&model) {
                all.push(x - x0 - m);
            }
            let r = &mut all[start..];
            let mean = r.iter().sum::<f64>() / r.len() as f64;
            for v in r.iter_mut() {
                *v -= mean;
            }
            models.push(model);
        }
        if all.iter().any(|r| !r.is_finite()) {
            return Err(FitError::NotFinite {
                ln_v: p[0],
                ln_c: p[1],
            });
        }
        Ok((all, models))
    }

    fn jacobian(&self, p: [f64; 2], r: &[f64]) -> Result<Vec<[f64; 2]>, FitError> {
        let h = 1e-6;
        let mut j = vec![[0.0; 2]; r.len()];
        for (i, col) in [0usize, 1].into_iter().enumerate() {
            let mut q = p;
            q[col] += h;
            let (rq, _) = self.residuals(q)?;
            for (row, (a, b)) in j.iter_mut().zip(rq.iter().zip(r)) {
                row[i] = (a - b) / h;
            }
        }
        Ok(j)
    }
}

fn normal_equations(j: &[[f64; 2]], r: &[f64]) -> ([[f64; 2]; 2], [f64; 2]) {
    let mut a = [[0.0; 2]; 2];
    let mut g = [0.0; 2];
    for (row, ri) in j.iter().zip(r) {
        for k in 0..2 {
            g[k] += row[k] * ri;
            for l in 0..2 {
                a[k][l] += row[k] * row[l];
            }
        }
    }
    (a, g)
}

fn solve2(a: [[f64; 2]; 2], b: [f64; 2]) -> Option<[f64; 2]> {
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    if det.abs() <= f64::MIN_POSITIVE || !det.is_finite() {
        return None;
    }
    Some([
        (b[0] * a[1][1] - b[1] * a[0][1]) / det,
        (a[0][0] * b[1] - a[1][0] * b[0]) / det,
    ])
}

fn sum_sq(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// Fits the records (positions at the SYNCs of each test, currents of each
/// cycle) with the exact model around `prior`, reporting each iteration to
/// `progress(iteration, rms_m)`.
pub fn fit(
    prior: &RigFile,
    records: &[TestRecord],
    period_s: f64,
    settings: &FitSettings,
    mut progress: impl FnMut(u32, f64),
) -> Result<Fit, FitError> {
    let problem = Problem {
        prior,
        records,
        period_s,
    };
    let samples: usize = records.iter().map(|r| r.positions_m.len()).sum();
    if samples <= 2 + records.len() {
        return Err(FitError::TooFewSamples {
            samples,
            tests: records.len(),
        });
    }
    let dof = samples - 2 - records.len();
    let mut p = [0.0; 2];
    let (mut r, mut models) = problem.residuals(p)?;
    let mut cost = sum_sq(&r);
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut last_step = f64::INFINITY;
    let mut converged = false;
    while iterations < settings.max_iterations {
        iterations += 1;
        let j = problem.jacobian(p, &r)?;
        let (a, g) = normal_equations(&j, &r);
        let mut accepted = false;
        for _ in 0..30 {
            let damped = [
                [a[0][0] * (1.0 + lambda), a[0][1]],
                [a[1][0], a[1][1] * (1.0 + lambda)],
            ];
            let Some(d) = solve2(damped, [-g[0], -g[1]]) else {
                lambda *= 10.0;
                continue;
            };
            // One step at most doubles or halves V or c.
            let scale = (d[0].abs().max(d[1].abs()) / core::f64::consts::LN_2).max(1.0);
            let d = [d[0] / scale, d[1] / scale];
            let q = [p[0] + d[0], p[1] + d[1]];
            match problem.residuals(q) {
                Ok((rq, mq)) if sum_sq(&rq) <= cost => {
                    last_step = d[0].abs().max(d[1].abs());
                    cost = sum_sq(&rq);
                    (p, r, models) = (q, rq, mq);
                    lambda = (lambda / 10.0).max(1e-12);
                    accepted = true;
                    break;
                }
                _ => lambda *= 10.0,
            }
        }
        progress(iterations, (cost / samples as f64).sqrt());
        if !accepted || last_step < settings.tolerance {
            // No downhill step at any damping: a minimum to round-off.
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(FitError::NotConverged {
            iterations,
            step: last_step,
            tolerance: settings.tolerance,
        });
    }
    let rig = candidate(prior, p);
    let b = rig.hydraulics.orifice_width_m;
    if !(ORIFICE_WIDTH_RANGE_M.0..=ORIFICE_WIDTH_RANGE_M.1).contains(&b) {
        return Err(FitError::OutOfRange {
            key: "hydraulics.orifice_width_m",
            value: b,
            min: ORIFICE_WIDTH_RANGE_M.0,
            max: ORIFICE_WIDTH_RANGE_M.1,
        });
    }
    let m = rig.hydraulics.load_mass_kg;
    if !(LOAD_MASS_RANGE_KG.0..=LOAD_MASS_RANGE_KG.1).contains(&m) {
        return Err(FitError::OutOfRange {
            key: "hydraulics.load_mass_kg",
            value: m,
            min: LOAD_MASS_RANGE_KG.0,
            max: LOAD_MASS_RANGE_KG.1,
        });
    }
    rig.validate()?;
    let j = problem.jacobian(p, &r)?;
    let (a, _) = normal_equations(&j, &r);
    let s2 = cost / dof as f64;
    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
    let cov = [
        [a[1][1] / det * s2, -a[0][1] / det * s2],
        [-a[1][0] / det * s2, a[0][0] / det * s2],
    ];
    let (sv, sc) = (cov[0][0].max(0.0).sqrt(), cov[1][1].max(0.0).sqrt());
    let v = rig.hydraulics.tau_per_second();
    let c = mass_time_s_per_m(&rig);
    Ok(Fit {
        velocity_scale_per_s: Estimate {
            value: v,
            sigma: v * sv,
        },
        mass_time_s_per_m: Estimate {
            value: c,
            sigma: c * sc,
        },
        correlation: cov[0][1] / (sv * sc),
        residual_rms_m: (cost / samples as f64).sqrt(),
        residual_max_m: r.iter().fold(0.0, |m, v| m.max(v.abs())),
        samples,
        degrees_of_freedom: dof,
        iterations,
        model_positions_m: models,
        rig,
    })
}
