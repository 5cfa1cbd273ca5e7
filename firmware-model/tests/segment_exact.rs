//! The closed-form segment solutions (Eqs. 4–12, 43–44) against an
//! independent numerical integration of the normalized ODE.

mod common_ode;

use firmware_model::analysis::response::{Breakpoint, Propagator};
use firmware_model::analysis::segment::{Line, Segment, SegmentError};
use proptest::prelude::*;

fn assert_close(label: &str, exact: f64, reference: f64, scale: f64) {
    let err = (exact - reference).abs() / scale;
    assert!(
        err <= 1e-9,
        "{label}: closed form {exact:e}, integrator {reference:e}, relative error {err:e}"
    );
}

/// Compares q and ξ at several points of the segment.
fn check(m: f64, load_ratio: f64, line: Line, q0: f64) {
    let seg = Segment::solve(m, load_ratio, line, q0).unwrap();
    // Stop a little short of η = 0 where the ODE's right-hand side becomes
    // singular for the numerical integrator (the closed form is exact there).
    let mut tau_end = line.duration;
    if line.eta_end().abs() <= 1e-9 * line.eta0.abs() {
        tau_end *= 0.99;
    }
    for frac in [0.1, 0.5, 1.0] {
        let tau = tau_end * frac;
        let (q_ref, xi_ref) = common_ode::integrate(m, load_ratio, line.eta0, line.nu, q0, tau);
        let q_scale = q_ref
            .abs()
            .max(seg.q(tau).abs())
            .max(1e-3 * line.eta0.abs().max(line.eta_end().abs()));
        assert_close(
            &format!("q at {tau} of {line:?} m={m} q0={q0} lambda={load_ratio}"),
            seg.q(tau),
            q_ref,
            q_scale,
        );
        let xi_scale = xi_ref.abs().max(q_scale * tau);
        assert_close(
            &format!("xi at {tau} of {line:?} m={m} q0={q0} lambda={load_ratio}"),
            seg.displacement(tau),
            xi_ref,
            xi_scale,
        );
    }
}

/// `line(eta0, nu, duration)`.
fn line(eta0: f64, nu: f64, duration: f64) -> Line {
    Line { eta0, nu, duration }
}

#[test]
fn hand_picked_cases_of_every_shape() {
    // (m, load ratio, input line, q0)
    let cases = [
        // Opening below and above the asymptote (Eq. 5).
        (2.0, 0.0, line(0.2, 0.5, 3.0), 0.0),
        (2.0, 0.0, line(0.2, 0.5, 3.0), 0.4),
        // Constant input: tanh and coth branches (Eqs. 8–9).
        (0.5, 0.0, line(1.0, 0.0, 4.0), 0.1),
        (0.5, 0.0, line(1.0, 0.0, 4.0), 1.5),
        // Closing to a zero of the input (Eqs. 10–12), slower and faster
        // than Eq. 10.
        (3.0, 0.0, line(1.0, -0.4, 2.5), 0.6),
        (3.0, 0.0, line(1.0, -0.4, 2.5), 0.01),
        (0.3, 0.0, line(1.0, -2.0, 0.5), 2.0),
        // Negative η and a static load on both sides (Eq. 44).
        (1.5, 0.4, line(-0.3, -0.7, 1.0), -0.1),
        (1.5, 0.4, line(0.3, 0.7, 1.0), 0.1),
        (1.5, -0.6, line(-1.0, 0.5, 2.0), -0.5),
    ];
    for (m, load_ratio, input, q0) in cases {
        check(m, load_ratio, input, q0);
    }
}

