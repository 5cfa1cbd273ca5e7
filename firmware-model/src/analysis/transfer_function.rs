//! The equivalent first-order transfer functions G_v(s) = K_v/(1 + T_v s)
//! from spool displacement to piston velocity, in one place: step (Eq. 15),
//! ramp (Eq. 18), sinusoid (Eq. 33) and dither (Eq. 49).
//!
//! All take a valid [`Rig`] and the reference spool displacement y₀ of the
//! input (the step height, the sinusoid's amplitude, or the dither's
//! amplitude).
//!
//! **Dither at run time.** Eq. 49 needs α(mΩ) (Fig. 8) and β(mΩ) (Fig. 10)
//! at the dither's mΩ. Computing them exactly ([`exact_dither_coefficients`])
//! takes a few dozen closed-form half-wave solutions; the gain scheduler
//! instead calls [`dither_coefficients`], which interpolates a precomputed
//! `static` table: ln α and ln β at 129 points, 32 per decade, log-spaced
//! over 0.01 ≤ mΩ ≤ 100, cubic (four-point Lagrange) in ln mΩ. A test
//! regenerates the table from the exact functions (and prints it for pasting
//! if it no longer matches) and measures the worst relative interpolation
//! error over the range on 7 points per table interval: **3.2e-7 for α and
//! 7.4e-7 for β** (both < 1e-6). A lookup is one `ln`, two `exp` and a dozen
//! multiplications, with no allocation.

use core::f64::consts::SQRT_2;

use thiserror::Error;

use crate::analysis::dither::{check_dither, Dither, DitherError};
use crate::analysis::normalize::Normalization;
use crate::analysis::static_load;
use crate::analysis::step_ramp::{ramp_q_over_nu_tau, step_t63_over_m};
use crate::analysis::trapezoid::{height_ratio, Trapezoid};
use crate::rig::Rig;

/// A first-order lag from spool displacement (m) to piston velocity (m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirstOrder {
    /// K_v: velocity per spool displacement, 1/s.
    pub gain_per_s: f64,
    /// T_v: time constant, s.
    pub time_constant_s: f64,
}

impl FirstOrder {
    /// |G_v(jω)| at `omega_rad_s`.
    pub fn magnitude(&self, omega_rad_s: f64) -> f64 {
        let x = omega_rad_s * self.time_constant_s;
        self.gain_per_s / libm::sqrt(1.0 + x * x)
    }

    /// arg G_v(jω), rad.
    pub fn phase_rad(&self, omega_rad_s: f64) -> f64 {
        -libm::atan(omega_rad_s * self.time_constant_s)
    }

    /// The corner 1/T_v, rad/s (ω_m of Eqs. 51 and 53 for Eq. 33).
    pub fn corner_rad_s(&self) -> f64 {
        1.0 / self.time_constant_s
    }

    /// The steady piston velocity K_v y for a held spool displacement
    /// `spool_m` (v_m = K_v y_a of Eq. 50), m/s.
    pub fn steady_velocity_m_s(&self, spool_m: f64) -> f64 {
        self.gain_per_s * spool_m
    }
}

/// K_v of Eqs. 15 and 33: K_q √(p_s − F_l/A_a) / (√2 A_a), 1/s.
pub fn no_dither_gain_per_s(rig: &Rig) -> f64 {
    rig.tau_per_second() / SQRT_2
}

/// Eq. 15: the step of height `y0_m`, T_v from the computed 63.2 % time
/// (0.526 75 m, printed 0.527).
pub fn step(rig: &Rig, y0_m: f64) -> FirstOrder {
    let n = Normalization::new(rig, y0_m);
    FirstOrder {
        gain_per_s: no_dither_gain_per_s(rig),
        time_constant_s: n.time_from_tau(step_t63_over_m() * n.m()),
    }
}

