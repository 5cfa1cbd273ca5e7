//! The least-squares fit of the exact model to the tests' positions
//! (Levenberg–Marquardt, two or three parameters, hand-written).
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
//! from p_s. The fit varies ln V and ln c; the fitted rig file carries them
//! as the orifice width b (V ∝ b) and the load mass M_l (c ∝ b M_l), every
//! other key kept at the prior's value.
//!
//! **With a static load** (the prior's P_l > 0, known: a weight on a
//! vertical cylinder), Eq. 43 brings in λ = P_l/(A_a Δ) (Eq. 45): the
//! half waves and steps with and against the load differ, and Δ becomes
//! the third parameter (ln Δ), written as the friction
//! F_l = A_a (p_s − Δ) with the prior's p_s and A_a (b ∝ V/√Δ,
//! M_l ∝ c √Δ/K_q). The offset of each test's positions is profiled out
//! (its least-squares value is the residuals' mean).
//!
//! The one-sigma uncertainties are √diag(s² (JᵀJ)⁻¹), with s² the residual
//! variance over N − (parameters) − (tests) degrees of freedom and J the Jacobian at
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
    /// Converged when no parameter (ln V, ln c, ln Δ) moves by more than this.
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
    /// The Jacobian is singular: the tests do not determine the parameters.
    #[error("the measurements do not determine the parameters (singular normal equations)")]
    NotDetermined,
    /// A candidate rig was invalid (a parameter left the rig file's ranges).
    #[error("a candidate rig is invalid: {0}")]
    Rig(#[from] RigFileError),
    /// The model gave a non-finite position.
    #[error(
        "the model gave a non-finite position (ln V = {ln_v}, ln c = {ln_c} from the prior's)"
    )]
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
    /// The fitted rig file (the prior with b and M_l, and with a static
    /// load F_l, replaced).
    pub rig: RigFile,
    /// V = K_q √Δ / A_a, 1/s.
    pub velocity_scale_per_s: Estimate,
    /// c = K_q M_l / (A_a² √Δ), s/m.
    pub mass_time_s_per_m: Estimate,
    /// Correlation of ln V and ln c.
    pub correlation: f64,
    /// Δ = p_s − F_l/A_a, Pa, when a static load made it identifiable.
    pub effective_pressure_pa: Option<Estimate>,
    /// F_l = A_a (p_s − Δ) with the prior's p_s and A_a, N, likewise.
    pub friction_n: Option<Estimate>,
    /// RMS of the residuals, m.
    pub residual_rms_m: f64,
    /// Largest |residual|, m.
    pub residual_max_m: f64,
    /// RMS of each test's residuals, in the records' order, m.
    pub test_residual_rms_m: Vec<f64>,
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

/// Most parameters: ln V, ln c and, with a static load, ln Δ.
pub const MAX_PARAMETERS: usize = 3;

/// The parameters the fit varies for `prior`: 2 (ln V, ln c), or 3 (and
/// ln Δ) when the prior carries a static load P_l > 0, which makes
/// λ = P_l/(A_a Δ) and with it Δ = p_s − F_l/A_a identifiable (Eqs. 43–45).
pub fn parameter_count(prior: &RigFile) -> usize {
    if prior.hydraulics.static_load_n > 0.0 {
        3
    } else {
        2
    }
}

/// The prior with ln V, ln c (and ln Δ) moved by `p`: b ∝ V/√Δ,
/// M_l ∝ c √Δ / K_q, F_l = A_a (p_s − Δ).
pub fn candidate(prior: &RigFile, p: [f64; MAX_PARAMETERS]) -> RigFile {
    let mut f = prior.clone();
    let h = &prior.hydraulics;
    f.hydraulics.orifice_width_m = h.orifice_width_m * (p[0] - 0.5 * p[2]).exp();
    f.hydraulics.load_mass_kg = h.load_mass_kg * (p[1] - p[0] + p[2]).exp();
    if p[2] != 0.0 {
        let delta = h.effective_pressure_pa() * p[2].exp();
        f.hydraulics.friction_n = h.piston_area_m2 * (h.supply_pressure_pa - delta);
    }
    f
}

struct Problem<'a> {
    prior: &'a RigFile,
    n: usize,
    records: &'a [TestRecord],
    period_s: f64,
}

