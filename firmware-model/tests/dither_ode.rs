//! Dither (Eqs. 34–42) and static load (Eqs. 43–46) from the closed-form
//! pieces against a direct numerical integration of the normalized ODE
//! (Eq. 3 / Eq. 43 with m → mΩ and θ as time).
//!
//! The reference integrates each half period piecewise between the zeros of
//! η, in the half's own sign (η < 0 for D–G, so the integrator's
//! κ = 1 − sgn(η) λ applies the load, not the code under test). The valve
//! closes at every zero of η, so each half starts from q = 0. At η = 0 the
//! right-hand side 1 − 2q²/η² is 0/0: each opening piece therefore starts at
//! θ = ε = 1e-9 · side on the straight solution of Eq. 4 (the only one that
//! leaves η = 0 with q of the sign of η), whose displacement up to ε is
//! added in closed form, and each closing piece is integrated to
//! side · (1 − 1e-10), the last sliver (q linear to 0) added as a triangle.

mod common_ode;

use std::f64::consts::{FRAC_1_SQRT_2, PI};

use firmware_model::analysis::dither::{Dither, SLOPE_STEP};
use firmware_model::analysis::static_load;

/// The straight opening solution of Eq. 4 under load: with κ = 1 − sgn λ,
/// ν̃ = ν/√κ, q = √κ ν θ w₊(mΩ ν̃), w₊ = a(φ − 1), a = mν̃/4, φ = √(1 + 8/(mν̃)²).
fn straight_opening_slope(m_omega: f64, nu: f64, kappa: f64) -> f64 {
    let nu_tilde = nu / kappa.sqrt();
    let m_nu = m_omega * nu_tilde;
    let phi = (1.0 + 8.0 / (m_nu * m_nu)).sqrt();
    kappa.sqrt() * nu * (m_nu / 4.0) * (phi - 1.0)
}

/// Displacement ∫ q dθ over each piece of one half wave with peak `peak`,
/// slope `nu`, plateau `plateau`, of sign `sign`, under the load ratio λ.
fn half_wave_by_ode(
    m_omega: f64,
    load_ratio: f64,
    sign: f64,
    peak: f64,
    nu: f64,
    plateau: f64,
) -> [f64; 3] {
    let side = peak / nu;
    if side == 0.0 {
        return [0.0; 3];
    }
    let kappa = 1.0 - sign * load_ratio;
    // Opening, from θ = ε on the straight solution.
    let eps = 1e-9 * side;
    let slope = straight_opening_slope(m_omega, nu, kappa);
    let (q_b, xi_rise) = common_ode::integrate(
        m_omega,
        load_ratio,
        sign * nu * eps,
        sign * nu,
        sign * slope * eps,
        side - eps,
    );
    let xi_rise = xi_rise + sign * 0.5 * slope * eps * eps;
    // Plateau.
    let (q_c, xi_top) = common_ode::integrate(m_omega, load_ratio, sign * peak, 0.0, q_b, plateau);
    // Closing, to just short of η = 0.
    let end = side * (1.0 - 1e-10);
    let (q_end, xi_fall) =
        common_ode::integrate(m_omega, load_ratio, sign * peak, -sign * nu, q_c, end);
    [xi_rise, xi_top, xi_fall + 0.5 * q_end * (side - end)]
}

/// q_T(r, λ) by the ODE: both halves of one dither period, divided by 2π.
fn average_velocity_by_ode(d: &Dither, m_omega: f64, offset_ratio: f64, load_ratio: f64) -> f64 {
    let t = d.trapezoid();
    let (ts, h) = (t.ramp_angle_rad, t.height_ratio);
    let nu = h / ts;
    let plateau = PI - 2.0 * ts;
    let pos = half_wave_by_ode(
        m_omega,
        load_ratio,
        1.0,
        (1.0 + offset_ratio) * h,
        nu,
        plateau,
    );
    let neg = half_wave_by_ode(
        m_omega,
        load_ratio,
        -1.0,
        (1.0 - offset_ratio) * h,
        nu,
        plateau,
    );
    (pos.iter().sum::<f64>() + neg.iter().sum::<f64>()) / (2.0 * PI)
}

/// The same odd-slope rule as the crate (symmetric difference, Richardson).
fn odd_slope(step: f64, f: impl Fn(f64) -> f64) -> f64 {
    let coarse = f(step) / step;
    let fine = f(0.5 * step) / (0.5 * step);
    (4.0 * fine - coarse) / 3.0
}

const SWEEP: [f64; 9] = [0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0];