/// Eq. 33: the sinusoid of amplitude `y0_m`, T_v = m/(3Ω) so that the
/// gain is −3 dB at mΩ = 3 (the paper's choice; the computed curve's
/// −3 dB point is [`crate::analysis::frequency_response::FrequencyResponse::minus_3db_m_omega`]).
pub fn sinusoid(rig: &Rig, y0_m: f64) -> FirstOrder {
    sinusoid_with_corner(rig, y0_m, 3.0)
}

/// Eq. 33 with the −3 dB point placed at `corner_m_omega` instead of 3.
pub fn sinusoid_with_corner(rig: &Rig, y0_m: f64, corner_m_omega: f64) -> FirstOrder {
    let n = Normalization::new(rig, y0_m);
    // T_v ω = mΩ / corner ⇒ T_v = m / (corner · τ-per-second).
    FirstOrder {
        gain_per_s: no_dither_gain_per_s(rig),
        time_constant_s: n.time_from_tau(n.m() / corner_m_omega),
    }
}

/// Eq. 18: the pure gain K_v = v/y on a spool ramp at `spool_speed_m_s`
/// (w of Eq. 17), 1/s. It depends on w but not on any reference y₀.
///
/// **Misprint.** As printed, Eq. 18 is
/// (K_q M_l w / 4A_a³){√(1 + ((p_s − F_l/A_a)/2)(4A_a²/(wM_l))²) − 1},
/// which has neither the unit 1/s nor a dimensionless root. Eq. 16 with
/// mν = K_q M_l w/(A_a² √(p_s − F_l/A_a)) (Eqs. 2, 17) gives
/// (K_q² M_l w / 4A_a³){√(1 + ((p_s − F_l/A_a)/2)(4A_a²/(K_q w M_l))²) − 1}:
/// one factor K_q is missing in front and one under the square. This
/// function implements the corrected form.
pub fn ramp_gain_per_s(rig: &Rig, spool_speed_m_s: f64) -> f64 {
    // q/(ντ) is dimensionless velocity per η; v/y = (q/(ντ)) · τ-per-second.
    // mν = K_q M_l w / A_a³ · ... is independent of y₀ (Eqs. 2, 17).
    let n = Normalization::new(rig, 1.0);
    let m_nu = n.m() * n.nu_from_spool_speed(spool_speed_m_s);
    ramp_q_over_nu_tau(m_nu) * rig.tau_per_second()
}

/// α and β of Eqs. 46 and 49 at one mΩ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DitherCoefficients {
    /// α, the DC gain with dither (Fig. 8): q_T per y_d/y₀.
    pub alpha: f64,
    /// β, the load slope (Fig. 10): −∂q_T/∂λ.
    pub beta: f64,
}

/// Why a dither transfer function cannot be given.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum TransferFunctionError {
    /// mΩ lies outside the precomputed table (use
    /// [`exact_dither_coefficients`] there).
    #[error(
        "m_omega = {m_omega} lies outside the precomputed dither table \
         [{DITHER_TABLE_MIN_M_OMEGA}, {DITHER_TABLE_MAX_M_OMEGA}]"
    )]
    OutsideDitherTable {
        /// The rejected mΩ.
        m_omega: f64,
    },
    /// α or β could not be computed, or the dither's amplitude or
    /// frequency is not a finite number > 0.
    #[error(transparent)]
    Dither(#[from] DitherError),
}

/// α and β computed exactly at mΩ ([`Dither::alpha`], [`static_load::beta`]).
pub fn exact_dither_coefficients(
    dither: &Dither,
    m_omega: f64,
) -> Result<DitherCoefficients, DitherError> {
    Ok(DitherCoefficients {
        alpha: dither.alpha(m_omega)?,
        beta: static_load::beta(dither, m_omega)?,
    })
}

