//! The design criteria (Eqs. 50–56) invert the equivalent transfer
//! functions (Eqs. 33, 49): a rig built from a design's numbers has
//! K_v y_a = v_m and 1/T_v = ω_m, to rounding.

use firmware_model::analysis::design::{
    design, design_with_dither, DitherDesign, Sizing, Specification,
};
use firmware_model::analysis::dither::Dither;
use firmware_model::analysis::normalize::Normalization;
use firmware_model::analysis::transfer_function;
use firmware_model::rig::Rig;
use proptest::prelude::*;

fn close(what: &str, got: f64, want: f64) -> Result<(), TestCaseError> {
    let err = (got / want - 1.0).abs();
    prop_assert!(err <= 1e-9, "{what}: got {got:e}, want {want:e} ({err:e})");
    Ok(())
}

fn spec_strategy() -> impl Strategy<Value = Specification> {
    (
        -3.0f64..1.0,  // log10 v_m, m/s
        -5.0f64..-2.0, // log10 y_a, m
        0.0f64..4.0,   // log10 ω_m, rad/s
        -1.0f64..3.0,  // log10 M_l, kg
        0.0f64..100.0, // F_l per the inertial force M_l v_m ω_m
        0.3f64..1.0,   // C_q
        700.0f64..1000.0,
    )
        .prop_map(|(v, y, w, m, f, cq, rho)| Specification {
            max_speed_m_s: 10f64.powf(v),
            max_spool_m: 10f64.powf(y),
            bandwidth_rad_s: 10f64.powf(w),
            load_mass_kg: 10f64.powf(m),
            // The round trip passes through p_s − F_l/A_a, which loses
            // digits in proportion to F_l/(A_a p_s − F_l) (Eq. 53): with
            // friction a million times the force that drives the load at the
            // rated bandwidth, 1e-9 is out of reach of f64 (found by
            // proptest: 2e-8 at F_l/(M v ω) = 2e6). A servo's friction is at
            // most ~100 times that force, which is what is sampled.
            friction_n: f * 10f64.powf(m) * 10f64.powf(v) * 10f64.powf(w),
            discharge_coefficient: cq,
            oil_density_kg_m3: rho,
        })
}

fn sizing_strategy() -> impl Strategy<Value = Sizing> {
    prop_oneof![
        (5.0f64..7.5).prop_map(|p| Sizing::SupplyPressure(10f64.powf(p))),
        (-5.0f64..-2.0).prop_map(|a| Sizing::PistonArea(10f64.powf(a))),
    ]
}

fn check_sizing(sizing: Sizing, rig: &Rig) -> Result<(), TestCaseError> {
    match sizing {
        Sizing::SupplyPressure(p) => prop_assert_eq!(rig.supply_pressure_pa, p),
        Sizing::PistonArea(a) => prop_assert_eq!(rig.piston_area_m2, a),
    }
    Ok(())
}

proptest! {
    #[test]
    fn design_without_dither_inverts_eq_33(spec in spec_strategy(), sizing in sizing_strategy()) {
        let d = design(&spec, sizing).unwrap();
        let rig = d.rig(&spec).unwrap();
        check_sizing(sizing, &rig)?;
        // Eq. 54 back: K_q = C_q b √(2/ρ).
        close("K_q", rig.orifice_coefficient(), d.orifice_coefficient)?;
        let g = transfer_function::sinusoid(&rig, spec.max_spool_m);
        close("v_m", g.gain_per_s * spec.max_spool_m, spec.max_speed_m_s)?;
        close("omega_m", 1.0 / g.time_constant_s, spec.bandwidth_rad_s)?;
        close("Eq. 50", rig.max_piston_speed_m_s(), spec.max_speed_m_s)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn design_with_dither_inverts_eq_49(
        spec in spec_strategy(),
        sizing in sizing_strategy(),
        log_m_omega in -2.0f64..2.0,
        amplitude_fraction in prop_oneof![Just(None), (0.05f64..1.0).prop_map(Some)],
    ) {
        let dither = Dither::new();
        let m_omega = 10f64.powf(log_m_omega);
        let amplitude_m = amplitude_fraction.map(|f| f * spec.max_spool_m);
        let d = design_with_dither(&spec, sizing, DitherDesign { m_omega, amplitude_m }, &dither)
            .unwrap();
        let rig = d.rig(&spec).unwrap();
        check_sizing(sizing, &rig)?;
        let dr = d.dither.unwrap();
        prop_assert_eq!(dr.amplitude_m, amplitude_m.unwrap_or(spec.max_spool_m));
        let g = transfer_function::dither(&rig, dr.amplitude_m, dr.coefficients);
        close("v_m", g.gain_per_s * spec.max_spool_m, spec.max_speed_m_s)?;
        close("omega_m", 1.0 / g.time_constant_s, spec.bandwidth_rad_s)?;
        // The returned dither frequency realizes the specified mΩ.
        let n = Normalization::new(&rig, dr.amplitude_m);
        close("m_omega", n.m_omega_from_rad_s(dr.frequency_rad_s), m_omega)?;
    }
}

#[test]
fn printed_eq_56_is_the_case_of_a_full_stroke_dither() {
    let dither = Dither::new();
    let spec = Specification::with_fig11_fluid(0.2, 0.6e-3, 100.0, 10.0, 58.8399);
    let d = design_with_dither(
        &spec,
        Sizing::PistonArea(1.374e-4),
        DitherDesign {
            m_omega: 10.0,
            amplitude_m: None,
        },
        &dither,
    )
    .unwrap();
    let c = d.dither.unwrap().coefficients;
    let printed_56 =
        c.beta / c.alpha * spec.load_mass_kg * spec.max_speed_m_s * spec.bandwidth_rad_s
            + spec.friction_n;
    assert!((d.stall_force_n / printed_56 - 1.0).abs() < 1e-14);
}
