//! The one non-elementary integral of the exact solutions, in closed form.
//!
//! Integrating the general opening and closing solutions (Eqs. 5 and 11) for
//! the piston displacement (Eq. 34) leads to
//!
//! ```text
//! J = ∫ t / (1 + U_ref · (t / t_ref)^p) dt,      p > 1,
//! ```
//!
//! which the substitution u = |U_ref| (t/t_ref)^p turns into an incomplete
//! beta function, `t dt = (t_ref² / p) |U_ref|^(−2/p) u^(b−1) du` with
//! b = 2/p. This module evaluates it by convergent power series (Gauss's
//! hypergeometric series of the incomplete beta function) after mapping every
//! range onto an argument ≤ ½, so that each series converges at least like
//! 2⁻ⁿ. No quadrature is involved.

/// Terms beyond this many are never needed for arguments ≤ ½ (2⁻¹²⁰ ≪ ε).
const MAX_TERMS: usize = 400;

/// Every argument is carried as its natural logarithm: for large p, u spans
/// hundreds of decades (u ∝ t^p) and would under- or overflow, while the
/// integrand's u^(b−1) with small b = 2/p still gives u ≈ 0 a finite weight.
type Log = f64;

/// `(x1^e − x0^e) / e` from ln x0 ≤ ln x1 (ln x0 may be −∞ when e > 0),
/// exact in the limit e → 0, where it is ln(x1/x0).
fn power_difference_over_exponent(e: f64, ln_x0: Log, ln_x1: Log) -> f64 {
    if ln_x0 == f64::NEG_INFINITY {
        return libm::exp(e * ln_x1) / e;
    }
    let log_ratio = ln_x1 - ln_x0;
    if e == 0.0 {
        return log_ratio;
    }
    // Scale by the larger power so that expm1's argument is ≤ 0 and nothing
    // overflows for large |e|.
    if e > 0.0 {
        -libm::exp(e * ln_x1) * libm::expm1(-e * log_ratio) / e
    } else {
        libm::exp(e * ln_x0) * libm::expm1(e * log_ratio) / e
    }
}

/// Sums `Σ_n c_n · f(n)` until the terms no longer matter.
fn sum_series(mut term: impl FnMut(usize) -> f64) -> f64 {
    let mut sum = 0.0;
    for n in 0..MAX_TERMS {
        let t = term(n);
        sum += t;
        if n > 2 && libm::fabs(t) <= 1e-17 * libm::fabs(sum) {
            break;
        }
    }
    sum
}

/// `∫_{x0}^{x1} x^(s−1) (1 − x)^(−s) dx` for 0 ≤ x0 ≤ x1 ≤ ½
/// (x0 > 0 when s ≤ 0), by the binomial series of (1 − x)^(−s).
fn beta_kernel(s: f64, ln_x0: Log, ln_x1: Log) -> f64 {
    if ln_x1 <= ln_x0 {
        return 0.0;
    }
    let mut coefficient = 1.0; // (s)_n / n!
    sum_series(|n| {
        let nf = n as f64;
        if n > 0 {
            coefficient *= (s + nf - 1.0) / nf;
        }
        coefficient * power_difference_over_exponent(s + nf, ln_x0, ln_x1)
    })
}

/// ln(u / (1 + u)) from ln u.
fn ln_u_over_one_plus_u(ln_u: Log) -> Log {
    if ln_u == f64::NEG_INFINITY {
        return ln_u;
    }
    ln_u - ln_one_plus_u(ln_u)
}

/// ln(1 + u) from ln u, without overflow.
fn ln_one_plus_u(ln_u: Log) -> Log {
    if ln_u > 0.0 {
        ln_u + libm::log1p(libm::exp(-ln_u))
    } else {
        libm::log1p(libm::exp(ln_u))
    }
}