/// α and β of Eq. 49 at mΩ for a dither whose spool motion is the
/// trapezoid with sides of `ramp_angle_rad` (θ_s) and the height ratio of
/// Eq. 22 for those sides ([`crate::analysis::trapezoid::height_ratio`]):
/// from the table ([`dither_coefficients`]) for the optimal trapezoid
/// (θ_s within 1e-6 rad of it) inside the table's range, else exactly
/// ([`exact_dither_coefficients`], a few ms).
pub fn dither_coefficients_for_ramp(
    m_omega: f64,
    ramp_angle_rad: f64,
) -> Result<DitherCoefficients, DitherError> {
    let optimal = Trapezoid::optimal();
    if libm::fabs(ramp_angle_rad - optimal.ramp_angle_rad) < 1e-6 {
        if let Ok(c) = dither_coefficients(m_omega) {
            return Ok(c);
        }
    }
    let dither = Dither::with_trapezoid(Trapezoid {
        ramp_angle_rad,
        height_ratio: height_ratio(ramp_angle_rad),
    });
    exact_dither_coefficients(&dither, m_omega)
}

/// The gain scheduler's α/β provider ([`crate::control::schedule::AlphaBeta`],
/// used by servod, the benchmarks and the tests):
/// [`dither_coefficients_for_ramp`] as (α, β), or (NaN, NaN) when they
/// cannot be computed, which the schedule reports as no schedule.
pub fn alpha_beta(m_omega: f64, ramp_angle_rad: f64) -> (f64, f64) {
    match dither_coefficients_for_ramp(m_omega, ramp_angle_rad) {
        Ok(c) => (c.alpha, c.beta),
        Err(_) => (f64::NAN, f64::NAN),
    }
}

/// Smallest mΩ of the dither table.
pub const DITHER_TABLE_MIN_M_OMEGA: f64 = 0.01;
/// Largest mΩ of the dither table.
pub const DITHER_TABLE_MAX_M_OMEGA: f64 = 100.0;
/// Table points per decade of mΩ.
pub const DITHER_TABLE_POINTS_PER_DECADE: usize = 32;
/// Number of table points: 4 decades × 32 + 1.
pub const DITHER_TABLE_LEN: usize = 4 * DITHER_TABLE_POINTS_PER_DECADE + 1;

/// mΩ of table point `k`: 0.01 · 10^(k/32).
pub fn dither_table_m_omega(k: usize) -> f64 {
    DITHER_TABLE_MIN_M_OMEGA * libm::pow(10.0, k as f64 / DITHER_TABLE_POINTS_PER_DECADE as f64)
}

/// α and β from the precomputed table (see the module doc: worst relative
/// error 3.2e-7 for α, 7.4e-7 for β over 0.01 ≤ mΩ ≤ 100).
pub fn dither_coefficients(m_omega: f64) -> Result<DitherCoefficients, TransferFunctionError> {
    // The tiny margin lets the range ends, whose logarithms round, through.
    let margin = 1e-12;
    if !(m_omega.is_finite()
        && m_omega >= DITHER_TABLE_MIN_M_OMEGA * (1.0 - margin)
        && m_omega <= DITHER_TABLE_MAX_M_OMEGA * (1.0 + margin))
    {
        return Err(TransferFunctionError::OutsideDitherTable { m_omega });
    }
    let per_decade = DITHER_TABLE_POINTS_PER_DECADE as f64;
    let u = libm::log10(m_omega / DITHER_TABLE_MIN_M_OMEGA) * per_decade;
    // Four-point stencil k−1 … k+2 around the interval [k, k+1], shifted
    // inwards at the ends; `u` is in [0, LEN − 1] by the check above.
    let k = (libm::floor(u) as usize).clamp(1, DITHER_TABLE_LEN - 3);
    let t = u - k as f64;
    let weights = [
        -t * (t - 1.0) * (t - 2.0) / 6.0,
        (t + 1.0) * (t - 1.0) * (t - 2.0) / 2.0,
        -(t + 1.0) * t * (t - 2.0) / 2.0,
        (t + 1.0) * t * (t - 1.0) / 6.0,
    ];
    let (mut ln_alpha, mut ln_beta) = (0.0, 0.0);
    for (w, row) in weights.iter().zip(&DITHER_TABLE[k - 1..k + 3]) {
        ln_alpha += w * row[0];
        ln_beta += w * row[1];
    }
    Ok(DitherCoefficients {
        alpha: libm::exp(ln_alpha),
        beta: libm::exp(ln_beta),
    })
}

