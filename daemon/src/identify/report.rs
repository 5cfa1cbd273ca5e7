//! What `servod identify` prints (tables, or `--json`) and the fitted rig
//! file's text.

use anyhow::{Context, Result};
use firmware_model::control::config::ControlConfig;
use firmware_model::rig_file::RigFile;
use hil_sim::identify::fit::Estimate;
use hil_sim::identify::plan::Settings;
use hil_sim::identify::session::TestRecord;
use hil_sim::identify::Identification;
use serde::Serialize;

use super::Args;
use crate::output::{sig, Table};

/// The rig-file keys the fit writes (the friction only with a static load).
pub const FITTED_KEYS: [&str; 3] = [
    "hydraulics.orifice_width_m",
    "hydraulics.load_mass_kg",
    "hydraulics.friction_n",
];

/// The keys kept at the prior's values (the friction unless fitted).
pub const KEPT_KEYS: [&str; 7] = [
    "hydraulics.discharge_coefficient",
    "hydraulics.oil_density_kg_m3",
    "hydraulics.piston_area_m2",
    "hydraulics.supply_pressure_pa",
    "hydraulics.friction_n",
    "hydraulics.spool_stroke_m",
    "hydraulics.static_load_n",
];

/// Why the friction is fitted.
pub const WITH_LOAD: &str = "with the prior's static load P_l > 0, lambda = P_l/(A_a (p_s - F_l/A_a)) \
     (Eqs. 43-45) makes p_s - F_l/A_a identifiable: written as hydraulics.friction_n with the prior's \
     p_s and A_a. C_q, rho, A_a, p_s and [pilot], [plant], [sensors] are the prior's.";

/// Why the other combinations are not fitted.
pub const NOT_IDENTIFIABLE: &str = "position alone fixes V = K_q sqrt(p_s - F_l/A_a)/A_a and \
     c = K_q M_l/(A_a^2 sqrt(p_s - F_l/A_a)) (Eq. 2); C_q, b, rho, A_a, p_s, F_l, M_l enter only \
     through them, and without a static load (P_l = 0) the friction ratio F_l/(A_a p_s) cannot be \
     told from p_s (Eqs. 43-46 need lambda != 0). [pilot], [plant] and [sensors] are the prior's.";

#[derive(Serialize)]
struct Value {
    value: f64,
    sigma: f64,
    prior: f64,
}

impl Value {
    fn new(e: Estimate, prior: f64) -> Value {
        Value {
            value: e.value,
            sigma: e.sigma,
            prior,
        }
    }

    fn cells(&self, name: &str, unit: &str) -> Vec<String> {
        vec![
            name.into(),
            sig(self.value, 6),
            sig(self.sigma, 2),
            sig(self.prior, 6),
            unit.into(),
        ]
    }
}

#[derive(Serialize)]
struct Fitted {
    velocity_scale_per_s: Value,
    mass_time_s_per_m: Value,
    /// Δ = p_s − F_l/A_a and F_l, with a static load only.
    effective_pressure_pa: Option<Value>,
    friction_n: Option<Value>,
    correlation: f64,
}

#[derive(Serialize)]
struct Equivalent {
    kv_per_s: Value,
    tv_s: Value,
}

/// The gain schedule's model at the configured dither (Eq. 49: K_v α,
/// T_v β; Eq. 33 without dither), fitted and prior.
#[derive(Serialize)]
struct Scheduled {
    kv_per_s: f64,
    tv_s: f64,
    prior_kv_per_s: f64,
    prior_tv_s: f64,
    dither_m_omega: f64,
}

#[derive(Serialize)]
struct Residuals {
    rms_m: f64,
    /// (test, rms m) of each test.
    per_test: Vec<(String, f64)>,
    max_m: f64,
    samples: usize,
    degrees_of_freedom: usize,
    iterations: u32,
}