/// `∫_{u0}^{u1} u^(b−1) / (1 + u) du` for 0 ≤ u0 ≤ u1 (u1 may be +∞ when
/// b < 1).
fn plus_kernel(b: f64, ln_u0: Log, ln_u1: Log) -> f64 {
    // u ≤ 1: x = u/(1+u) ∈ [0, ½] gives x^(b−1)(1−x)^(−b) dx.
    // u ≥ 1: x = 1/(1+u) ∈ (0, ½] gives x^(−b)(1−x)^(b−1) dx, i.e. s = 1 − b.
    let low = if ln_u0 < 0.0 {
        let top = libm::fmin(ln_u1, 0.0);
        beta_kernel(b, ln_u_over_one_plus_u(ln_u0), ln_u_over_one_plus_u(top))
    } else {
        0.0
    };
    let high = if ln_u1 > 0.0 {
        let bottom = libm::fmax(ln_u0, 0.0);
        beta_kernel(1.0 - b, -ln_one_plus_u(ln_u1), -ln_one_plus_u(bottom))
    } else {
        0.0
    };
    low + high
}

/// `∫_{u0}^{u1} u^(s−1) / (1 − u) du` for 0 ≤ u0 ≤ u1 < 1 (u0 > 0 when s ≤ 0).
fn minus_kernel_below_one(s: f64, ln_u0: Log, ln_u1: Log) -> f64 {
    let ln_half = -core::f64::consts::LN_2;
    // u ≤ ½: geometric series Σ_k u^(s−1+k).
    let low = if ln_u0 < ln_half {
        let top = libm::fmin(ln_u1, ln_half);
        sum_series(|k| power_difference_over_exponent(s + k as f64, ln_u0, top))
    } else {
        0.0
    };
    // u ≥ ½: x = 1 − u ∈ (0, ½], integrand (1−x)^(s−1)/x
    //   = 1/x + Σ_{n≥1} (1−s)_n x^(n−1)/n!.
    let high = if ln_u1 > ln_half {
        let x_hi = -libm::expm1(libm::fmax(ln_u0, ln_half)); // larger x, smaller u
        let x_lo = -libm::expm1(ln_u1);
        let mut coefficient = 1.0; // (1−s)_n / n!
        libm::log(x_hi / x_lo)
            + sum_series(|k| {
                let nf = (k + 1) as f64;
                coefficient *= (1.0 - s + nf - 1.0) / nf;
                coefficient * (libm::pow(x_hi, nf) - libm::pow(x_lo, nf)) / nf
            })
    } else {
        0.0
    };
    low + high
}

/// `∫_{t0}^{t1} t / (1 + u_ref (t/t_ref)^p) dt` for 0 ≤ t0 ≤ t1, t_ref > 0,
/// p > 1, where the denominator keeps one sign on [t0, t1]
/// (u_ref ≥ 0, or u_ref < 0 with |u_ref| (t/t_ref)^p on one side of 1).
pub(crate) fn integral_t_over_one_plus_power(
    u_ref: f64,
    t_ref: f64,
    p: f64,
    t0: f64,
    t1: f64,
) -> f64 {
    if u_ref == 0.0 {
        return 0.5 * (t1 * t1 - t0 * t0);
    }
    let b = 2.0 / p;
    let ln_u_ref = libm::log(libm::fabs(u_ref));
    let scale = t_ref * t_ref / p * libm::exp(-b * ln_u_ref);
    let ln_u = |t: f64| {
        if t == 0.0 {
            f64::NEG_INFINITY
        } else {
            ln_u_ref + p * libm::log(t / t_ref)
        }
    };
    let (ln_u0, ln_u1) = (ln_u(t0), ln_u(t1));
    let kernel = if u_ref > 0.0 {
        plus_kernel(b, ln_u0, ln_u1)
    } else if ln_u1 < 0.0 {
        // 1 − u with u < 1 throughout.
        minus_kernel_below_one(b, ln_u0, ln_u1)
    } else {
        // 1 − u with u > 1 throughout: v = 1/u ∈ (0, 1),
        // ∫ u^(b−1)/(1−u) du = −∫_{1/u1}^{1/u0} v^(−b)/(1−v) dv.
        -minus_kernel_below_one(1.0 - b, -ln_u1, -ln_u0)
    };
    scale * kernel
}