/// Eq. 49: the dither of amplitude `y0_m` with coefficients α, β at its mΩ:
/// K_v = α K_q √Δ / A_a, T_v = β K_q y₀ M_l / (A_a² √Δ) = β m/(K_q √Δ/A_a).
/// The input of this G_v is the offset y_d (the average spool position).
pub fn dither(rig: &Rig, y0_m: f64, coefficients: DitherCoefficients) -> FirstOrder {
    let n = Normalization::new(rig, y0_m);
    FirstOrder {
        gain_per_s: coefficients.alpha * rig.tau_per_second(),
        time_constant_s: n.time_from_tau(coefficients.beta * n.m()),
    }
}

/// The dither transfer function as the gain scheduler needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScheduledDither {
    /// mΩ of the dither (Eq. 26 with y₀ = the dither amplitude).
    pub m_omega: f64,
    /// α and β from the table.
    pub coefficients: DitherCoefficients,
    /// K_v and T_v of Eq. 49.
    pub first_order: FirstOrder,
}

/// Eq. 49 for a dither of amplitude `y0_m` and angular frequency
/// `frequency_rad_s`: mΩ from [`Normalization`], α and β from the table.
pub fn dither_scheduled(
    rig: &Rig,
    y0_m: f64,
    frequency_rad_s: f64,
) -> Result<ScheduledDither, TransferFunctionError> {
    check_dither(y0_m, frequency_rad_s)?;
    let m_omega = Normalization::new(rig, y0_m).m_omega_from_rad_s(frequency_rad_s);
    let coefficients = dither_coefficients(m_omega)?;
    Ok(ScheduledDither {
        m_omega,
        coefficients,
        first_order: dither(rig, y0_m, coefficients),
    })
}

