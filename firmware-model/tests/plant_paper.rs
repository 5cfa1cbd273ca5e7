//! The `paper` fidelity against the paper's exact solutions: step (Eq. 13),
//! ramp from rest (Eq. 16), constant spool from a non-zero velocity
//! (Eqs. 8–9), the closing ramp (Eqs. 10–12) and a whole trapezoid
//! (Figs. 3–4) composed from them, also with the spool within a micrometre
//! of null (where Eq. 43 is stiffest); static load by Eq. 44; the
//! integrator's error at any step length.
//!
//! The closed forms are written out here from the paper (not taken from the
//! crate) so the test is independent of the code under test.

use core::f64::consts::SQRT_2;

use firmware_model::analysis::normalize::Normalization;
use firmware_model::plant::{HydraulicState, Hydraulics, Inputs, Plant, PlantConfig};
use firmware_model::rig::Rig;
use firmware_model::rig_file::RigFile;

/// φ(x) = √(1 + 8/x²) (Eq. 6; printed as ψ in Eqs. 10–12, 16).
fn phi(x: f64) -> f64 {
    (1.0 + 8.0 / (x * x)).sqrt()
}

/// Eq. 13: q after a unit step of η from rest.
fn step_q(m: f64, tau: f64) -> f64 {
    (SQRT_2 * tau / m).tanh() / SQRT_2
}

/// Eq. 16: q on the ramp η = ν τ from rest.
fn ramp_q(m: f64, nu: f64, tau: f64) -> f64 {
    nu * tau * (m * nu / 4.0) * (phi(m * nu) - 1.0)
}

/// Eqs. 8–9: q at τ after η is held at η₀ from q = q_B at τ = 0.
fn plateau_q(m: f64, eta0: f64, q_b: f64, tau: f64) -> f64 {
    let c2 = m * eta0 / SQRT_2 * (SQRT_2 * q_b / eta0).atanh();
    eta0 / SQRT_2 * (SQRT_2 * (tau + c2) / (m * eta0)).tanh()
}