#[test]
fn zeta_pieces_match_the_ode() {
    let d = Dither::new();
    let t = d.trapezoid();
    let (ts, h) = (t.ramp_angle_rad, t.height_ratio);
    for m_omega in SWEEP {
        for r in [-0.6, 0.0, 0.4, 1.0] {
            for load in [0.0, 0.6, -0.3] {
                let z = d.zeta_loaded(m_omega, r, load).unwrap();
                let reference =
                    half_wave_by_ode(m_omega, load, 1.0, (1.0 + r) * h, h / ts, PI - 2.0 * ts);
                let scale = reference.iter().sum::<f64>().abs();
                for (name, exact, ode) in [
                    ("zeta_A", z.zeta_a, reference[0]),
                    ("zeta_B", z.zeta_b, reference[1]),
                    ("zeta_C", z.zeta_c, reference[2]),
                ] {
                    let ode = ode / (2.0 * PI);
                    let err = (exact - ode).abs() / (scale / (2.0 * PI)).max(1e-300);
                    assert!(
                        err < 1e-9,
                        "{name} at mOmega {m_omega}, r {r}, lambda {load}: {exact} vs ODE {ode} ({err:e})"
                    );
                }
            }
        }
    }
}

#[test]
fn alpha_matches_the_ode_over_four_decades() {
    let d = Dither::new();
    let h = d.trapezoid().height_ratio;
    for m_omega in SWEEP {
        let exact = d.alpha(m_omega).unwrap();
        let ode = odd_slope(SLOPE_STEP, |x| {
            average_velocity_by_ode(&d, m_omega, x / h, 0.0)
        });
        let err = (exact / ode - 1.0).abs();
        println!("alpha({m_omega}) = {exact:.9}, ODE {ode:.9}, relative difference {err:.1e}");
        assert!(
            err <= 1e-6,
            "alpha({m_omega}) = {exact}, ODE {ode} ({err:e})"
        );
    }
    // Fig. 8's low-frequency limit.
    assert!((d.alpha(0.01).unwrap() - FRAC_1_SQRT_2).abs() < 1e-4);
}

#[test]
fn beta_and_static_load_match_the_ode_over_four_decades() {
    let d = Dither::new();
    for m_omega in SWEEP {
        let exact = static_load::beta(&d, m_omega).unwrap();
        let ode = -odd_slope(SLOPE_STEP, |load| {
            average_velocity_by_ode(&d, m_omega, 0.0, load)
        });
        let err = (exact / ode - 1.0).abs();
        println!("beta({m_omega}) = {exact:.9}, ODE {ode:.9}, relative difference {err:.1e}");
        assert!(
            err <= 1e-6,
            "beta({m_omega}) = {exact}, ODE {ode} ({err:e})"
        );
    }
    // Points of Fig. 9 (mΩ = 5) away from the axes.
    for (r, load) in [(0.2, 0.4), (0.6, -0.6), (-0.4, 0.2), (1.0, 0.9)] {
        let exact = d.average_velocity(5.0, r, load).unwrap();
        let ode = average_velocity_by_ode(&d, 5.0, r, load);
        assert!(
            (exact - ode).abs() <= 1e-9 * exact.abs().max(1e-3),
            "q_T(r {r}, lambda {load}) = {exact}, ODE {ode}"
        );
    }
}

#[test]
fn eq44_read_without_the_velocity_scale_is_wrong() {
    // The numbers of static_load's module doc, by the ODE: the exact q_T at
    // mΩ = 5, λ = 0.6, y_d = 0, and Fig. 7's ordinates read at (mΩ)' and
    // (mΩ)'' of Eq. 44 without the factor √(1 ∓ λ).
    let d = Dither::new();
    let t = d.trapezoid();
    let (ts, h) = (t.ramp_angle_rad, t.height_ratio);
    let exact_ode = average_velocity_by_ode(&d, 5.0, 0.0, 0.6);
    let exact = d.average_velocity(5.0, 0.0, 0.6).unwrap();
    assert!(
        (exact - exact_ode).abs() < 1e-9,
        "{exact} vs ODE {exact_ode}"
    );
    assert!((exact_ode + 0.1197).abs() < 5e-5, "{exact_ode}");
    let (primed, double_primed) = static_load::eq44_m_omega(5.0, 0.6);
    let zeta_ode = |m_omega: f64| {
        half_wave_by_ode(m_omega, 0.0, 1.0, h, h / ts, PI - 2.0 * ts)
            .iter()
            .sum::<f64>()
            / (2.0 * PI)
    };
    let unscaled = zeta_ode(primed) - zeta_ode(double_primed);
    assert!((unscaled + 0.0521).abs() < 5e-5, "{unscaled}");
}