/// From a closed valve (η₀ = 0) the integrator cannot start (the ODE is
/// singular there); the straight solution of Eq. 4 is checked by
/// substitution instead: m q' − (1 − 2q²/η²) = 0 at every τ.
#[test]
fn opening_from_a_closed_valve_is_eq_4() {
    for (m, nu) in [(1.0, 1.0), (0.1, 0.3), (10.0, 2.0)] {
        let seg = Segment::solve(
            m,
            0.0,
            Line {
                eta0: 0.0,
                nu,
                duration: 2.0,
            },
            0.0,
        )
        .unwrap();
        let h = 1e-6;
        for tau in [0.1, 1.0, 1.9] {
            let q = seg.q(tau);
            let dq = (seg.q(tau + h) - seg.q(tau - h)) / (2.0 * h);
            let eta = nu * tau;
            let residual = m * dq - (1.0 - 2.0 * q * q / (eta * eta));
            assert!(
                residual.abs() < 1e-8,
                "m={m} nu={nu} tau={tau}: residual {residual}"
            );
            // ξ = ∫ q: compare the derivative of the closed-form displacement.
            let dxi = (seg.displacement(tau + h) - seg.displacement(tau - h)) / (2.0 * h);
            assert!((dxi - q).abs() < 1e-8 * q.abs().max(1.0));
        }
    }
}

#[test]
fn a_zero_of_the_input_stops_the_piston() {
    let seg = Segment::solve(
        2.0,
        0.0,
        Line {
            eta0: 1.0,
            nu: -1.0,
            duration: 1.0,
        },
        0.7,
    )
    .unwrap();
    assert_eq!(seg.q_end(), 0.0);
}

#[test]
fn invalid_segments_are_typed_errors() {
    let line = Line {
        eta0: 1.0,
        nu: -1.0,
        duration: 2.0,
    };
    assert!(matches!(
        Segment::solve(1.0, 0.0, line, 0.0),
        Err(SegmentError::CrossesZero { .. })
    ));
    let line = Line {
        eta0: 1.0,
        nu: 0.0,
        duration: 1.0,
    };
    assert!(matches!(
        Segment::solve(1.0, 0.0, line, -0.1),
        Err(SegmentError::VelocityAgainstOpening { .. })
    ));
    assert!(matches!(
        Segment::solve(0.0, 0.0, line, 0.1),
        Err(SegmentError::InvalidMass { .. })
    ));
    assert!(matches!(
        Segment::solve(1.0, 1.0, line, 0.1),
        Err(SegmentError::InvalidLoadRatio { .. })
    ));
    assert!(matches!(
        Segment::solve(
            1.0,
            0.0,
            Line {
                eta0: f64::NAN,
                ..line
            },
            0.1
        ),
        Err(SegmentError::NotFinite { name: "eta0", .. })
    ));
}

/// A random segment: sign, direction, initial velocity relative to the
/// steady line q = η/√2, and whether it runs into a zero of η.
/// (q, ξ) at the last breakpoint of a piecewise-linear input from rest, by
/// the integrator alone: each straight piece is split at the zero of η;
/// a piece that opens from η = 0 starts at τ = ε on the straight solution
/// of Eq. 4 (q = ν τ (mν/4)(φ − 1), the only one leaving η = 0 with q of
/// the sign of η), and a piece that closes to η = 0 is integrated to
/// 1 − 1e-10 of its length, the last sliver (q linear to 0) a triangle.
fn propagate_by_ode(m: f64, breakpoints: &[(f64, f64)]) -> (f64, f64) {
    let (mut q, mut xi) = (0.0, 0.0);
    for w in breakpoints.windows(2) {
        let ((t0, e0), (t1, e1)) = (w[0], w[1]);
        let nu = (e1 - e0) / (t1 - t0);
        let mut pieces = vec![(e0, t1 - t0, e1 == 0.0)];
        if e0 * e1 < 0.0 {
            let to_zero = -e0 / nu;
            pieces = vec![(e0, to_zero, true), (0.0, t1 - t0 - to_zero, false)];
        }
        for (eta0, duration, closes) in pieces {
            if eta0 == 0.0 {
                let eps = 1e-9 * duration;
                let m_nu = m * nu.abs();
                let slope = nu * (m_nu / 4.0) * ((1.0 + 8.0 / (m_nu * m_nu)).sqrt() - 1.0);
                let (q1, xi1) =
                    common_ode::integrate(m, 0.0, nu * eps, nu, slope * eps, duration - eps);
                q = q1;
                xi += 0.5 * slope * eps * eps + xi1;
            } else if closes {
                let end = duration * (1.0 - 1e-10);
                let (q1, xi1) = common_ode::integrate(m, 0.0, eta0, nu, q, end);
                xi += xi1 + 0.5 * q1 * (duration - end);
                q = 0.0;
            } else {
                let (q1, xi1) = common_ode::integrate(m, 0.0, eta0, nu, q, duration);
                q = q1;
                xi += xi1;
            }
        }
    }
    (q, xi)
}

