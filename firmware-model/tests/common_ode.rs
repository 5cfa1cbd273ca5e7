//! An independent reference for the exact solutions: the normalized valve
//! equation integrated numerically with an adaptive Dormand–Prince 5(4)
//! scheme at a tight tolerance. Test-only (uses std freely).

/// Right-hand side of Eq. 43 in normalized form, extended to both signs:
/// m dq/dτ = sgn(η) (κ − 2q²/η²), κ = 1 − sgn(η) λ.
pub fn dq_dtau(m: f64, load_ratio: f64, eta: f64, q: f64) -> f64 {
    if eta == 0.0 {
        return 0.0;
    }
    let sign = eta.signum();
    let kappa = 1.0 - sign * load_ratio;
    sign * (kappa - 2.0 * q * q / (eta * eta)) / m
}

/// Integrates (q, ξ) from τ = 0 to `tau_end` for η(τ) = eta0 + nu τ.
/// Returns (q, ξ) at `tau_end`.
pub fn integrate(m: f64, load_ratio: f64, eta0: f64, nu: f64, q0: f64, tau_end: f64) -> (f64, f64) {
    let f = |t: f64, y: [f64; 2]| [dq_dtau(m, load_ratio, eta0 + nu * t, y[0]), y[0]];
    // Dormand–Prince coefficients.
    const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
    const A: [[f64; 6]; 7] = [
        [0.0; 6],
        [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
        [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
        [
            19372.0 / 6561.0,
            -25360.0 / 2187.0,
            64448.0 / 6561.0,
            -212.0 / 729.0,
            0.0,
            0.0,
        ],
        [
            9017.0 / 3168.0,
            -355.0 / 33.0,
            46732.0 / 5247.0,
            49.0 / 176.0,
            -5103.0 / 18656.0,
            0.0,
        ],
        [
            35.0 / 384.0,
            0.0,
            500.0 / 1113.0,
            125.0 / 192.0,
            -2187.0 / 6784.0,
            11.0 / 84.0,
        ],
    ];
    // First same as last: the 5th-order weights are A's last row.
    const B5: [f64; 7] = {
        let r = A[6];
        [r[0], r[1], r[2], r[3], r[4], r[5], 0.0]
    };
    const B4: [f64; 7] = [
        5179.0 / 57600.0,
        0.0,
        7571.0 / 16695.0,
        393.0 / 640.0,
        -92097.0 / 339200.0,
        187.0 / 2100.0,
        1.0 / 40.0,
    ];
    let tol = 1e-13;
    let eta_scale = eta0.abs().max((eta0 + nu * tau_end).abs());
    let mut t = 0.0;
    let mut y = [q0, 0.0];
    let mut h = (tau_end / 100.0).max(1e-12);
    let mut steps = 0usize;
    while t < tau_end {
        steps += 1;
        assert!(steps < 20_000_000, "reference integrator did not finish");
        let last = t + h >= tau_end;
        if last {
            h = tau_end - t;
        }
        let mut k = [[0.0f64; 2]; 7];
        for i in 0..7 {
            let mut yi = y;
            for (j, kj) in k.iter().enumerate().take(i) {
                yi[0] += h * A[i][j] * kj[0];
                yi[1] += h * A[i][j] * kj[1];
            }
            k[i] = f(t + C[i] * h, yi);
        }
        let mut y5 = y;
        let mut y4 = y;
        for i in 0..7 {
            for d in 0..2 {
                y5[d] += h * B5[i] * k[i][d];
                y4[d] += h * B4[i] * k[i][d];
            }
        }
        let scale0 = y[0].abs().max(y5[0].abs()) + 1e-6 * eta_scale;
        let scale1 = y[1].abs().max(y5[1].abs()) + 1e-6 * eta_scale * tau_end;
        let err = ((y5[0] - y4[0]) / scale0)
            .abs()
            .max(((y5[1] - y4[1]) / scale1).abs());
        if !err.is_finite() {
            h *= 0.2;
            continue;
        }
        if err <= tol {
            t = if last { tau_end } else { t + h };
            y = y5;
        }
        let factor = if err == 0.0 {
            5.0
        } else {
            (0.9 * (tol / err).powf(0.2)).clamp(0.2, 5.0)
        };
        h *= factor;
    }
    (y[0], y[1])
}