/// [ln α, ln β] at mΩ = 0.01 · 10^(k/32), k = 0 … 128, generated by the test
/// `dither_table_matches_the_exact_coefficients` from
/// [`exact_dither_coefficients`] (it prints a replacement if they differ).
#[rustfmt::skip]
static DITHER_TABLE: [[f64; 2]; DITHER_TABLE_LEN] = [
    [-0.346583778307992, -1.5001689275468801],
    [-0.34658535249619965, -1.5001677326542868],
    [-0.34658716968419345, -1.5001663538158245],
    [-0.34658926732715795, -1.5001647627980308],
    [-0.34659168864007706, -1.5001629270581103],
    [-0.3465944834801143, -1.5001608090823806],
    [-0.34659770936394685, -1.5001583656431832],
    [-0.3466014326405917, -1.500155546929442],
    [-0.3466057298396442, -1.5001522955518827],
    [-0.3466106892275995, -1.5001485454085426],
    [-0.3466164125992137, -1.500144220366979],
    [-0.34662301733735146, -1.500139232770506],
    [-0.3466306387896358, -1.500133481701587],
    [-0.34663943299784605, -1.500126851020443],
    [-0.34664957984279043, -1.5001192070806475],
    [-0.3466612866600537, -1.5001103961480733],
    [-0.34667479239888976, -1.5001002414228743],
    [-0.3466903724020884, -1.5000885396433494],
    [-0.3467083439038464, -1.5000750571992303],
    [-0.3467290723413372, -1.5000595256969087],
    [-0.3467529786104598, -1.500041636889038],
    [-0.3467805473900225, -1.5000210369081417],
    [-0.34681233670143397, -1.4999973196795324],
    [-0.34684898887425225, -1.4999700194370718],
    [-0.3468912431230276, -1.4999386022137802],
    [-0.3469399499609742, -1.4999024561723482],
    [-0.3469960877186215, -1.4998608806481026],
    [-0.3470607814594044, -1.4998130737373372],
    [-0.34713532463001123, -1.4997581182620086],
    [-0.3472212038304675, -1.4996949659226846],
    [-0.3473201271342441, -1.4996224194455576],
    [-0.34743405644992176, -1.4995391124975967],
    [-0.34756524448173265, -1.499443487126285],
    [-0.3477162769092882, -1.499333768516487],
    [-0.34789012050327406, -1.4992079367578788],
    [-0.3480901779695312, -1.499063695395428],
    [-0.34832035042680315, -1.498898436478396],
    [-0.34858510852880514, -1.4987092018457426],
    [-0.3488895733826266, -1.4984926403860261],
    [-0.3492396085410644, -1.4982449610618247],
    [-0.3496419245117441, -1.4979618814946263],
    [-0.3501041973935212, -1.4976385720406804],
    [-0.3506352033802406, -1.497269595385407],
    [-0.35124497103373853, -1.4968488420263382],
    [-0.3519449532363227, -1.496369462396403],
    [-0.3527482206663545, -1.4958237972082236],
    [-0.3536696783234442, -1.4952033087491976],
    [-0.3547263060202385, -1.4944985175664602],
    [-0.3559374227916854, -1.4936989513866197],
    [-0.35732497379807576, -1.492793116015805],
    [-0.35891383656492537, -1.4917685015654811],
    [-0.3607321414021186, -1.4906116411323944],
    [-0.36281159870317387, -1.4893082427459627],
    [-0.3651878237953875, -1.4878434186541247],
    [-0.3679006482292399, -1.4862020380667018],
    [-0.3709944050491398, -1.48436923001346],
    [-0.37451817478792465, -1.4823310614971723],
    [-0.3785259786452744, -1.480075412272661],
    [-0.3830769055625491, -1.4775930611673627],
    [-0.388235160452558, -1.4748789898744432],
    [-0.394070021710559, -1.4719338984583588],
    [-0.4006556970243846, -1.468765912819383],
    [-0.408071067436546, -1.465392448196717],
    [-0.4163993105740321, -1.4618421749448869],
    [-0.42572739492149997, -1.458157014080105],
    [-0.43614543829203334, -1.4543940711998533],
    [-0.44774592528952833, -1.4506273997449861],
    [-0.4606227810505357, -1.4469494695561649],
    [-0.47487030208815006, -1.443472206395938],
    [-0.4905819500147855, -1.4403274645436344],
    [-0.5078490204985231, -1.4376668003036732],
    [-0.5267592080636241, -1.4356604315041537],
    [-0.5473950970362658, -1.4344952987999877],
    [-0.5698326195338308, -1.4343721897466428],
    [-0.5941395319088116, -1.4355019456717104],
    [-0.6203739701508966, -1.4381008413039547],
    [-0.6485831508572197, -1.4423853028485323],
    [-0.6788022858494075, -1.4485662031988968],
    [-0.7110537740257667, -1.4568430337041165],
    [-0.7453467229358698, -1.467398289780786],
    [-0.78167683512435, -1.4803924140851008],
    [-0.8200266718998397, -1.4959596112781903],
    [-0.8603662822469704, -1.5142047834621724],
    [-0.9026541601204561, -1.5352017424938085],
    [-0.9468384723998333, -1.5589927467040134],
    [-0.9928584849691213, -1.585589300506889],
    [-1.0406461071023134, -1.6149740603318175],
    [-1.0901274749737861, -1.6471036210589036],
    [-1.1412245025930579, -1.6819119192119896],
    [-1.1938563410484375, -1.719313983237671],
    [-1.2479407023301958, -1.7592097820023072],
    [-1.3033950199934825, -1.8014879628266074],
    [-1.3601374337880698, -1.8460293206298148],
    [-1.4180875977221732, -1.892709892282445],
    [-1.4771673205170268, -1.9414036187084818],
    [-1.5373010536837042, -1.9919845575659028],
    [-1.5984162460441886, -2.0443286601156836],
    [-1.6604435847898582, -2.0983151466838748],
    [-1.7233171427994467, -2.153827527402107],
    [-1.7869744504689689, -2.2107543202139364],
    [-1.851356508160946, -2.268989518290323],
    [-1.9164077530596024, -2.3284328557290626],
    [-1.9820759917967983, -2.388989915241587],
    [-2.048312308084143, -2.450572115375513],
    [-2.115070952625005, -2.5130966085161695],
    [-2.1823092209548185, -2.5764861150653284],
    [-2.249987323539575, -2.640668713845513],
    [-2.318068251391035, -2.705577604293258],
    [-2.386517639635199, -2.7711508522030615],
    [-2.455303630838162, -2.837331127778659],
    [-2.524396739438392, -2.90406544230526],
    [-2.5937697182653556, -2.971304887963242],
    [-2.6633974279053745, -3.039004383826388],
    [-2.7332567094318243, -3.1071224301312172],
    [-2.803326260974987, -3.1756208720542802],
    [-2.8735865184101033, -3.2444646738142],
    [-2.9440195404358747, -3.3136217033769695],
    [-3.014608898234476, -3.3830625279789555],
    [-3.0853395698388137, -3.452760220312256],
    [-3.1561978393270986, -3.5226901752715194],
    [-3.2271712008869153, -3.592829936957475],
    [-3.298248267794347, -3.6631590357444272],
    [-3.369418686286528, -3.73365883496114],
    [-3.440673054299504, -3.80431238697736],
    [-3.5120028450187246, -3.875104298317918],
    [-3.583400335121305, -3.9460206034328404],
    [-3.6548585376502407, -4.017048646793337],
    [-3.726371139320217, -4.088176973006198],
    [-3.7979324421852847, -4.159395224513494],
];

