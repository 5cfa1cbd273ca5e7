//! `servod design`: valve dimensions from performance (Sec. 5,
//! Eqs. 50–56), and the check that the designed rig meets them.

use anyhow::{anyhow, Result};
use clap::ArgGroup;
use firmware_model::analysis::design::{
    design, design_with_dither, DesignError, DitherDesign, Sizing, Specification,
    DEFAULT_DISCHARGE_COEFFICIENT, DEFAULT_OIL_DENSITY_KG_M3,
};
use firmware_model::analysis::dither::Dither;
use firmware_model::analysis::transfer_function;
use serde::Serialize;

use crate::analyze::{check_finite, m_omega, non_negative_number, num, positive_number};
use crate::output::{print_json, sig, Table};

/// Arguments of `servod design`.
#[derive(Debug, clap::Args)]
#[command(group(ArgGroup::new("sizing").required(true).args(["supply_pressure_pa", "piston_area_m2"])))]
pub struct Args {
    /// v_m, the maximum piston speed, m/s.
    #[arg(long, value_name = "M_S", allow_hyphen_values = true, value_parser = positive_number)]
    max_speed_m_s: f64,
    /// y_a, the maximum spool displacement (reached at v_m), m.
    #[arg(long, value_name = "M", allow_hyphen_values = true, value_parser = positive_number)]
    max_spool_m: f64,
    /// omega_m, the angular frequency of the -3 dB point, rad/s.
    #[arg(long, value_name = "RAD_S", allow_hyphen_values = true, value_parser = positive_number)]
    bandwidth_rad_s: f64,
    /// M_l, the load mass, kg.
    #[arg(long, value_name = "KG", allow_hyphen_values = true, value_parser = positive_number)]
    load_mass_kg: f64,
    /// F_l, the Coulomb friction, N.
    #[arg(long, value_name = "N", allow_hyphen_values = true, value_parser = non_negative_number)]
    friction_n: f64,
    /// The supply pressure p_s, Pa (the design gives A_a).
    #[arg(long, value_name = "PA", allow_hyphen_values = true, value_parser = positive_number)]
    supply_pressure_pa: Option<f64>,
    /// The piston area A_a, m^2 (the design gives p_s).
    #[arg(long, value_name = "M2", allow_hyphen_values = true, value_parser = positive_number)]
    piston_area_m2: Option<f64>,
    /// Design with a dither at this m Omega (Eqs. 55-56) instead of without
    /// (Eqs. 52-53), in [1e-12, 1e12].
    #[arg(long, value_name = "M", allow_hyphen_values = true, value_parser = m_omega)]
    dither_m_omega: Option<f64>,
    /// The dither amplitude y0, m (default: y_a, the case of the printed
    /// Eq. 56).
    #[arg(long, value_name = "M", requires = "dither_m_omega", allow_hyphen_values = true, value_parser = positive_number)]
    dither_amplitude_m: Option<f64>,
    /// C_q, the orifice discharge coefficient, in (0, 1].
    #[arg(long, value_name = "CQ", default_value_t = DEFAULT_DISCHARGE_COEFFICIENT, allow_hyphen_values = true, value_parser = discharge_coefficient)]
    discharge_coefficient: f64,
    /// rho, the oil density, kg/m^3.
    #[arg(long, value_name = "KG_M3", default_value_t = DEFAULT_OIL_DENSITY_KG_M3, allow_hyphen_values = true, value_parser = positive_number)]
    oil_density_kg_m3: f64,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

/// A clap value parser for C_q: a finite number in (0, 1].
fn discharge_coefficient(text: &str) -> Result<f64, String> {
    let value = positive_number(text)?;
    if value > 1.0 {
        return Err(format!(
            "{} must be in (0, 1]: an orifice passes at most its ideal flow",
            text.trim()
        ));
    }
    Ok(value)
}

/// The flag of a design input named by firmware-model (`max_spool_m` →
/// `--max-spool-m`), so that its errors name what the user typed.
fn with_flags(error: DesignError) -> anyhow::Error {
    let flag = |name: &str| format!("--{}", name.replace('_', "-"));
    match error {
        DesignError::NotFinite { name, value } => {
            anyhow!("{} {} must be a finite number", flag(name), num(value))
        }
        DesignError::NotPositive { name, value } => {
            anyhow!("{} {} must be > 0", flag(name), num(value))
        }
        DesignError::NegativeFriction { value } => {
            anyhow!("--friction-n {} must be >= 0", num(value))
        }
        DesignError::DischargeCoefficientOutOfRange { value } => {
            anyhow!("--discharge-coefficient {} must be in (0, 1]", num(value))
        }
        DesignError::DitherBeyondStroke { .. } => {
            anyhow!(error).context("--dither-amplitude-m against --max-spool-m")
        }
        DesignError::ResultOutOfRange { name, value } => {
            let quantity = match name {
                "piston_area_m2" => "A_a, m^2",
                "supply_pressure_pa" => "p_s, Pa",
                "orifice_coefficient" => "K_q",
                "orifice_width_m" => "b, m",
                "frequency_rad_s" => "the dither frequency, rad/s",
                other => other,
            };
            anyhow!(
                "the design's {quantity} = {} is not a finite positive number: the specification \
                 lies beyond double precision",
                num(value)
            )
        }
        other => anyhow!(other),
    }
}

#[derive(Serialize)]
struct DitherReport {
    m_omega: f64,
    alpha: f64,
    beta: f64,
    amplitude_m: f64,
    frequency_rad_s: f64,
    frequency_hz: f64,
}

#[derive(Serialize)]
struct Report {
    equations: &'static str,
    piston_area_m2: f64,
    supply_pressure_pa: f64,
    stall_force_n: f64,
    effective_pressure_pa: f64,
    orifice_coefficient: f64,
    orifice_width_m: f64,
    dither: Option<DitherReport>,
    /// v_m and omega_m of the designed rig through its transfer function.
    check_max_speed_m_s: f64,
    check_bandwidth_rad_s: f64,
}

pub fn run(args: Args) -> Result<()> {
    let spec = Specification {
        max_speed_m_s: args.max_speed_m_s,
        max_spool_m: args.max_spool_m,
        bandwidth_rad_s: args.bandwidth_rad_s,
        load_mass_kg: args.load_mass_kg,
        friction_n: args.friction_n,
        discharge_coefficient: args.discharge_coefficient,
        oil_density_kg_m3: args.oil_density_kg_m3,
    };
    let sizing = match (args.supply_pressure_pa, args.piston_area_m2) {
        (Some(p), _) => Sizing::SupplyPressure(p),
        (None, Some(a)) => Sizing::PistonArea(a),
        // clap's required group makes this unreachable; say so if not.
        (None, None) => anyhow::bail!("give --supply-pressure-pa or --piston-area-m2"),
    };
    let (d, equations) = match args.dither_m_omega {
        None => (
            design(&spec, sizing).map_err(with_flags)?,
            "52-54 (no dither)",
        ),
        Some(m_omega) => (
            design_with_dither(
                &spec,
                sizing,
                DitherDesign {
                    m_omega,
                    amplitude_m: args.dither_amplitude_m,
                },
                &Dither::new(),
            )
            .map_err(with_flags)?,
            "54-56 (dither)",
        ),
    };
    for i in d.implausible() {
        eprintln!(
            "servod: warning: the design's {} = {} {} lies outside {} .. {} {}, \
             the range of real servo valves and actuators; check the specification",
            i.quantity,
            sig(i.value, 4),
            i.unit,
            num(i.plausible.0),
            num(i.plausible.1),
            i.unit
        );
    }
    let rig = d.rig(&spec).map_err(with_flags)?;
    let g = match &d.dither {
        None => transfer_function::sinusoid(&rig, spec.max_spool_m),
        Some(dr) => transfer_function::dither(&rig, dr.amplitude_m, dr.coefficients),
    };
    let report = Report {
        equations,
        piston_area_m2: d.piston_area_m2,
        supply_pressure_pa: d.supply_pressure_pa,
        stall_force_n: d.stall_force_n,
        effective_pressure_pa: d.effective_pressure_pa,
        orifice_coefficient: d.orifice_coefficient,
        orifice_width_m: d.orifice_width_m,
        dither: d.dither.map(|dr| DitherReport {
            m_omega: dr.m_omega,
            alpha: dr.coefficients.alpha,
            beta: dr.coefficients.beta,
            amplitude_m: dr.amplitude_m,
            frequency_rad_s: dr.frequency_rad_s,
            frequency_hz: dr.frequency_hz(),
        }),
        check_max_speed_m_s: g.steady_velocity_m_s(spec.max_spool_m),
        check_bandwidth_rad_s: g.corner_rad_s(),
    };
    check_finite(
        &[
            ("check: v_m from K_v, m/s", report.check_max_speed_m_s),
            (
                "check: omega_m = 1/T_v, rad/s",
                report.check_bandwidth_rad_s,
            ),
        ],
        "the specification's values",
    )?;
    if args.json {
        return print_json(&report);
    }
    println!("Valve design by Eqs. {}\n", report.equations);
    let mut t = Table::new(&["quantity", "value"]);
    t.row(vec!["A_a, m^2".into(), sig(report.piston_area_m2, 6)]);
    t.row(vec!["p_s, Pa".into(), sig(report.supply_pressure_pa, 6)]);
    t.row(vec!["A_a p_s, N".into(), sig(report.stall_force_n, 6)]);
    t.row(vec![
        "p_s - F_l/A_a, Pa".into(),
        sig(report.effective_pressure_pa, 6),
    ]);
    t.row(vec!["K_q".into(), sig(report.orifice_coefficient, 6)]);
    t.row(vec![
        "b (Eq. 54), mm".into(),
        sig(report.orifice_width_m * 1e3, 6),
    ]);
    if let Some(dr) = &report.dither {
        t.row(vec!["dither m Omega".into(), sig(dr.m_omega, 5)]);
        t.row(vec![
            "alpha, beta".into(),
            format!("{:.6}, {:.6}", dr.alpha, dr.beta),
        ]);
        t.row(vec![
            "dither amplitude y0, m".into(),
            sig(dr.amplitude_m, 5),
        ]);
        t.row(vec!["dither frequency, Hz".into(), sig(dr.frequency_hz, 6)]);
    }
    t.row(vec![
        "check: v_m from K_v, m/s".into(),
        sig(report.check_max_speed_m_s, 6),
    ]);
    t.row(vec![
        "check: omega_m = 1/T_v, rad/s".into(),
        sig(report.check_bandwidth_rad_s, 6),
    ]);
    t.print();
    match report.dither {
        None => println!("\nEq. 53: A_a p_s = (sqrt2/3) M_l v_m omega_m + F_l; Eq. 52: K_q; Eq. 54: b."),
        Some(_) => println!(
            "\nEq. 56: A_a p_s = (beta/alpha)(y0/y_a) M_l v_m omega_m + F_l (printed without y0/y_a, i.e. y0 = y_a); Eq. 55: K_q; Eq. 54: b."
        ),
    }
    Ok(())
}