/// Eqs. 10–12: q on the closing ramp η = 1 − ν τ (η₀ = 1) from q = q_C at
/// τ = 0. With z = q/η and z± = (mν/4)(1 ± φ) the straight solutions of
/// Eq. 10, (z − z₊)/(z − z₋) = R_C (ν τ₂)^φ, τ₂ = 1/ν − τ.
fn closing_q(m: f64, nu: f64, q_c: f64, tau: f64) -> f64 {
    let a = m * nu / 4.0;
    let f = phi(m * nu);
    let (zp, zm) = (a * (1.0 + f), a * (1.0 - f));
    let r_c = (q_c - zp) / (q_c - zm);
    let tau2 = 1.0 / nu - tau;
    let r = r_c * (nu * tau2).powf(f);
    nu * tau2 * (zp - r * zm) / (1.0 - r)
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

fn paper_hydraulics(rig: &Rig, internal_step_s: f64) -> Hydraulics {
    let config = PlantConfig {
        internal_step_s,
        ..PlantConfig::DEFAULT
    };
    rig.validate().unwrap();
    config.validate(rig).unwrap();
    Hydraulics::new(rig, &config)
}

/// Runs a constant spool `spool_m` from rest and returns the largest
/// relative velocity error against Eq. 13 over `samples` points up to
/// `t_end_s`, using `reference` (a rig whose p_s − F_l/A_a is the effective
/// pressure expected) for the normalization.
fn step_error(rig: &Rig, reference: &Rig, spool_m: f64, h: f64, t_end_s: f64) -> f64 {
    let n = Normalization::new(reference, spool_m.abs());
    let mut hyd = paper_hydraulics(rig, h);
    let samples = 200;
    let dt = t_end_s / samples as f64;
    let mut worst: f64 = 0.0;
    for k in 1..=samples {
        hyd.step(dt, spool_m, spool_m);
        let t = k as f64 * dt;
        let exact = spool_m.signum() * n.velocity_from_q(step_q(n.m(), n.tau_from_time(t)));
        worst = worst.max(rel(hyd.state().piston_velocity_m_s, exact));
    }
    worst
}

#[test]
fn step_matches_eq_13_to_1e_6() {
    let rig = Rig::FIG11;
    let n = Normalization::new(&rig, rig.spool_stroke_m);
    // Eq. 15: T_v = 0.527 m / (dτ/dt); run to 5 T_v.
    let t_v = 0.527 * n.m() / rig.tau_per_second();
    let err = step_error(&rig, &rig, rig.spool_stroke_m, 1.0e-5, 5.0 * t_v);
    let err_neg = step_error(&rig, &rig, -rig.spool_stroke_m, 1.0e-5, 5.0 * t_v);
    let err_half = step_error(&rig, &rig, rig.spool_stroke_m, 0.5e-5, 5.0 * t_v);
    let small = step_error(&rig, &rig, 0.01 * rig.spool_stroke_m, 1.0e-5, 0.1 * t_v);
    eprintln!(
        "Eq. 13 step: m = {:.4}, T_v = {:.3} ms, max rel. velocity error: h = 10 us {err:.3e}, \
         y < 0 {err_neg:.3e}, h = 5 us {err_half:.3e}; 1 % stroke {small:.3e}",
        n.m(),
        t_v * 1e3
    );
    assert!(err < 1e-12, "{err}");
    assert!(err_neg < 1e-12, "{err_neg}");
    assert!(err_half < 1e-12, "{err_half}");
    assert!(small < 1e-12, "{small}");
}

#[test]
fn step_under_static_load_follows_eq_44() {
    // λ = 0.2 (Eq. 45): Δ_eff = Δ(1 ∓ λ) for y ≷ 0, i.e. the friction
    // pressure F_l/A_a grows (y > 0) or shrinks (y < 0) by P_l/A_a.
    let mut rig = Rig::FIG11;
    rig.static_load_n = 0.2 * rig.piston_area_m2 * rig.effective_pressure_pa();
    let mut pushing = rig;
    pushing.static_load_n = 0.0;
    pushing.friction_n = rig.friction_n + rig.static_load_n;
    let mut helped = pushing;
    helped.friction_n = rig.friction_n - rig.static_load_n;
    let n = Normalization::new(&rig, rig.spool_stroke_m);
    let t_end = 4.0 * n.m() / rig.tau_per_second();
    let up = step_error(&rig, &pushing, rig.spool_stroke_m, 1.0e-5, t_end);
    let down = step_error(&rig, &helped, -rig.spool_stroke_m, 1.0e-5, t_end);
    eprintln!("Eq. 44 static load lambda = 0.2: y > 0 {up:.3e}, y < 0 {down:.3e}");
    assert!(up < 1e-12 && down < 1e-12, "{up} {down}");
}

#[test]
fn step_integrator_error_is_round_off_at_any_step() {
    // Against the exact Eq. 13: the pieces are the closed forms, so the
    // error is round-off whatever the step (an RK4 would show h⁴ here).
    let rig = Rig::FIG11;
    let n = Normalization::new(&rig, rig.spool_stroke_m);
    let t_end = 0.02;
    let run = |h: f64| {
        let mut hyd = paper_hydraulics(&rig, h);
        hyd.step(t_end, rig.spool_stroke_m, rig.spool_stroke_m);
        hyd.state().piston_velocity_m_s
    };
    let exact = n.velocity_from_q(step_q(n.m(), n.tau_from_time(t_end)));
    let (v1, v2, v4) = (run(4.0e-5), run(2.0e-5), run(1.0e-5));
    let e1 = rel(v1, exact);
    let e2 = rel(v2, exact);
    let e4 = rel(v4, exact);
    eprintln!(
        "Eq. 13 at t = 20 ms: rel. error h = 40 us {e1:.3e}, 20 us {e2:.3e}, 10 us {e4:.3e}; \
         one 20 ms step {:.3e}",
        rel(run(t_end), exact)
    );
    for e in [e1, e2, e4, rel(run(t_end), exact)] {
        assert!(e < 1e-12, "{e1} {e2} {e4}");
    }
}

/// Drives a ramp y = w t from rest and returns the worst relative error
/// against Eq. 16 over the ramp.
fn ramp_error(rig: &Rig, w: f64, t_ramp_s: f64, samples: usize) -> f64 {
    let n = Normalization::new(rig, rig.spool_stroke_m);
    let nu = n.nu_from_spool_speed(w);
    let mut hyd = paper_hydraulics(rig, 1.0e-5);
    let dt = t_ramp_s / samples as f64;
    let mut worst: f64 = 0.0;
    for k in 1..=samples {
        let y0 = w * dt * (k - 1) as f64;
        let y1 = w * dt * k as f64;
        hyd.step(dt, y0, y1);
        let exact = n.velocity_from_q(ramp_q(n.m(), nu, n.tau_from_time(k as f64 * dt)));
        worst = worst.max(rel(hyd.state().piston_velocity_m_s, exact));
    }
    worst
}

#[test]
fn ramp_matches_eq_16() {
    let rig = Rig::FIG11;
    // Full stroke in 0.5 ms (the default slew limit) and in 20 ms.
    let fast = ramp_error(&rig, 1.2, 0.5e-3, 50);
    let slow = ramp_error(&rig, rig.spool_stroke_m / 0.02, 0.02, 200);
    // A light load makes mν small: the start of the ramp is stiff, and the
    // backward-Euler pieces must carry it.
    let mut light = rig;
    light.load_mass_kg = 0.01;
    let light_err = ramp_error(&light, rig.spool_stroke_m / 0.02, 0.02, 200);
    let m_nu = |r: &Rig, w: f64| {
        let n = Normalization::new(r, r.spool_stroke_m);
        n.m() * n.nu_from_spool_speed(w)
    };
    eprintln!(
        "Eq. 16 ramp from rest, max rel. velocity error: m nu = {:.3}: {fast:.3e}; \
         m nu = {:.3}: {slow:.3e}; m nu = {:.5} (light load): {light_err:.3e}",
        m_nu(&rig, 1.2),
        m_nu(&rig, rig.spool_stroke_m / 0.02),
        m_nu(&light, rig.spool_stroke_m / 0.02)
    );
    assert!(fast < 1e-12 && slow < 1e-12 && light_err < 1e-12);
}

#[test]
fn plateau_from_moving_piston_matches_eqs_8_9() {
    let rig = Rig::FIG11;
    let y = 0.5 * rig.spool_stroke_m;
    let n = Normalization::new(&rig, y);
    let mut hyd = paper_hydraulics(&rig, 1.0e-5);
    for q_b in [0.2, 0.6] {
        hyd.set_state(HydraulicState {
            piston_position_m: 0.0,
            piston_velocity_m_s: n.velocity_from_q(q_b),
            pressure_a_pa: 0.0,
            pressure_b_pa: 0.0,
        });
        let mut worst: f64 = 0.0;
        let dt = 1.0e-4;
        for k in 1..=200 {
            hyd.step(dt, y, y);
            let exact =
                n.velocity_from_q(plateau_q(n.m(), 1.0, q_b, n.tau_from_time(k as f64 * dt)));
            worst = worst.max(rel(hyd.state().piston_velocity_m_s, exact));
        }
        eprintln!("Eqs. 8-9 plateau from q_B = {q_b}: max rel. velocity error {worst:.3e}");
        assert!(worst < 1e-12, "{worst}");
    }
}

/// ∫₀^τ q by composite Simpson on 4000 intervals (the reference
/// displacement, from the closed-form velocities above).
fn integral(q: impl Fn(f64) -> f64, tau: f64) -> f64 {
    let n = 4000;
    let h = tau / n as f64;
    let inner: f64 = (1..n)
        .map(|k| q(k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 })
        .sum();
    h / 3.0 * (q(0.0) + inner + q(tau))
}

/// One trapezoid of Fig. 3 from rest: ramp 0 → y_m in `t_ramp`, plateau for
/// `t_flat`, ramp back to 0 in `t_ramp`. Returns the worst relative errors
/// on (opening ramp, plateau, closing ramp down to |η| = `eta_floor`, the
/// piston's displacement at the end) and the velocity when the valve has
/// closed.
fn trapezoid_errors(
    plant_path: bool,
    y_m: f64,
    t_ramp: f64,
    t_flat: f64,
    eta_floor: f64,
) -> ([f64; 4], f64) {
    let rig = Rig::FIG11;
    let n = Normalization::new(&rig, y_m);
    let m = n.m();
    let w = y_m / t_ramp;
    let nu = n.nu_from_spool_speed(w);
    let mut file = RigFile::FIG11;
    file.sensors = firmware_model::plant::SensorConfig::IDEAL;
    let mut plant = Plant::try_from(&file).unwrap();
    let mut hyd = paper_hydraulics(&rig, 1.0e-5);
    let samples = 100;
    let mut worst = [0.0f64; 4];
    let mut x = 0.0;
    // Drives one straight piece and returns the velocity at its end.
    let mut drive = |dt: f64, y0: f64, y1: f64| -> f64 {
        if plant_path {
            let out = plant.step(dt, &Inputs::spool(y1));
            x = out.piston_position_m;
            out.piston_velocity_m_s
        } else {
            hyd.step(dt, y0, y1);
            x = hyd.state().piston_position_m;
            hyd.state().piston_velocity_m_s
        }
    };
    let dt = t_ramp / samples as f64;
    let mut v = 0.0;
    for k in 1..=samples {
        v = drive(dt, w * dt * (k - 1) as f64, w * dt * k as f64);
        let exact = n.velocity_from_q(ramp_q(m, nu, n.tau_from_time(k as f64 * dt)));
        worst[0] = worst[0].max(rel(v, exact));
    }
    let q_b = ramp_q(m, nu, n.tau_from_time(t_ramp));
    let dt = t_flat / samples as f64;
    for k in 1..=samples {
        v = drive(dt, y_m, y_m);
        let exact = n.velocity_from_q(plateau_q(m, 1.0, q_b, n.tau_from_time(k as f64 * dt)));
        worst[1] = worst[1].max(rel(v, exact));
    }
    let q_c = plateau_q(m, 1.0, q_b, n.tau_from_time(t_flat));
    let dt = t_ramp / samples as f64;
    for k in 1..=samples {
        let y1 = y_m - w * dt * k as f64;
        let y1 = if k == samples { 0.0 } else { y1 };
        v = drive(dt, y_m - w * dt * (k - 1) as f64, y1);
        if y1 / y_m >= eta_floor {
            let exact = n.velocity_from_q(closing_q(m, nu, q_c, n.tau_from_time(k as f64 * dt)));
            worst[2] = worst[2].max(rel(v, exact));
        }
    }
    let (tau_ramp, tau_flat) = (n.tau_from_time(t_ramp), n.tau_from_time(t_flat));
    let xi = integral(|t| ramp_q(m, nu, t), tau_ramp)
        + integral(|t| plateau_q(m, 1.0, q_b, t), tau_flat)
        + integral(
            |t| closing_q(m, nu, q_c, t.min(tau_ramp * (1.0 - 1e-12))),
            tau_ramp,
        );
    worst[3] = rel(x, n.displacement_from_xi(xi));
    (worst, v)
}

#[test]
fn trapezoid_matches_composed_exact_solution() {
    let y_m = Rig::FIG11.spool_stroke_m;
    // The default pilot's slope (0.5 ms per stroke) and a plateau of 2 ms;
    // then a slow one (5 ms ramps, 10 ms plateau).
    for (t_ramp, t_flat) in [(0.5e-3, 2.0e-3), (5.0e-3, 10.0e-3)] {
        let (errors, v_closed) = trapezoid_errors(false, y_m, t_ramp, t_flat, 0.01);
        let (deep, _) = trapezoid_errors(false, y_m, t_ramp, t_flat, 1e-9);
        eprintln!("closing ramp down to the last sample: {:.3e}", deep[2]);
        let (via_plant, _) = trapezoid_errors(true, y_m, t_ramp, t_flat, 0.01);
        eprintln!(
            "trapezoid ramp {:.1} ms, plateau {:.1} ms: max rel. error opening {:.3e}, \
             plateau {:.3e}, closing (to eta = 0.01) {:.3e}, displacement {:.3e}; \
             v at closure {v_closed:e}; via Plant spool override: {via_plant:?}",
            t_ramp * 1e3,
            t_flat * 1e3,
            errors[0],
            errors[1],
            errors[2],
            errors[3],
        );
        // Velocities to round-off; the displacement to the reference
        // quadrature's own accuracy.
        for (e, limit) in errors
            .iter()
            .chain(via_plant.iter())
            .zip([1e-12, 1e-12, 1e-12, 1e-10].iter().cycle())
        {
            assert!(e < limit, "{errors:?} {via_plant:?}");
        }
        assert!(deep[2] < 1e-12, "{deep:?}");
        assert_eq!(v_closed, 0.0, "a closed valve holds the piston");
    }
}

#[test]
fn trapezoid_near_spool_null_matches_composed_exact_solution() {
    // A spool within a micrometre (and a nanometre) of centre, as in a
    // position loop at rest: Eq. 43's local time constant is 4.4 µs (and
    // 9 ns) against the 10 µs step, so this is where an explicit integrator
    // fails or crawls; the exact pieces do not notice.
    // The displacement is checked against a 4000-interval Simpson of the
    // closed forms, which the 1 nm case's boundary layers limit to ~1e-8.
    for (y_m, t_ramp, t_flat, x_limit) in [
        (0.5e-6, 50.0e-6, 1.0e-3, 1e-10),
        (1.0e-9, 20.0e-6, 0.2e-3, 1e-7),
    ] {
        for plant_path in [false, true] {
            let (errors, v_closed) = trapezoid_errors(plant_path, y_m, t_ramp, t_flat, 0.01);
            eprintln!(
                "near null y_m = {y_m:e} m, ramp {:.0} us, plateau {:.1} ms, plant {plant_path}: \
                 max rel. error opening, plateau, closing, displacement {errors:?}",
                t_ramp * 1e6,
                t_flat * 1e3,
            );
            for (e, limit) in errors.iter().zip([1e-12, 1e-12, 1e-12, x_limit]) {
                assert!(*e < limit, "{errors:?}");
            }
            assert_eq!(v_closed, 0.0, "a closed valve holds the piston");
        }
    }
}

#[test]
fn reversing_trapezoid_is_antisymmetric_and_robust() {
    // A full period of Fig. 3's trapezoid, through y = 0 mid-ramp: the
    // second half (from the zero crossing at 3 ms) mirrors the first.
    let rig = Rig::FIG11;
    let mut hyd = paper_hydraulics(&rig, 1.0e-5);
    let y_m = rig.spool_stroke_m;
    let spool = |t_us: i64| -> f64 {
        let t = t_us as f64;
        match t_us {
            0..=500 => y_m * t / 500.0,
            501..=2500 => y_m,
            2501..=3500 => y_m * (3000.0 - t) / 500.0,
            3501..=5500 => -y_m,
            _ => -y_m * (6000.0 - t) / 500.0,
        }
    };
    let mut trace = Vec::new();
    for k in 0..6000 {
        let (a, b) = (spool(k), spool(k + 1));
        hyd.step(1.0e-6, a, b);
        let s = hyd.state();
        assert!(s.piston_velocity_m_s.is_finite());
        // The piston never moves against the opened valve.
        assert!(s.piston_velocity_m_s * b >= 0.0, "{s:?} at y = {b}");
        trace.push(s.piston_velocity_m_s);
    }
    assert_eq!(trace[2999], 0.0, "closed at 3 ms");
    assert_eq!(hyd.state().piston_velocity_m_s, 0.0);
    for k in 0..3000 {
        let (a, b) = (trace[k], trace[3000 + k]);
        assert!((a + b).abs() <= 1e-9 * a.abs().max(1e-6), "{k}: {a} {b}");
    }
}