#[derive(Serialize)]
struct Point {
    test: String,
    m_omega_nominal: f64,
    m_omega_fitted: f64,
    frequency_hz: f64,
    ramp_angle_deg: f64,
    y0_m: f64,
    measured_gain_per_s: f64,
    /// One sigma: sensor noise and the sampling error of the method.
    measured_gain_sigma_per_s: f64,
    fitted_gain_per_s: f64,
    prior_gain_per_s: f64,
    /// Fig. 12's ordinate: the measured gain in units of the fitted
    /// velocity scale, q₁ = |V₁| / (V y₀), beside the analysis's at
    /// `m_omega_fitted`.
    measured_q1: f64,
    fitted_q1: f64,
    measured_phase_deg: f64,
    measured_phase_sigma_deg: f64,
    fitted_phase_deg: f64,
    prior_phase_deg: f64,
}

#[derive(Serialize)]
struct Step {
    opening: f64,
    measured_steady_velocity_m_s: f64,
    fitted_steady_velocity_m_s: f64,
    measured_t63_s: f64,
    fitted_t63_s: f64,
}

/// The report.
#[derive(Serialize)]
pub struct Report {
    simulated_rig: String,
    prior: String,
    loop_hz: f64,
    fitted: Fitted,
    equivalent_eq33: Equivalent,
    schedule_eq49: Scheduled,
    written_keys: Vec<(&'static str, f64)>,
    kept_from_prior: Vec<&'static str>,
    not_identifiable: &'static str,
    residuals: Residuals,
    frequency_points: Vec<Point>,
    steps: Vec<Step>,
    out: String,
}

impl Report {
    pub fn new(
        id: &Identification,
        records: &[TestRecord],
        prior: &RigFile,
        settings: &Settings,
        control: &ControlConfig,
        args: &Args,
    ) -> Result<Report> {
        let f = &id.fit;
        let fitted_schedule = crate::run::schedule_for(&f.rig, control, None)
            .context("the gain schedule of the fitted rig")?;
        let prior_schedule = crate::run::schedule_for(prior, control, None)
            .context("the gain schedule of the prior rig")?;
        let names = records
            .iter()
            .filter(|r| r.test.omega_rad_s(settings.period_s).is_some())
            .map(|r| r.test.name());
        let frequency_points = id
            .points
            .iter()
            .zip(names)
            .map(|(p, test)| Point {
                test,
                m_omega_nominal: p.m_omega_nominal,
                m_omega_fitted: p.m_omega_fitted,
                frequency_hz: p.measured.frequency_hz,
                ramp_angle_deg: p.measured.ramp_angle_rad.to_degrees(),
                y0_m: p.measured.y0_m,
                measured_gain_per_s: p.measured.gain_per_s,
                measured_gain_sigma_per_s: p.gain_sigma_per_s,
                fitted_gain_per_s: p.fitted.gain_per_s,
                prior_gain_per_s: p.prior.gain_per_s,
                measured_q1: p.measured.gain_per_s / f.velocity_scale_per_s.value,
                fitted_q1: p.fitted.gain_per_s / f.velocity_scale_per_s.value,
                measured_phase_deg: p.measured.phase_rad.to_degrees(),
                measured_phase_sigma_deg: p.phase_sigma_rad.to_degrees(),
                fitted_phase_deg: p.fitted.phase_rad.to_degrees(),
                prior_phase_deg: p.prior.phase_rad.to_degrees(),
            })
            .collect();
        let steps = id
            .steps
            .iter()
            .map(|s| Step {
                opening: s.measured.opening,
                measured_steady_velocity_m_s: s.measured.steady_velocity_m_s,
                fitted_steady_velocity_m_s: s.fitted.steady_velocity_m_s,
                measured_t63_s: s.measured.t63_s,
                fitted_t63_s: s.fitted.t63_s,
            })
            .collect();
        Ok(Report {
            simulated_rig: args.simulate.as_ref().map_or_else(
                || format!("the rig on {}", args.iface.as_deref().unwrap_or("?")),
                |p| p.display().to_string(),
            ),
            prior: args.rig.as_ref().map_or_else(
                || "the config's rig (default: the built-in Fig. 11 rig)".into(),
                |p| p.display().to_string(),
            ),
            loop_hz: 1.0 / settings.period_s,
            fitted: Fitted {
                velocity_scale_per_s: Value::new(
                    f.velocity_scale_per_s,
                    prior.hydraulics.tau_per_second(),
                ),
                mass_time_s_per_m: Value::new(
                    f.mass_time_s_per_m,
                    hil_sim::identify::fit::mass_time_s_per_m(prior),
                ),
                effective_pressure_pa: f
                    .effective_pressure_pa
                    .map(|e| Value::new(e, prior.hydraulics.effective_pressure_pa())),
                friction_n: f
                    .friction_n
                    .map(|e| Value::new(e, prior.hydraulics.friction_n)),
                correlation: f.correlation,
            },
            equivalent_eq33: Equivalent {
                kv_per_s: Value::new(id.equivalent.kv_per_s, id.prior_equivalent.gain_per_s),
                tv_s: Value::new(id.equivalent.tv_s, id.prior_equivalent.time_constant_s),
            },
            schedule_eq49: Scheduled {
                kv_per_s: fitted_schedule.kv_per_s,
                tv_s: fitted_schedule.tv_s,
                prior_kv_per_s: prior_schedule.kv_per_s,
                prior_tv_s: prior_schedule.tv_s,
                dither_m_omega: fitted_schedule.m_omega,
            },
            written_keys: {
                let h = &f.rig.hydraulics;
                let mut keys = vec![
                    (FITTED_KEYS[0], h.orifice_width_m),
                    (FITTED_KEYS[1], h.load_mass_kg),
                ];
                if f.friction_n.is_some() {
                    keys.push((FITTED_KEYS[2], h.friction_n));
                }
                keys
            },
            kept_from_prior: KEPT_KEYS
                .iter()
                .copied()
                .filter(|k| f.friction_n.is_none() || *k != FITTED_KEYS[2])
                .collect(),
            not_identifiable: if f.friction_n.is_some() {
                WITH_LOAD
            } else {
                NOT_IDENTIFIABLE
            },
            residuals: Residuals {
                rms_m: f.residual_rms_m,
                per_test: records
                    .iter()
                    .map(|r| r.test.name())
                    .zip(f.test_residual_rms_m.iter().copied())
                    .collect(),
                max_m: f.residual_max_m,
                samples: f.samples,
                degrees_of_freedom: f.degrees_of_freedom,
                iterations: f.iterations,
            },
            frequency_points,
            steps,
            out: args.out.display().to_string(),
        })
    }