/// Largest |u| at both ends (or 1/|u|) for which
/// [`integral_t_over_one_plus_power_series`] sums its series: each term is
/// then at most a tenth of the one before, 17 terms for round-off at worst.
pub(crate) const SERIES_LIMIT: f64 = 0.1;

/// More terms than [`SERIES_LIMIT`] ever needs (0.1⁶⁴ ≪ ε).
const MAX_SERIES_TERMS: u32 = 64;

/// `∫_{t_ref}^{r·t_ref} t / (1 + u) dt` (negative for r < 1) with
/// u = `u0` (t/t_ref)^p, p > 1, for r = 1 + `x` ≥ 0, from `ln_r` = ln r and
/// u at both ends (`u1` = u0 r^p), without the incomplete beta function
/// where |u| ≤ [`SERIES_LIMIT`] at both ends or |u| ≥ 1/[`SERIES_LIMIT`] at
/// both (u is monotonic in t, so the ends bound it): the geometric series
/// of 1/(1 + u) in z = −u, Σ_{k≥0} z^k, or in z = −1/u, −Σ_{k≥1} z^k,
/// integrated term by term, ∫ t (t/t_ref)^(±kp) dt =
/// t_ref² (r^(2 ± kp) − 1)/(2 ± kp), where r^(2 ± kp) z₀^k = r² z₁^k: the
/// powers of z at the ends, no further transcendental function except an
/// `expm1` where a term would cancel ((2 ± kp) ln r near 0, for p = 2/k).
/// `None` otherwise ([`integral_t_over_one_plus_power`] then), and also
/// where p |ln r| < 1, u changing by less than a factor e over the range:
/// there most terms would need the `expm1`, and the integrand is smooth
/// enough for a quadrature rule (the caller's choice).
pub(crate) fn integral_t_over_one_plus_power_series(
    t_ref: f64,
    p: f64,
    x: f64,
    ln_r: f64,
    u0: f64,
    u1: f64,
) -> Option<f64> {
    let spread = (p * ln_r).abs();
    if spread.is_nan() || spread < 1.0 {
        return None;
    }
    let (a0, a1) = (u0.abs(), u1.abs());
    let (z0, z1, sign, first) = if a0 <= SERIES_LIMIT && a1 <= SERIES_LIMIT {
        (-u0, -u1, 1.0, 0)
    } else if a0 * SERIES_LIMIT >= 1.0 && a1 * SERIES_LIMIT >= 1.0 {
        (-1.0 / u0, -1.0 / u1, -1.0, 1)
    } else {
        return None;
    };
    // r² − 1 without cancellation for the k = 0 term.
    let r2_minus_1 = x * (2.0 + x);
    let r2 = 1.0 + r2_minus_1;
    let (mut p0, mut p1, mut sum) = if first == 0 {
        (-u0, -u1, 0.5 * r2_minus_1)
    } else {
        (z0, z1, 0.0)
    };
    // c = 2 ± kp and (2 ± kp) ln r, from k = 1.
    let step = sign * p;
    let mut c = 2.0 + step;
    // |(2 ± kp) ln r| ≥ ½ for every k ≥ 1 (for 2 + kp as p |ln r| ≥ 1, for
    // 2 − kp once p ≥ 4, as then |2 − kp| ≥ kp/2): no term cancels by more
    // than a factor 4, and none needs the expm1.
    let direct = sign > 0.0 || p >= 4.0;
    // Once the test below stops the sum at a term, every later direct term
    // is under 1e-18 of the sum (|z| ≤ 0.1 at both ends, |c| growing):
    // adding it leaves the sum as it is, to the bit. So the first terms
    // that the bench's pieces near spool null always need (three in U,
    // four in 1/U) are summed without the test, which would only stop a
    // branch predictor on its way.
    let untested = if direct { 2 + first } else { 0 };
    for k in 1..MAX_SERIES_TERMS {
        let e = c * ln_r;
        let term = if direct || e.abs() > 0.5 {
            (r2 * p1 - p0) / c
        } else if e == 0.0 {
            // c = 0 (p = 2/k): the term's limit z₀^k ln r.
            p0 * ln_r
        } else {
            p0 * (libm::expm1(e) / c)
        };
        sum += term;
        if k > untested && (r2 * p1).abs() + p0.abs() <= 1e-17 * (c * sum).abs() {
            break;
        }
        p0 *= z0;
        p1 *= z1;
        c += step;
    }
    Some(sign * t_ref * t_ref * sum)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Composite 20-panel Simpson with Richardson extrapolation, plenty for
    /// the smooth integrands used below.
    fn numeric(f: impl Fn(f64) -> f64, a: f64, b: f64) -> f64 {
        let simpson = |n: usize| {
            let h = (b - a) / n as f64;
            let mut s = f(a) + f(b);
            for i in 1..n {
                let w = if i % 2 == 1 { 4.0 } else { 2.0 };
                s += w * f(a + h * i as f64);
            }
            s * h / 3.0
        };
        let (s1, s2) = (simpson(20_000), simpson(40_000));
        s2 + (s2 - s1) / 15.0
    }

    fn check(u_ref: f64, t_ref: f64, p: f64, t0: f64, t1: f64) {
        let closed = integral_t_over_one_plus_power(u_ref, t_ref, p, t0, t1);
        let direct = numeric(|t| t / (1.0 + u_ref * libm::pow(t / t_ref, p)), t0, t1);
        let err = (closed - direct).abs() / direct.abs().max(1e-300);
        assert!(
            err < 1e-10,
            "u_ref={u_ref} p={p} [{t0},{t1}]: closed {closed} numeric {direct} rel {err}"
        );
    }

    #[test]
    fn agrees_with_quadrature_in_every_regime() {
        for p in [1.05, 1.5, 2.0, 2.0000001, 3.0, 7.3, 30.0] {
            check(0.3, 1.0, p, 0.0, 2.5); // straddles u = 1
            check(5.0, 1.0, p, 1.0, 1.7); // u > 1 only
            check(0.01, 2.0, p, 0.1, 0.5); // u < 1 only
            check(-0.4, 1.0, p, 0.2, 1.0); // 1 − u, u < 1, crosses ½
            check(-0.9, 1.0, p, 0.0, 1.0); // close to the pole
            check(-1.5, 1.0, p, 1.0, 3.0); // 1 − u, u > 1
            check(-40.0, 1.0, p, 1.0, 1.2); // far past the pole
        }
    }

    #[test]
    fn the_series_agrees_with_the_beta_function() {
        // (u0, p, x): |u| small or large at both ends, growing or
        // shrinking, with p = 2 (a zero coefficient 2 − kp) and r = 0.
        let mut summed = 0;
        for p in [1.5, 2.0, 7.3, 30.0, 2500.0, 6.0e6] {
            for u0 in [1e-7, -3e-3, 0.05, -0.08, 12.0, -40.0, 3e6, -1e9] {
                for x in [-1.0, -0.5, -1e-3, 1e-3, 0.4, 2.0] {
                    let r = 1.0 + x;
                    let ln_r = libm::log1p(x);
                    let u1 = u0 * libm::exp(p * ln_r);
                    let Some(series) =
                        integral_t_over_one_plus_power_series(0.7, p, x, ln_r, u0, u1)
                    else {
                        continue;
                    };
                    summed += 1;
                    let (t0, t1) = if r < 1.0 {
                        (0.7 * r, 0.7)
                    } else {
                        (0.7, 0.7 * r)
                    };
                    let sign = if r < 1.0 { -1.0 } else { 1.0 };
                    let beta = sign * integral_t_over_one_plus_power(u0, 0.7, p, t0, t1);
                    let err = (series - beta).abs() / beta.abs();
                    // The beta function's own error reaches 1e-13 here (at
                    // u0 1e-7, p 2500, x 1e-3 the series is within 2e-16 of
                    // a 40-digit quadrature, the beta function 1.1e-13).
                    assert!(
                        err < 1e-12,
                        "u0 {u0} p {p} x {x}: {series:e} vs {beta:e} ({err:e})"
                    );
                }
            }
        }
        assert!(summed > 60, "{summed}");
    }
}
