//! Sanity of the `compressible` fidelity: pressures stay ≥ 0 (and the floor
//! is reached under hard reversals), the steady velocity is the paper's,
//! the transient approaches the incompressible one as the oil stiffens,
//! the end stops hold, stiction holds a piston that cannot break free.

use core::f64::consts::SQRT_2;

use firmware_model::analysis::normalize::Normalization;
use firmware_model::plant::{Fidelity, Hydraulics, Inputs, Plant, PlantConfig, SensorConfig};
use firmware_model::rig::Rig;
use firmware_model::rig_file::RigFile;

fn compressible_file() -> RigFile {
    let mut file = RigFile::FIG11;
    file.sensors = SensorConfig::IDEAL;
    file.plant.fidelity = Fidelity::Compressible;
    file
}

fn hydraulics(rig: &Rig, config: &PlantConfig) -> Hydraulics {
    rig.validate().unwrap();
    config.validate(rig).unwrap();
    Hydraulics::new(rig, config)
}

#[test]
fn pressures_stay_non_negative_under_hard_reversals() {
    // ±2x rated pulses at 250 Hz and at 50 Hz with the 10 kg load: when the
    // valve reverses, the chamber the moving mass expands is opened to
    // return and would go below zero without the floor.
    for period_s in [4.0e-3, 20.0e-3] {
        let mut plant = Plant::try_from(&compressible_file()).unwrap();
        let rated = RigFile::FIG11.pilot.rated_current_a;
        let dt = 1.0e-5;
        let steps = (5.0 * period_s / dt) as usize;
        let mut min_p = f64::INFINITY;
        let mut max_p: f64 = 0.0;
        let mut floor_hits = 0;
        for k in 0..steps {
            let t = k as f64 * dt;
            let sign = if (t / period_s).fract() < 0.5 {
                1.0
            } else {
                -1.0
            };
            let out = plant.step(dt, &Inputs::current(sign * 2.0 * rated));
            for p in [out.pressure_a_pa, out.pressure_b_pa] {
                assert!(p.is_finite());
                min_p = min_p.min(p);
                max_p = max_p.max(p);
                if p == 0.0 {
                    floor_hits += 1;
                }
            }
        }
        eprintln!(
            "reversals, period {:.0} ms: pressures in [{min_p:.1}, {max_p:.4e}] Pa, \
             {floor_hits} samples on the cavitation floor",
            period_s * 1e3
        );
        assert!(min_p >= 0.0);
        assert!(floor_hits > 0, "the floor should engage");
    }
}

#[test]
fn steady_velocity_is_the_incompressible_one() {
    let rig = Rig::FIG11;
    let y = rig.spool_stroke_m;
    // Eq. 50 / Eq. 13 as τ → ∞: v = K_q y √(p_s − F_l/A_a) / (√2 A_a).
    let v_paper = rig.orifice_coefficient() * y * rig.effective_pressure_pa().sqrt()
        / (SQRT_2 * rig.piston_area_m2);
    for leakage in [0.0, 1.0e-13] {
        let mut config = compressible_file().plant;
        config.compressible.leakage_coefficient_m3_s_pa = leakage;
        let mut hyd = hydraulics(&rig, &config);
        hyd.step(0.08, y, y);
        let v = hyd.state().piston_velocity_m_s;
        let rel = (v / v_paper - 1.0).abs();
        eprintln!("steady velocity, leakage {leakage:e}: {v:.6} m/s vs paper {v_paper:.6} (rel {rel:.2e})");
        let tolerance = if leakage == 0.0 { 1e-4 } else { 2e-3 };
        assert!(rel < tolerance, "{rel}");
        // Symmetric valve: p_a + p_b = p_s in steady motion.
        let s = hyd.state();
        assert!(((s.pressure_a_pa + s.pressure_b_pa) / rig.supply_pressure_pa - 1.0).abs() < 2e-3);
    }
}

#[test]
fn stiff_oil_approaches_the_paper_model() {
    let rig = Rig::FIG11;
    let y = rig.spool_stroke_m;
    let n = Normalization::new(&rig, y);
    let t_end = 0.03;
    let samples = 300;
    let mut errors = Vec::new();
    for (beta, h) in [(1.4e9, 1.0e-5), (1.4e10, 1.0e-6), (1.4e11, 1.0e-7)] {
        let mut config = compressible_file().plant;
        config.compressible.bulk_modulus_pa = beta;
        config.compressible.leakage_coefficient_m3_s_pa = 0.0;
        config.internal_step_s = h;
        let mut hyd = hydraulics(&rig, &config);
        let mut worst: f64 = 0.0;
        for k in 1..=samples {
            hyd.step(t_end / samples as f64, y, y);
            let t = k as f64 * t_end / samples as f64;
            let q = (SQRT_2 * n.tau_from_time(t) / n.m()).tanh() / SQRT_2;
            let exact = n.velocity_from_q(q);
            worst = worst.max((hyd.state().piston_velocity_m_s - exact).abs());
        }
        errors.push(worst / n.velocity_from_q(1.0 / SQRT_2));
    }
    eprintln!(
        "compressible vs Eq. 13, max |v - v_paper| / v_steady: beta = 1.4e9 {:.3e}, \
         1.4e10 {:.3e}, 1.4e11 {:.3e}",
        errors[0], errors[1], errors[2]
    );
    assert!(
        errors[1] < 0.5 * errors[0] && errors[2] < 0.5 * errors[1],
        "{errors:?}"
    );
    assert!(errors[2] < 0.01, "{errors:?}");
}

