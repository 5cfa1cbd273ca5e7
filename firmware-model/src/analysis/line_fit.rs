//! Approximating a sampled input by connected straight lines, by the
//! paper's principle (Sec. 3): the integrated squared error between the
//! input and its approximation is a minimum.
//!
//! The input is the polyline through the samples; the approximation is the
//! continuous polyline through (knot_k, c_k). Writing it in the hat-function
//! basis φ_k, the error ∫(y − Σ c_k φ_k)² dt is least when G c = r with
//! G_jk = ∫ φ_j φ_k (tridiagonal: h/3 on the diagonal sums, h/6 beside it)
//! and r_k = ∫ y φ_k, both integrated exactly (products of linear functions
//! on the merged grid). The system is solved by the Thomas algorithm in
//! caller-provided memory.

use thiserror::Error;

/// Why a fit cannot be made.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum FitError {
    /// Samples and values differ in number, or there are fewer than two.
    #[error(
        "need at least two samples with one value each, got {times} times and {values} values"
    )]
    BadSamples {
        /// Number of times.
        times: usize,
        /// Number of values.
        values: usize,
    },
    /// Knots must number ≥ 2, increase strictly and span the samples exactly.
    #[error("knots must increase strictly from the first to the last sample time (problem at knot {index})")]
    BadKnots {
        /// Index of the offending knot.
        index: usize,
    },
    /// Sample times must increase strictly.
    #[error("sample times must increase strictly (problem at sample {index})")]
    TimeNotIncreasing {
        /// Index of the offending sample.
        index: usize,
    },
    /// The output or scratch slice is too short.
    #[error("buffer too short: need {needed}, got {got}")]
    BufferTooShort {
        /// Required length.
        needed: usize,
        /// Given length.
        got: usize,
    },
}

/// ∫_a^b f g for f, g linear with end values (fa, fb), (ga, gb).
fn product_integral(width: f64, fa: f64, fb: f64, ga: f64, gb: f64) -> f64 {
    width / 6.0 * (2.0 * fa * ga + fa * gb + fb * ga + 2.0 * fb * gb)
}

/// The root-mean-square error of a fit over `duration_s`, from the
/// integrated squared error [`fit_lines`] returns: √(∫(y − fit)² dt / T).
pub fn rms_error(integrated_squared_error: f64, duration_s: f64) -> f64 {
    libm::sqrt(integrated_squared_error / duration_s)
}