    /// The tables.
    pub fn print(&self) {
        println!(
            "servod identify: true rig {}, prior {}, {} Hz",
            self.simulated_rig,
            self.prior,
            sig(self.loop_hz, 6)
        );
        println!();
        println!("fitted (one sigma from the Jacobian and the residual variance):");
        let mut t = Table::new(&["quantity", "fitted", "sigma", "prior", "unit"]);
        let fit = &self.fitted;
        t.row(
            fit.velocity_scale_per_s
                .cells("V = K_q sqrt(p_s - F_l/A_a)/A_a (Eq. 2)", "1/s"),
        );
        t.row(
            fit.mass_time_s_per_m
                .cells("c = K_q M_l/(A_a^2 sqrt(p_s - F_l/A_a)) (Eq. 2)", "s/m"),
        );
        if let Some(d) = &fit.effective_pressure_pa {
            t.row(d.cells("p_s - F_l/A_a (Eqs. 43-45, static load)", "Pa"));
        }
        if let Some(friction) = &fit.friction_n {
            t.row(friction.cells("F_l (with the prior's p_s, A_a)", "N"));
        }
        let e = &self.equivalent_eq33;
        t.row(e.kv_per_s.cells("K_v (Eq. 33)", "1/s"));
        t.row(e.tv_s.cells("T_v (Eq. 33, full-stroke sinusoid)", "s"));
        t.print();
        println!("correlation of V and c: {}", sig(fit.correlation, 3));
        let d = &self.schedule_eq49;
        println!(
            "gain schedule at the configured dither (Eq. 49, dither m Omega {}): K_v alpha {} 1/s \
             (prior {}), T_v beta {} s (prior {})",
            sig(d.dither_m_omega, 4),
            sig(d.kv_per_s, 6),
            sig(d.prior_kv_per_s, 6),
            sig(d.tv_s, 6),
            sig(d.prior_tv_s, 6)
        );
        println!();
        for (key, value) in &self.written_keys {
            println!("written: {key} = {}", sig(*value, 6));
        }
        println!(
            "kept at the prior's values: {}",
            self.kept_from_prior.join(", ")
        );
        println!("identifiable: {}", self.not_identifiable);
        println!();
        let r = &self.residuals;
        println!(
            "residuals: rms {} m, max {} m, {} samples, {} degrees of freedom, {} iterations",
            sig(r.rms_m, 3),
            sig(r.max_m, 3),
            r.samples,
            r.degrees_of_freedom,
            r.iterations
        );
        for (test, rms) in &r.per_test {
            println!("  {test}: rms {} m", sig(*rms, 3));
        }
        if !self.frequency_points.is_empty() {
            println!();
            println!("frequency response (Fig. 12): |V1|/y0 and phase of the piston velocity's fundamental");
            let mut t = Table::new(&[
                "m_omega",
                "f Hz",
                "theta_s deg",
                "gain meas 1/s",
                "sigma",
                "gain fit",
                "gain prior",
                "phase meas deg",
                "sigma",
                "phase fit",
                "phase prior",
            ]);
            for p in &self.frequency_points {
                t.row(vec![
                    sig(p.m_omega_fitted, 4),
                    sig(p.frequency_hz, 4),
                    sig(p.ramp_angle_deg, 3),
                    sig(p.measured_gain_per_s, 5),
                    sig(p.measured_gain_sigma_per_s, 2),
                    sig(p.fitted_gain_per_s, 5),
                    sig(p.prior_gain_per_s, 5),
                    sig(p.measured_phase_deg, 4),
                    sig(p.measured_phase_sigma_deg, 2),
                    sig(p.fitted_phase_deg, 4),
                    sig(p.prior_phase_deg, 4),
                ]);
            }
            t.print();
        }
        if !self.steps.is_empty() {
            println!();
            println!("steps (Eq. 15: the 63 % time grows with the opening)");
            let mut t = Table::new(&[
                "opening",
                "v meas m/s",
                "v fit m/s",
                "t63 meas s",
                "t63 fit s",
            ]);
            for s in &self.steps {
                t.row(vec![
                    sig(s.opening, 3),
                    sig(s.measured_steady_velocity_m_s, 5),
                    sig(s.fitted_steady_velocity_m_s, 5),
                    sig(s.measured_t63_s, 4),
                    sig(s.fitted_t63_s, 4),
                ]);
            }
            t.print();
        }
        println!();
        println!("wrote {}", self.out);
    }
}

/// The fitted rig file: the prior with the fitted keys, and a header that
/// says what was fitted.
pub fn rig_file_text(id: &Identification, args: &Args) -> Result<String> {
    let body = toml::to_string(&id.fit.rig).context("serializing the fitted rig file")?;
    let e = &id.equivalent;
    Ok(format!(
        "# Fitted by `servod identify` against {}.\n\
         # Fitted: V = {} +- {} 1/s, c = {} +- {} s/m (Eq. 2), written as {} and {}{};\n\
         # K_v = {} +- {} 1/s, T_v = {} +- {} s (Eq. 33). Every other key is the prior's.\n\n{body}",
        args.simulate.as_ref().map_or_else(
            || format!("the rig on {}", args.iface.as_deref().unwrap_or("?")),
            |p| format!("{} (simulated)", p.display()),
        ),
        sig(id.fit.velocity_scale_per_s.value, 6),
        sig(id.fit.velocity_scale_per_s.sigma, 2),
        sig(id.fit.mass_time_s_per_m.value, 6),
        sig(id.fit.mass_time_s_per_m.sigma, 2),
        FITTED_KEYS[0],
        FITTED_KEYS[1],
        id.fit.friction_n.map_or(String::new(), |f| format!(
            ";\n# with the static load, F_l = {} +- {} N as {}",
            sig(f.value, 6),
            sig(f.sigma, 2),
            FITTED_KEYS[2]
        )),
        sig(e.kv_per_s.value, 6),
        sig(e.kv_per_s.sigma, 2),
        sig(e.tv_s.value, 6),
        sig(e.tv_s.sigma, 2),
    ))
}