#[test]
fn end_stops_hold_and_release() {
    for fidelity in [Fidelity::Compressible, Fidelity::Paper] {
        let mut file = compressible_file();
        file.plant.fidelity = fidelity;
        let stroke = file.plant.piston_stroke_m;
        let mut plant = Plant::try_from(&file).unwrap();
        let y = file.hydraulics.spool_stroke_m;
        // Full opening for 0.6 s: 0.22 m/s would carry the piston 130 mm.
        let mut out = plant.step(0.0, &Inputs::spool(y));
        for _ in 0..600 {
            out = plant.step(1.0e-3, &Inputs::spool(y));
            assert!(out.piston_position_m <= stroke);
        }
        assert_eq!(out.piston_position_m, stroke, "{fidelity:?}");
        assert_eq!(out.piston_velocity_m_s, 0.0, "{fidelity:?}");
        // Blocked: no flow, so chamber A sits at supply and B at return.
        let ps = file.hydraulics.supply_pressure_pa;
        assert!(
            (out.pressure_a_pa / ps - 1.0).abs() < 1e-3,
            "{fidelity:?} {out:?}"
        );
        assert!(out.pressure_b_pa / ps < 1e-3, "{fidelity:?} {out:?}");
        // Reverse the valve: it leaves the stop.
        for _ in 0..20 {
            out = plant.step(1.0e-3, &Inputs::spool(-y));
        }
        assert!(
            out.piston_position_m < stroke - 1e-3,
            "{fidelity:?} {out:?}"
        );
        assert!(out.piston_velocity_m_s < 0.0);
    }
}

#[test]
fn stiction_holds_until_the_breakaway_force() {
    let rig = Rig::FIG11;
    let y = rig.spool_stroke_m;
    // A p_s = 269 N is the most the valve can push with.
    let max_push = rig.piston_area_m2 * rig.supply_pressure_pa;
    for (excess, moves) in [(max_push + 10.0 - rig.friction_n, false), (150.0, true)] {
        let mut config = compressible_file().plant;
        config.compressible.stiction_excess_n = excess;
        let mut hyd = hydraulics(&rig, &config);
        hyd.step(0.05, y, y);
        let s = hyd.state();
        if moves {
            assert!(s.piston_position_m > 1e-3, "{s:?}");
        } else {
            assert_eq!(s.piston_position_m, 0.0, "{s:?}");
            assert_eq!(s.piston_velocity_m_s, 0.0, "{s:?}");
            assert!((s.pressure_a_pa / rig.supply_pressure_pa - 1.0).abs() < 1e-3);
        }
    }
}

#[test]
fn closed_valve_holds_a_static_load_until_the_seal_leaks() {
    // A static load with the valve closed: the trapped oil (initialised at
    // the holding pressures) keeps the piston in place...
    let mut file = compressible_file();
    let load_n = 100.0;
    file.hydraulics.static_load_n = load_n;
    file.plant.compressible.leakage_coefficient_m3_s_pa = 0.0;
    let mut plant = Plant::try_from(&file).unwrap();
    let out = plant.step(0.2, &Inputs::spool(0.0));
    assert_eq!(out.piston_position_m, 0.0, "{out:?}");
    let area = file.hydraulics.piston_area_m2;
    assert!(((out.pressure_a_pa - out.pressure_b_pa) * area / load_n - 1.0).abs() < 1e-9);
    // ... unless the seal leaks: then the load pressure bleeds down until
    // friction can no longer hold, and the piston creeps at the speed the
    // leak allows, A_a v = −C_l (P_l − F_l)/A_a.
    let leak = 1.0e-13;
    file.plant.compressible.leakage_coefficient_m3_s_pa = leak;
    let mut plant = Plant::try_from(&file).unwrap();
    let out = plant.step(0.5, &Inputs::spool(0.0));
    let creep = -leak * (load_n - file.hydraulics.friction_n) / (area * area);
    eprintln!(
        "leaking seal: creep {:.4e} m/s, predicted {creep:.4e}",
        out.piston_velocity_m_s
    );
    assert!(
        (out.piston_velocity_m_s / creep - 1.0).abs() < 0.02,
        "{out:?}"
    );
}