/// Fits the polyline (`times`, `values`) by a continuous polyline with the
/// given `knots`. Writes the knot values into `knot_values` (len = knots)
/// and returns the minimal integrated squared error ∫(y − fit)² dt.
/// `scratch` must hold 2 × knots values.
pub fn fit_lines(
    times: &[f64],
    values: &[f64],
    knots: &[f64],
    knot_values: &mut [f64],
    scratch: &mut [f64],
) -> Result<f64, FitError> {
    let (n, k) = (times.len(), knots.len());
    if n < 2 || values.len() != n {
        return Err(FitError::BadSamples {
            times: n,
            values: values.len(),
        });
    }
    if let Some(index) =
        (1..n).find(|&i| times[i].partial_cmp(&times[i - 1]) != Some(core::cmp::Ordering::Greater))
    {
        return Err(FitError::TimeNotIncreasing { index });
    }
    if k < 2 || knots[0] != times[0] || knots[k - 1] != times[n - 1] {
        return Err(FitError::BadKnots { index: 0 });
    }
    if let Some(index) =
        (1..k).find(|&i| knots[i].partial_cmp(&knots[i - 1]) != Some(core::cmp::Ordering::Greater))
    {
        return Err(FitError::BadKnots { index });
    }
    if knot_values.len() < k {
        return Err(FitError::BufferTooShort {
            needed: k,
            got: knot_values.len(),
        });
    }
    if scratch.len() < 2 * k {
        return Err(FitError::BufferTooShort {
            needed: 2 * k,
            got: scratch.len(),
        });
    }
    let (upper, rhs) = scratch.split_at_mut(k);
    let rhs = &mut rhs[..k];
    rhs.iter_mut().for_each(|r| *r = 0.0);
    // r_k and ∫y² over the merged grid of sample times and knots.
    let y_at = |i: usize, t: f64| {
        let w = (t - times[i]) / (times[i + 1] - times[i]);
        values[i] + w * (values[i + 1] - values[i])
    };
    let (mut i, mut j) = (0usize, 0usize);
    let mut a = times[0];
    let mut y_squared = 0.0;
    while i + 1 < n && j + 1 < k {
        let b = libm::fmin(times[i + 1], knots[j + 1]);
        let (ya, yb) = (y_at(i, a), y_at(i, b));
        let h = knots[j + 1] - knots[j];
        let up = |t: f64| (t - knots[j]) / h;
        let (pa, pb) = (up(a), up(b));
        let width = b - a;
        rhs[j] += product_integral(width, ya, yb, 1.0 - pa, 1.0 - pb);
        rhs[j + 1] += product_integral(width, ya, yb, pa, pb);
        y_squared += product_integral(width, ya, yb, ya, yb);
        if b >= times[i + 1] {
            i += 1;
        }
        if b >= knots[j + 1] {
            j += 1;
        }
        a = b;
    }
    // Thomas algorithm on G c = r.
    let h = |j: usize| knots[j + 1] - knots[j];
    let diag = |j: usize| {
        let left = if j > 0 { h(j - 1) } else { 0.0 };
        let right = if j + 1 < k { h(j) } else { 0.0 };
        (left + right) / 3.0
    };
    let off = |j: usize| h(j) / 6.0; // G_{j, j+1}
    let mut denom = diag(0);
    upper[0] = off(0) / denom;
    knot_values[0] = rhs[0] / denom;
    for j in 1..k {
        denom = diag(j) - off(j - 1) * upper[j - 1];
        if j + 1 < k {
            upper[j] = off(j) / denom;
        }
        knot_values[j] = (rhs[j] - off(j - 1) * knot_values[j - 1]) / denom;
    }
    for j in (0..k - 1).rev() {
        knot_values[j] -= upper[j] * knot_values[j + 1];
    }
    // At the optimum the error is ∫y² − cᵀr.
    let explained: f64 = knot_values[..k]
        .iter()
        .zip(rhs.iter())
        .map(|(c, r)| c * r)
        .sum();
    Ok(libm::fmax(y_squared - explained, 0.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rms_error_of_a_constant_offset_is_the_offset() {
        // y = 1 fitted by 0 over 4 s: ∫1² dt = 4, so the rms error is 1.
        assert_eq!(rms_error(4.0, 4.0), 1.0);
        assert_eq!(rms_error(0.0, 2.0), 0.0);
    }

    #[test]
    fn reproduces_a_polyline_whose_corners_are_knots() {
        let times = [0.0, 1.0, 2.0, 3.0, 4.0];
        let values = [0.0, 2.0, 1.0, 1.0, -1.0];
        let knots = [0.0, 1.0, 2.0, 4.0];
        let mut c = [0.0; 4];
        let mut scratch = [0.0; 8];
        // (3, 1) lies on the line from (2, 1) to (4, −1)? No: that line is 0
        // at 3, so the fit is not exact; with knot 3 added it is.
        let err = fit_lines(&times, &values, &knots, &mut c, &mut scratch).unwrap();
        assert!(err > 1e-3);
        let knots = [0.0, 1.0, 2.0, 3.0, 4.0];
        let mut c = [0.0; 5];
        let mut scratch = [0.0; 10];
        let err = fit_lines(&times, &values, &knots, &mut c, &mut scratch).unwrap();
        assert!(err < 1e-24);
        for (ci, vi) in c.iter().zip(values.iter()) {
            assert!((ci - vi).abs() < 1e-12);
        }
    }

    #[test]
    fn fit_is_a_least_squares_minimum() {
        // A finely sampled sine fitted by 5 lines: perturbing any knot value
        // increases the (numerically integrated) squared error.
        let n = 401;
        let times: [f64; 401] =
            core::array::from_fn(|i| i as f64 * core::f64::consts::PI / (n - 1) as f64);
        let values: [f64; 401] = core::array::from_fn(|i| libm::sin(times[i]));
        let knots: [f64; 6] = core::array::from_fn(|i| i as f64 * core::f64::consts::PI / 5.0);
        let mut c = [0.0; 6];
        let mut scratch = [0.0; 12];
        let err = fit_lines(&times, &values, &knots, &mut c, &mut scratch).unwrap();
        // Simpson's rule is exact here: (y − fit)² is quadratic on each
        // sample interval, and every knot is a sample time.
        let ise = |c: &[f64; 6]| {
            let mut s = 0.0;
            for i in 0..n - 1 {
                let mid = 0.5 * (times[i] + times[i + 1]);
                let seg = ((mid / (core::f64::consts::PI / 5.0)) as usize).min(4);
                let fit = |t: f64| {
                    let w = (t - knots[seg]) / (knots[seg + 1] - knots[seg]);
                    c[seg] + w * (c[seg + 1] - c[seg])
                };
                let e = |t: f64, y: f64| (y - fit(t)) * (y - fit(t));
                let ym = 0.5 * (values[i] + values[i + 1]);
                let h = times[i + 1] - times[i];
                s += h / 6.0
                    * (e(times[i], values[i]) + 4.0 * e(mid, ym) + e(times[i + 1], values[i + 1]));
            }
            s
        };
        let base = ise(&c);
        assert!((base - err).abs() < 1e-9 * err, "{base} vs {err}");
        for j in 0..6 {
            for d in [-1e-3, 1e-3] {
                let mut p = c;
                p[j] += d;
                assert!(ise(&p) > base);
            }
        }
    }

    #[test]
    fn rejects_bad_input() {
        let mut c = [0.0; 2];
        let mut s = [0.0; 4];
        assert!(matches!(
            fit_lines(&[0.0, 0.0], &[1.0, 2.0], &[0.0, 0.0], &mut c, &mut s),
            Err(FitError::TimeNotIncreasing { index: 1 })
        ));
        assert!(matches!(
            fit_lines(&[0.0, 1.0], &[1.0], &[0.0, 1.0], &mut c, &mut s),
            Err(FitError::BadSamples { .. })
        ));
        assert!(matches!(
            fit_lines(&[0.0, 1.0], &[1.0, 2.0], &[0.0, 0.5], &mut c, &mut s),
            Err(FitError::BadKnots { .. })
        ));
    }
}