#[cfg(test)]
mod tests {
    use super::*;

    /// The table as Rust source, from the exact coefficients.
    fn generate_table() -> ([[f64; 2]; DITHER_TABLE_LEN], std::string::String) {
        use std::fmt::Write;
        let d = Dither::new();
        let mut table = [[0.0; 2]; DITHER_TABLE_LEN];
        let mut text = std::string::String::new();
        for (k, row) in table.iter_mut().enumerate() {
            let c = exact_dither_coefficients(&d, dither_table_m_omega(k)).unwrap();
            *row = [libm::log(c.alpha), libm::log(c.beta)];
            writeln!(text, "    [{:?}, {:?}],", row[0], row[1]).unwrap();
        }
        (table, text)
    }

    #[test]
    fn dither_table_matches_the_exact_coefficients() {
        let (table, text) = generate_table();
        let matches = table
            .iter()
            .zip(DITHER_TABLE.iter())
            .all(|(a, b)| (a[0] - b[0]).abs() < 1e-13 && (a[1] - b[1]).abs() < 1e-13);
        assert!(
            matches,
            "DITHER_TABLE is stale; replace its rows with:\n{text}"
        );
    }

    #[test]
    fn dither_table_interpolation_error_is_below_the_documented_figure() {
        let d = Dither::new();
        let (mut worst_alpha, mut worst_beta) = (0.0f64, 0.0f64);
        let per_interval = 7;
        let steps = (DITHER_TABLE_LEN - 1) * per_interval;
        for j in 0..=steps {
            let m_omega = DITHER_TABLE_MIN_M_OMEGA
                * libm::pow(
                    10.0,
                    (j as f64 + 0.5 * (j < steps) as u8 as f64)
                        / (per_interval * DITHER_TABLE_POINTS_PER_DECADE) as f64,
                );
            let table = dither_coefficients(m_omega).unwrap();
            let exact = exact_dither_coefficients(&d, m_omega).unwrap();
            worst_alpha = worst_alpha.max((table.alpha / exact.alpha - 1.0).abs());
            worst_beta = worst_beta.max((table.beta / exact.beta - 1.0).abs());
        }
        std::println!("worst relative error: alpha {worst_alpha:.2e}, beta {worst_beta:.2e}");
        assert!(worst_alpha < 3.3e-7, "alpha {worst_alpha:e}");
        assert!(worst_beta < 7.5e-7, "beta {worst_beta:e}");
        // The ends of the range are table points.
        for m_omega in [DITHER_TABLE_MIN_M_OMEGA, DITHER_TABLE_MAX_M_OMEGA] {
            let t = dither_coefficients(m_omega).unwrap();
            let e = exact_dither_coefficients(&d, m_omega).unwrap();
            assert!((t.alpha / e.alpha - 1.0).abs() < 1e-12);
        }
        for bad in [0.009, 101.0, f64::NAN, -1.0] {
            assert!(matches!(
                dither_coefficients(bad),
                Err(TransferFunctionError::OutsideDitherTable { .. })
            ));
        }
    }