#[test]
fn many_crossings_in_a_row_match_the_integrator() {
    // A trapezoid wave about an offset crosses zero twice per period:
    // every crossing splits a piece (8 periods of 4 pieces, 16 crossings)
    // and stops the piston, and rounding at a split must not leave a
    // sliver that "crosses".
    let mut corners = vec![];
    for p in 0..8 {
        let t0 = p as f64 * 0.7;
        corners.extend([
            (t0, -0.615),
            (t0 + 0.07, 1.385),
            (t0 + 0.35, 1.385),
            (t0 + 0.42, -0.615),
        ]);
    }
    corners.push((5.6, -0.615));
    let bps: Vec<Breakpoint> = corners
        .iter()
        .map(|&(tau, eta)| Breakpoint { tau, eta })
        .collect();
    let m = 0.45;
    let pieces: Vec<_> = Propagator::new(&bps, m, 0.0, 0.0)
        .unwrap()
        .map(|p| p.unwrap())
        .collect();
    assert_eq!(pieces.len(), 32 + 16);
    let last = pieces[pieces.len() - 1];
    let (q, xi) = (last.q_at(last.tau_end()), last.xi_at(last.tau_end()));
    let (q_ode, xi_ode) = propagate_by_ode(m, &corners);
    assert!(
        (q - q_ode).abs() < 1e-9 * q_ode.abs(),
        "q {q} vs ODE {q_ode}"
    );
    assert!(
        (xi - xi_ode).abs() < 1e-9 * xi_ode.abs(),
        "xi {xi} vs ODE {xi_ode}"
    );
}