impl Problem<'_> {
    /// Residuals (measured − x₀ − model, less each test's mean) and the
    /// model's positions.
    fn residuals(&self, p: [f64; MAX_PARAMETERS]) -> Result<(Vec<f64>, Vec<Vec<f64>>), FitError> {
        let file = candidate(self.prior, p);
        file.validate()?;
        let mut all = Vec::new();
        let mut models = Vec::with_capacity(self.records.len());
        for record in self.records {
            let mut model = Vec::with_capacity(record.positions_m.len());
            simulate(&file, record, self.period_s, &mut model)?;
            // The offset is profiled out, so any sample can be the origin;
            // a missing sample (NaN) has a zero residual and no weight.
            let x0 = record.positions_m.iter().copied().find(|x| x.is_finite());
            let x0 = x0.unwrap_or(0.0);
            let start = all.len();
            for (x, m) in record.positions_m.iter().zip(&model) {
                all.push(x - x0 - m);
            }
            let r = &mut all[start..];
            let (sum, count) = r
                .iter()
                .filter(|v| !v.is_nan())
                .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
            let mean = sum / count.max(1) as f64;
            for (v, x) in r.iter_mut().zip(&record.positions_m) {
                *v = if x.is_nan() { 0.0 } else { *v - mean };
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

    fn jacobian(&self, p: [f64; MAX_PARAMETERS], r: &[f64]) -> Result<Vec<Row>, FitError> {
        let h = 1e-6;
        let mut j = vec![[0.0; MAX_PARAMETERS]; r.len()];
        for col in 0..self.n {
            let mut q = p;
            q[col] += h;
            let (rq, _) = self.residuals(q)?;
            for (row, (a, b)) in j.iter_mut().zip(rq.iter().zip(r)) {
                row[col] = (a - b) / h;
            }
        }
        Ok(j)
    }
}

type Row = [f64; MAX_PARAMETERS];
type Square = [[f64; MAX_PARAMETERS]; MAX_PARAMETERS];

fn normal_equations(j: &[Row], r: &[f64], n: usize) -> (Square, Row) {
    let mut a = [[0.0; MAX_PARAMETERS]; MAX_PARAMETERS];
    let mut g = [0.0; MAX_PARAMETERS];
    for (row, ri) in j.iter().zip(r) {
        for k in 0..n {
            g[k] += row[k] * ri;
            for l in 0..n {
                a[k][l] += row[k] * row[l];
            }
        }
    }
    (a, g)
}

/// Solves the leading n × n system `a x = b` by Gaussian elimination with
/// partial pivoting; `None` when it is singular.
fn solve(mut a: Square, mut b: Row, n: usize) -> Option<Row> {
    for c in 0..n {
        let pivot = (c..n).max_by(|&i, &k| a[i][c].abs().total_cmp(&a[k][c].abs()))?;
        if !(a[pivot][c].abs() > f64::MIN_POSITIVE && a[pivot][c].is_finite()) {
            return None;
        }
        a.swap(c, pivot);
        b.swap(c, pivot);
        let (top, below) = a.split_at_mut(c + 1);
        let pivot_row = &top[c];
        for (i, row) in below.iter_mut().enumerate().take(n - c - 1) {
            let f = row[c] / pivot_row[c];
            for (x, p) in row[c..n].iter_mut().zip(&pivot_row[c..n]) {
                *x -= f * p;
            }
            b[c + 1 + i] -= f * b[c];
        }
    }
    let mut x = [0.0; MAX_PARAMETERS];
    for c in (0..n).rev() {
        let tail: f64 = (c + 1..n).map(|k| a[c][k] * x[k]).sum();
        x[c] = (b[c] - tail) / a[c][c];
    }
    Some(x)
}

/// The inverse of the leading n × n block, column by column.
fn inverse(a: Square, n: usize) -> Option<Square> {
    let mut inv = [[0.0; MAX_PARAMETERS]; MAX_PARAMETERS];
    for c in 0..n {
        let mut e = [0.0; MAX_PARAMETERS];
        e[c] = 1.0;
        let x = solve(a, e, n)?;
        for r in 0..n {
            inv[r][c] = x[r];
        }
    }
    Some(inv)
}

/// Refuses a fitted rig whose b or M_l left its physical range (naming
/// the key and the value), or that the rig file does not accept.
fn check_physical(rig: &RigFile) -> Result<(), FitError> {
    let h = &rig.hydraulics;
    for (key, value, (min, max)) in [
        (
            "hydraulics.orifice_width_m",
            h.orifice_width_m,
            ORIFICE_WIDTH_RANGE_M,
        ),
        (
            "hydraulics.load_mass_kg",
            h.load_mass_kg,
            LOAD_MASS_RANGE_KG,
        ),
    ] {
        if !(min..=max).contains(&value) {
            return Err(FitError::OutOfRange {
                key,
                value,
                min,
                max,
            });
        }
    }
    rig.validate()?;
    Ok(())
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
    let n = parameter_count(prior);
    let problem = Problem {
        prior,
        n,
        records,
        period_s,
    };
    let samples: usize = records
        .iter()
        .map(|r| r.positions_m.iter().filter(|x| x.is_finite()).count())
        .sum();
    if samples <= n + records.len() {
        return Err(FitError::TooFewSamples {
            samples,
            tests: records.len(),
        });
    }
    let dof = samples - n - records.len();
    let mut p = [0.0; MAX_PARAMETERS];
    let (mut r, mut models) = problem.residuals(p)?;
    let mut cost = sum_sq(&r);
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut last_step = f64::INFINITY;
    let mut converged = false;
    while iterations < settings.max_iterations {
        iterations += 1;
        let j = problem.jacobian(p, &r)?;
        let (a, g) = normal_equations(&j, &r, n);
        let mut accepted = false;
        for _ in 0..30 {
            let mut damped = a;
            for (k, row) in damped.iter_mut().enumerate().take(n) {
                row[k] *= 1.0 + lambda;
            }
            let minus_g = g.map(|v| -v);
            let Some(d) = solve(damped, minus_g, n) else {
                lambda *= 10.0;
                continue;
            };
            // One step at most doubles or halves V, c or Δ.
            let largest = d.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
            let scale = (largest / core::f64::consts::LN_2).max(1.0);
            let d = d.map(|v| v / scale);
            let mut q = p;
            for k in 0..n {
                q[k] += d[k];
            }
            match problem.residuals(q) {
                Ok((rq, mq)) if sum_sq(&rq) <= cost => {
                    last_step = largest / scale;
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
    check_physical(&rig)?;
    let j = problem.jacobian(p, &r)?;
    let (a, _) = normal_equations(&j, &r, n);
    let s2 = cost / dof as f64;
    let Some(inv) = inverse(a, n) else {
        return Err(FitError::NotDetermined);
    };
    let cov = inv.map(|row| row.map(|v| v * s2));
    let sigma = |k: usize| {
        if k < n {
            cov[k][k].max(0.0).sqrt()
        } else {
            0.0
        }
    };
    let (sv, sc, sd) = (sigma(0), sigma(1), sigma(2));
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
        effective_pressure_pa: (n == 3).then(|| {
            let delta = rig.hydraulics.effective_pressure_pa();
            Estimate {
                value: delta,
                sigma: delta * sd,
            }
        }),
        friction_n: (n == 3).then(|| Estimate {
            value: rig.hydraulics.friction_n,
            sigma: rig.hydraulics.piston_area_m2 * rig.hydraulics.effective_pressure_pa() * sd,
        }),
        residual_rms_m: (cost / samples as f64).sqrt(),
        residual_max_m: r.iter().fold(0.0, |m, v| m.max(v.abs())),
        test_residual_rms_m: {
            let mut start = 0;
            records
                .iter()
                .map(|rec| {
                    let part = &r[start..start + rec.positions_m.len()];
                    start += rec.positions_m.len();
                    let n = rec.positions_m.iter().filter(|x| x.is_finite()).count();
                    (sum_sq(part) / n.max(1) as f64).sqrt()
                })
                .collect()
        },
        samples,
        degrees_of_freedom: dof,
        iterations,
        model_positions_m: models,
        rig,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fitted_rig_outside_the_physical_range_is_named() {
        let mut rig = RigFile::FIG11;
        rig.hydraulics.load_mass_kg = 3e5;
        let err = check_physical(&rig).unwrap_err();
        assert_eq!(
            err.to_string(),
            "the fitted `hydraulics.load_mass_kg` = 300000 is outside the physical range \
             [0.001, 100000]"
        );
        rig.hydraulics.load_mass_kg = 10.0;
        rig.hydraulics.orifice_width_m = 1e-7;
        assert!(matches!(
            check_physical(&rig),
            Err(FitError::OutOfRange {
                key: "hydraulics.orifice_width_m",
                ..
            })
        ));
        // The candidate of a large ln Δ would need a negative friction.
        let mut loaded = RigFile::FIG11;
        loaded.hydraulics.static_load_n = 60.0;
        let c = candidate(&loaded, [0.0, 0.0, 1.0]);
        assert!(matches!(check_physical(&c), Err(FitError::Rig(_))));
    }

    #[test]
    fn the_small_solver_inverts_what_it_solves() {
        let a = [[4.0, 1.0, 2.0], [1.0, 3.0, 0.5], [2.0, 0.5, 5.0]];
        let x = solve(a, [1.0, 2.0, 3.0], 3).unwrap();
        for (row, b) in a.iter().zip([1.0, 2.0, 3.0]) {
            let ax: f64 = row.iter().zip(&x).map(|(a, x)| a * x).sum();
            assert!((ax - b).abs() < 1e-12);
        }
        let inv = inverse(a, 3).unwrap();
        for (i, row) in a.iter().enumerate() {
            for j in 0..3 {
                let e: f64 = row
                    .iter()
                    .zip(&inv)
                    .map(|(a, inv_row)| a * inv_row[j])
                    .sum();
                assert!((e - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
        // Only the leading block is used.
        let two = solve(a, [1.0, 2.0, 99.0], 2).unwrap();
        assert!((4.0 * two[0] + two[1] - 1.0).abs() < 1e-12 && two[2] == 0.0);
        assert!(solve([[1.0, 2.0, 0.0], [2.0, 4.0, 0.0], [0.0; 3]], [1.0; 3], 2).is_none());
    }
}