    #[test]
    fn eq_49_written_out() {
        let rig = Rig::FIG11;
        let y0 = 0.05e-3;
        let c = DitherCoefficients {
            alpha: 0.3,
            beta: 0.2,
        };
        let (kq, a, m) = (
            rig.orifice_coefficient(),
            rig.piston_area_m2,
            rig.load_mass_kg,
        );
        let sd = libm::sqrt(rig.effective_pressure_pa());
        let g = dither(&rig, y0, c);
        assert!((g.gain_per_s / (c.alpha * kq * sd / a) - 1.0).abs() < 1e-12);
        assert!((g.time_constant_s / (c.beta * kq * y0 * m / (a * a * sd)) - 1.0).abs() < 1e-12);
        let omega = Normalization::new(&rig, y0).rad_s_from_m_omega(5.0);
        let s = dither_scheduled(&rig, y0, omega).unwrap();
        assert!((s.m_omega - 5.0).abs() < 1e-12);
        assert!(matches!(
            dither_scheduled(&rig, 0.0, omega),
            Err(TransferFunctionError::Dither(
                DitherError::InvalidAmplitude { .. }
            ))
        ));
    }

    #[test]
    fn eq_18_written_out() {
        let rig = Rig::FIG11;
        let w = 0.3; // m/s spool speed
        let (kq, a, m) = (
            rig.orifice_coefficient(),
            rig.piston_area_m2,
            rig.load_mass_kg,
        );
        let d = rig.effective_pressure_pa();
        // Eq. 18 with the K_q that the print drops under the root.
        let ratio = 4.0 * a * a / (kq * w * m);
        let eq18 =
            kq * kq * m * w / (4.0 * a * a * a) * (libm::sqrt(1.0 + d / 2.0 * ratio * ratio) - 1.0);
        assert!((ramp_gain_per_s(&rig, w) / eq18 - 1.0).abs() < 1e-12);
    }

    #[test]
    fn eq_15_and_eq_33_written_out() {
        let rig = Rig::FIG11;
        let y0 = 0.5e-3;
        let (kq, a, m) = (
            rig.orifice_coefficient(),
            rig.piston_area_m2,
            rig.load_mass_kg,
        );
        let sd = libm::sqrt(rig.effective_pressure_pa());
        let kv = kq * sd / (SQRT_2 * a);
        let s = step(&rig, y0);
        assert!((s.gain_per_s / kv - 1.0).abs() < 1e-12);
        let t15 = step_t63_over_m() * kq * y0 * m / (a * a * sd);
        assert!((s.time_constant_s / t15 - 1.0).abs() < 1e-12);
        let t33 = kq * y0 * m / (3.0 * a * a * sd);
        assert!((sinusoid(&rig, y0).time_constant_s / t33 - 1.0).abs() < 1e-12);
    }
}