fn arbitrary_case() -> impl Strategy<Value = (f64, f64, Line, f64)> {
    (
        0.05f64..20.0,                                          // m
        -0.8f64..0.8,                                           // λ
        0.05f64..2.0,                                           // |η₀|
        prop_oneof![Just(0.0), 0.01f64..10.0, -10.0f64..-0.01], // ν (η > 0 frame)
        0.0f64..2.5,                                            // q0 / (|η₀|/√2)
        0.01f64..5.0,                                           // duration
        any::<bool>(),                                          // negative η
        any::<bool>(),                                          // run into the crossing
    )
        .prop_map(|(m, lambda, eta_abs, nu, w, duration, negative, to_zero)| {
            let mut duration = duration;
            if nu < 0.0 {
                let t_cross = eta_abs / -nu;
                duration = if to_zero {
                    t_cross
                } else {
                    duration.min(0.9 * t_cross)
                };
            }
            let s = if negative { -1.0 } else { 1.0 };
            let q0 = s * w * eta_abs / std::f64::consts::SQRT_2;
            (
                m,
                lambda,
                Line {
                    eta0: s * eta_abs,
                    nu: s * nu,
                    duration,
                },
                q0,
            )
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]
    #[test]
    fn closed_form_matches_integrator((m, lambda, line, q0) in arbitrary_case()) {
        check(m, lambda, line, q0);
    }
}

#[test]
fn extreme_slopes_meet_the_limits_of_eq_4() {
    // Opening from a closed valve, q = ν τ (mν/4)(φ − 1): for mν → 0 the
    // massless valve q = η/√2, for mν → ∞ all of the pressure accelerates
    // the mass, q = τ/m. Neither 8/(mν)² nor φ − 1 may overflow, underflow
    // or cancel on the way.
    // (m, ν, q and ξ at τ = 2): η(2) = 2ν, ξ(2) = ν·2²/(2√2) = q(2) for the
    // massless valve; q(2) = 2/m, ξ(2) = 2/m for the heavy one.
    let massless = |_: f64, nu: f64| 2.0 * nu / std::f64::consts::SQRT_2;
    let heavy = |m: f64, _: f64| 2.0 / m;
    for (m, nu, limit) in [
        (1e-200, 1.0, &massless as &dyn Fn(f64, f64) -> f64),
        (1.0, 1e-200, &massless),
        (1e-160, 1e-160, &massless),
        (1e200, 1.0, &heavy),
        (1e100, 1e100, &heavy),
        (1e8, 1.0, &heavy),
    ] {
        let line = Line {
            eta0: 0.0,
            nu,
            duration: 2.0,
        };
        let seg = Segment::solve(m, 0.0, line, 0.0).unwrap();
        let expected = limit(m, nu);
        for (what, value) in [("q", seg.q(2.0)), ("xi", seg.displacement(2.0))] {
            assert!(
                (value / expected - 1.0).abs() < 1e-14,
                "{what} at m {m:e}, nu {nu:e}: {value:e} vs {expected:e}"
            );
        }
    }
}

/// `Segment::end` (q from U's fraction, the series where it converges)
/// against `q_end` and `displacement_end` (q from 1/(1 + U), the incomplete
/// beta function); q itself is checked against the integrator by `check`.
fn check_end(m: f64, load_ratio: f64, line: Line, q0: f64) {
    let seg = Segment::solve(m, load_ratio, line, q0).unwrap();
    let (q, xi) = seg.end();
    let scale = seg.q_end().abs().max(1e-3 * line.eta0.abs());
    let q_err = (q - seg.q_end()).abs() / scale;
    let xi_err = xi.map_or(0.0, |xi| {
        let reference = seg.displacement_end();
        (xi - reference).abs() / reference.abs().max(scale * line.duration)
    });
    // The incomplete beta function's own error reaches 1e-13.
    assert!(
        q_err <= 1e-13 && xi_err <= 1e-12,
        "{line:?} m={m} q0={q0} lambda={load_ratio}: q {q:e} vs {:e} ({q_err:e}), \
         xi {xi:?} vs {:e} ({xi_err:e})",
        seg.q_end(),
        seg.displacement_end()
    );
}

/// The plant's pieces near spool null: η ~ 1e-7..1e-3 moving by a chord of
/// the pilot's exponential, mν ≪ 1 (φ in the thousands), the velocity
/// close to the quasi-static η/√2.
fn near_null_case() -> impl Strategy<Value = (f64, f64, Line, f64)> {
    (
        1e-7f64..1e-3,  // |η₀|
        -0.9f64..1.5,   // Δη/η₀ over the piece
        1e-3f64..2e-2,  // duration
        -1e-3f64..1e-3, // q0 / (|η₀|/√2) − 1
        -0.3f64..0.3,   // λ
        any::<bool>(),  // negative η
    )
        .prop_map(|(eta_abs, change, duration, w, lambda, negative)| {
            let s = if negative { -1.0 } else { 1.0 };
            let nu = s * change * eta_abs / duration;
            let q0 = s * (1.0 + w) * eta_abs / std::f64::consts::SQRT_2;
            (7.9, lambda, line(s * eta_abs, nu, duration), q0)
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]
    #[test]
    fn end_matches_q_end_and_displacement_end((m, lambda, line, q0) in arbitrary_case()) {
        check_end(m, lambda, line, q0);
    }

    #[test]
    fn end_matches_near_spool_null((m, lambda, line, q0) in near_null_case()) {
        check_end(m, lambda, line, q0);
    }

    #[test]
    fn prepared_is_solve_to_the_bit((m, lambda, line, q0) in arbitrary_case()) {
        check_prepared(m, lambda, line, q0);
    }

    #[test]
    fn prepared_is_solve_to_the_bit_near_spool_null((m, lambda, line, q0) in near_null_case()) {
        check_prepared(m, lambda, line, q0);
    }
}

/// `Segment::prepare(..)?.solve(q0)` (the plant's path, the end's
/// transcendentals computed before the velocity is known) against
/// `Segment::solve`: the same q and ξ at the end and inside, bit for bit.
fn check_prepared(m: f64, load_ratio: f64, line: Line, q0: f64) {
    let direct = Segment::solve(m, load_ratio, line, q0).unwrap();
    let prepared = Segment::prepare(m, load_ratio, line).unwrap();
    assert_eq!(prepared.line(), line);
    let seg = prepared.solve(q0).unwrap();
    let bits = |(q, xi): (f64, Option<f64>)| (q.to_bits(), xi.map(f64::to_bits));
    assert_eq!(
        bits(seg.end()),
        bits(direct.end()),
        "{line:?} m={m} q0={q0} lambda={load_ratio}"
    );
    for tau in [0.0, 0.3 * line.duration, line.duration] {
        assert_eq!(
            seg.q(tau).to_bits(),
            direct.q(tau).to_bits(),
            "q at {tau} of {line:?}"
        );
        assert_eq!(
            seg.displacement(tau).to_bits(),
            direct.displacement(tau).to_bits(),
            "xi at {tau} of {line:?}"
        );
    }
}

#[test]
fn prepared_rejects_what_solve_rejects() {
    let line = Line {
        eta0: 1.0,
        nu: 0.0,
        duration: 1.0,
    };
    // The line's errors when prepared, the velocity's when solved.
    let crossing = Line {
        nu: -1.0,
        duration: 2.0,
        ..line
    };
    assert!(matches!(
        Segment::prepare(1.0, 0.0, crossing),
        Err(SegmentError::CrossesZero { .. })
    ));
    assert!(matches!(
        Segment::prepare(0.0, 0.0, line),
        Err(SegmentError::InvalidMass { .. })
    ));
    assert!(matches!(
        Segment::prepare(1.0, -1.0, line),
        Err(SegmentError::InvalidLoadRatio { .. })
    ));
    let prepared = Segment::prepare(1.0, 0.0, line).unwrap();
    for (q0, expected) in [
        (-0.1, Segment::solve(1.0, 0.0, line, -0.1)),
        (f64::NAN, Segment::solve(1.0, 0.0, line, f64::NAN)),
    ] {
        let (got, expected) = (prepared.solve(q0).unwrap_err(), expected.unwrap_err());
        assert_eq!(format!("{got:?}"), format!("{expected:?}"));
    }
}

#[test]
fn end_on_pieces_of_the_bench_near_null() {
    // Two pieces of `plant_cost paper near`, opening and closing (the
    // series in 1/U and in U), against ξ from the closed form at 50 digits
    // (mpmath quadrature of Eq. 5 or 11, U from the same w = q0/η0).
    let m = 7.914463063650574;
    let d = 5.271237442453841e-3;
    let opening = line(1.0263612334205556e-6, 1.870750548787213e-4, d);
    let closing = line(8.329298206801282e-4, -5.718073452104757e-8, d);
    for (line, q0, xi) in [
        (opening, 7.253516842519001e-7, 5.66041150588818e-9),
        (closing, 5.889704230056069e-4, 3.1046023707803394e-6),
    ] {
        let seg = Segment::solve(m, 0.0, line, q0).unwrap();
        let end = seg.end().1.unwrap();
        assert!(
            (end / xi - 1.0).abs() < 1e-14,
            "{line:?}: {end:e} vs {xi:e}"
        );
    }
    // The closing one, τ = 5e-3 on τ₂₀ = 1.5e4: the incomplete beta
    // function (and `displacement_end`, with τ₂₀ − τ₂ as a difference) lose
    // 1e-10 of it.
    let seg = Segment::solve(m, 0.0, closing, 5.889704230056069e-4).unwrap();
    assert!((seg.displacement_end() / 3.1046023707803394e-6 - 1.0).abs() > 1e-11);
}
