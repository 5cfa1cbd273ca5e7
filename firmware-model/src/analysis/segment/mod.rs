//! Exact responses of the valve to one rectilinear input (Eqs. 4–12, 43–44).
//!
//! The normalized valve equation (Eq. 3, extended to both signs of η) is
//!
//! ```text
//! q = (η/√2) √(1 − sgn(η) m dq/dτ)   ⇔   m dq/dτ = sgn(η) (1 − 2q²/η²),  q·η ≥ 0.
//! ```
//!
//! On a straight input η(τ) = η₀ + ν τ it is homogeneous and is solved in
//! closed form. With a = m|ν|/4 and φ = √(1 + 8/(m|ν|)²) (Eq. 6):
//!
//! * **opening** (|η| grows): with τ₁ = τ + η₀/ν the straight solutions
//!   q = ν τ₁ a (−1 ± φ) (Eq. 4; only "+" has q ≥ 0) and the general one
//!   (Eq. 5), written here as `q = ν τ₁ (w₊ − 2aφ / (1 + U))` with
//!   `U = U_A (τ₁/τ₁A)^φ`, w₊ = a(φ − 1) (the attracting straight line);
//! * **constant** η = η₀ (Eqs. 8–9): `q = (η₀/√2) tanh(√2 (τ + C₂)/(m η₀))`;
//!   an initial velocity above η₀/√2 gives the coth branch, written with the
//!   same addition formula;
//! * **closing** (|η| shrinks to 0): with τ₂ = η₀/ν − τ the straight
//!   solutions q = ν τ₂ a (1 ± φ) (Eq. 10; only "+" is valid) and the general
//!   one (Eq. 11), `q = ν τ₂ (2aφ / (1 + U) − a(φ − 1))`,
//!   `U = U_C (τ₂/τ₂C)^φ`; q → 0 when η reaches 0.
//!
//! **Misprints.** Eq. 6 defines the function as φ, and Eqs. 5, 7, 10–12 and
//! 16 call the same function ψ; both are √(1 + ½(4/mν)²) = √(1 + 8/(mν)²),
//! which is what the exponent of τ₁ in Eq. 5 must be for Eq. 5 to solve Eq. 3.
//! This module calls it φ throughout (`phi`). Instead of the integration
//! constants C₁ and C₃ (Eqs. 7, 12), which over/underflow as τ₁^φ for large
//! φ, the code keeps U at the segment start, U_A = C₁ τ₁A^φ and
//! U_C = C₃ τ₂C^φ; the two forms are algebraically identical.
//!
//! **Displacement.** ξ = ∫ q dτ (Eq. 34) is closed form on every segment: a
//! polynomial for the straight solutions, a log-cosh for the constant input,
//! and an incomplete beta function for the general Eqs. 5 and 11
//! ([`crate::analysis::beta_integral`]).
//!
//! **Static load** (Eqs. 43–44). A load ratio λ (Eq. 45) replaces
//! p_s − F_l/A_a by κ(p_s − F_l/A_a), κ = 1 − sgn(η) λ. Substituting
//! q = √κ q̃ and τ = τ̃/√κ turns Eq. 43 back into Eq. 3 in (q̃, τ̃) with the
//! same m and the same η, which therefore moves at ν̃ = ν/√κ; the
//! displacement ∫ q dτ = ∫ q̃ dτ̃ is unchanged in form. This is the
//! substitution (mΩ)' = mΩ/√(1 − λ), (mΩ)'' = mΩ/√(1 + λ) of Eq. 44, which
//! also rescales the velocity by √κ.
//!
//! **Domain.** Eq. 3 gives q the sign of η: with incompressible oil, a piston
//! moving against the opened orifice would need a chamber pressure above
//! p_s, outside Eq. 1. So an initial q of the opposite sign is rejected, and
//! at η = 0 the closed valve holds the piston, q = 0.

use core::f64::consts::{FRAC_1_SQRT_2, SQRT_2};

use thiserror::Error;

mod general;
mod prepared;

use general::{Closing, EndRatio, Opening};
use prepared::LineShape;
pub use prepared::Prepared;

/// Why a segment cannot be solved.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum SegmentError {
    /// m must be finite and > 0.
    #[error("mass parameter m = {m} must be finite and > 0")]
    InvalidMass {
        /// The rejected m.
        m: f64,
    },
    /// The load ratio must satisfy |λ| < 1 (Eq. 45).
    #[error("load ratio lambda = {load_ratio} must satisfy |lambda| < 1 (Eq. 45)")]
    InvalidLoadRatio {
        /// The rejected λ.
        load_ratio: f64,
    },
    /// An input value is NaN or infinite.
    #[error("segment input `{name}` = {value} is not finite")]
    NotFinite {
        /// Which input.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The duration must be ≥ 0.
    #[error("segment duration {duration} must be >= 0")]
    NegativeDuration {
        /// The rejected duration.
        duration: f64,
    },
    /// The input changes sign inside the segment; split it at the crossing.
    #[error(
        "input crosses eta = 0 inside the segment (eta0 = {eta0}, nu = {nu}, duration = {duration}); \
         split it at the crossing"
    )]
    CrossesZero {
        /// η at the start.
        eta0: f64,
        /// dη/dτ.
        nu: f64,
        /// τ-length.
        duration: f64,
    },
    /// q has the opposite sign of η (see the module doc).
    #[error(
        "initial velocity q = {q0} opposes the valve opening eta = {eta0}: outside Eq. 3, \
         which gives q the sign of eta"
    )]
    VelocityAgainstOpening {
        /// Initial q.
        q0: f64,
        /// η at the start.
        eta0: f64,
    },
}

/// φ(mν) = √(1 + ½ (4/mν)²) (Eq. 6; printed as ψ from Eq. 5 on).
#[inline(always)]
pub fn phi(m_nu: f64) -> f64 {
    if m_nu < 1e-100 {
        // √8/mν · √(1 + (mν)²/8): 8/(mν)² would overflow below mν ≈ 1e-154.
        libm::sqrt(8.0) / m_nu * libm::sqrt(1.0 + m_nu * m_nu / 8.0)
    } else {
        libm::sqrt(1.0 + 8.0 / (m_nu * m_nu))
    }
}

/// The coefficients w of the straight solutions of Eqs. 4 and 10,
/// q = ν τ₁ w while opening and q = ν τ₂ w while closing, with
/// w = (mν/4)(s ± φ), s = −1 (Eq. 4) or +1 (Eq. 10), for mν > 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StraightSolutions {
    /// Eq. 4 "+", (mν/4)(φ − 1) > 0: the one that leaves η = 0 with q ≥ 0
    /// (and attracts every opening solution).
    pub opening: f64,
    /// Eq. 4 "−", −(mν/4)(φ + 1) < 0: q against η, not valid.
    pub opening_invalid: f64,
    /// Eq. 10 "+", (mν/4)(φ + 1): the closing solution with q ≥ 0.
    pub closing: f64,
    /// Eq. 10 "−", −(mν/4)(φ − 1) < 0: not valid.
    pub closing_invalid: f64,
    /// φ(mν) itself ([`phi`]), which the general solutions take as the
    /// exponent of Eqs. 5 and 11.
    pub phi: f64,
}

/// The straight solutions of Eqs. 4 and 10 at mν (> 0), for |ν| as the
/// slope of η, and φ, from one division and one square root:
/// x = 8/(mν)², φ = √(1 + x), and φ − 1 without cancellation as
/// x/(φ + 1) (subtracting 1 from φ loses all digits once x < 1e-16,
/// mν > 3e8, and half of them at mν = 1e4; the opening slope tends to
/// 1/(mν), all of the pressure accelerating the mass).
#[inline(always)]
pub fn straight_solutions(m_nu: f64) -> StraightSolutions {
    let quarter = m_nu / 4.0;
    let (phi, plus, minus) = if m_nu < 1e-100 {
        // x would overflow below mν ≈ 1e-154, and φ for a subnormal mν:
        // (mν/4)φ = √(1 + (mν)²/8)/√2 without it, no cancellation.
        let quarter_phi = FRAC_1_SQRT_2 * libm::sqrt(1.0 + m_nu * m_nu / 8.0);
        (phi(m_nu), quarter_phi + quarter, quarter_phi - quarter)
    } else if m_nu > 1e100 {
        // x would underflow: φ − 1 = 8/((mν)²(φ + 1)), the same
        // algebraically.
        let phi = phi(m_nu);
        (phi, quarter * (phi + 1.0), 2.0 / (m_nu * (phi + 1.0)))
    } else {
        let x = 8.0 / (m_nu * m_nu);
        let phi = libm::sqrt(1.0 + x);
        (phi, quarter * (phi + 1.0), quarter * (x / (phi + 1.0)))
    };
    StraightSolutions {
        opening: minus,
        opening_invalid: -plus,
        closing: plus,
        closing_invalid: -minus,
        phi,
    }
}

/// One straight piece of input: η(τ) = `eta0` + `nu` τ for 0 ≤ τ ≤ `duration`,
/// with η keeping one sign (it may reach 0 at the end).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// η at the start of the segment.
    pub eta0: f64,
    /// dη/dτ, constant on the segment.
    pub nu: f64,
    /// Length of the segment in τ.
    pub duration: f64,
}

impl Line {
    /// η at the end of the segment.
    pub fn eta_end(&self) -> f64 {
        self.eta0 + self.nu * self.duration
    }
}

/// The exact response on one segment, in the η ≥ 0 frame; see [`Segment`].
#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    /// η ≡ 0: q ≡ 0.
    Closed,
    /// Opening along the straight solution of Eq. 4, q = ν τ₁ w₊.
    /// (`tau1` is τ₁ at the segment start, `w` is w₊.)
    OpeningStraight { nu: f64, tau1: f64, w: f64 },
    /// Opening, general solution Eq. 5.
    Opening(Opening),
    /// Constant input, Eqs. 8–9; `s` = √2 q_B/η₀ (< 1 tanh, > 1 coth).
    Constant { eta0: f64, k: f64, s: f64, m: f64 },
    /// Closing along the straight solution of Eq. 10, q = ν τ₂ w.
    ClosingStraight { nu: f64, tau2_start: f64, w: f64 },
    /// Closing, general solution Eq. 11.
    Closing(Closing),
}

/// What [`Segment::prepare_valid`] does with the end's ratio.
#[derive(Debug, Clone, Copy, PartialEq)]
enum End {
    /// Nothing ([`Segment::solve`]: `end` computes it if asked).
    Skip,
    /// r − 1 alone, completed by [`Segment::prepare_batch`]'s later passes.
    Pending,
    /// All of it ([`Segment::prepare`]).
    Complete,
}

/// The exact solution on one straight input segment: q(τ) and ξ(τ) = ∫₀^τ q.
///
/// Built by [`Segment::solve`]; `q` and `displacement` take τ measured from
/// the segment start (0 ≤ τ ≤ duration; values outside are extrapolations of
/// the same closed form and are not meaningful past a zero of η).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    line: Line,
    shape: Shape,
    /// −1 if the solution was mirrored from η < 0, else +1.
    sign: f64,
    /// √κ of the static-load rescaling (1 without load).
    sqrt_kappa: f64,
    /// The end's ratio when [`Segment::prepare`] computed it.
    end: Option<EndRatio>,
}

impl Segment {
    /// Solves Eq. 3 (Eq. 43 with `load_ratio` λ ≠ 0) on `line` from the
    /// initial velocity `q0` with mass parameter `m`.
    #[inline(always)]
    pub fn solve(m: f64, load_ratio: f64, line: Line, q0: f64) -> Result<Segment, SegmentError> {
        Self::validate(m, load_ratio, line, Some(q0))?;
        Ok(Self::prepare_valid(m, load_ratio, line, End::Skip).solve_valid(q0))
    }

    /// The part of [`Segment::solve`] that needs no initial velocity,
    /// including the transcendental work of [`Segment::end`], with the
    /// errors that do not concern the velocity: `prepare(m, λ, line)?
    /// .solve(q0)` is `solve(m, λ, line, q0)`, and its `end()` the same to
    /// the bit.
    #[inline(always)]
    pub fn prepare(m: f64, load_ratio: f64, line: Line) -> Result<Prepared, SegmentError> {
        Self::validate(m, load_ratio, line, None)?;
        Ok(Self::prepare_valid(m, load_ratio, line, End::Complete))
    }

    /// [`Segment::prepare`] on each of `lines`, into the same place of
    /// `out` (`None` where `prepare` fails; `out` as long as `lines` or
    /// longer): the same results to the bit, in three passes over the
    /// batch (each line's constants, then every `log1p`, then every
    /// `exp2`), so that the processor overlaps the segments' chains of
    /// divisions and transcendentals, which need nothing of one another,
    /// instead of waiting on one after the other.
    #[inline(always)]
    pub fn prepare_batch(m: f64, load_ratio: f64, lines: &[Line], out: &mut [Option<Prepared>]) {
        for (slot, &line) in out.iter_mut().zip(lines) {
            *slot = Self::validate(m, load_ratio, line, None)
                .ok()
                .map(|()| Self::prepare_valid(m, load_ratio, line, End::Pending));
        }
        let n = lines.len();
        for p in out.iter_mut().take(n).flatten() {
            if let Some(end) = p.end.as_mut() {
                end.take_log();
            }
        }
        for p in out.iter_mut().take(n).flatten() {
            let phi = p.shape.phi();
            if let Some(end) = p.end.as_mut() {
                end.take_power(phi);
            }
        }
    }

    /// The checks of [`Segment::solve`] in their order, those of `q0` only
    /// when it is given.
    #[inline(always)]
    fn validate(m: f64, load_ratio: f64, line: Line, q0: Option<f64>) -> Result<(), SegmentError> {
        let finite = line.eta0.is_finite()
            && line.nu.is_finite()
            && line.duration.is_finite()
            && q0.map_or(true, f64::is_finite);
        if !finite {
            for (name, value) in [
                ("eta0", line.eta0),
                ("nu", line.nu),
                ("duration", line.duration),
                ("q0", q0.unwrap_or(0.0)),
            ] {
                if !value.is_finite() {
                    return Err(SegmentError::NotFinite { name, value });
                }
            }
        }
        if !(m.is_finite() && m > 0.0) {
            return Err(SegmentError::InvalidMass { m });
        }
        if !(load_ratio.is_finite() && libm::fabs(load_ratio) < 1.0) {
            return Err(SegmentError::InvalidLoadRatio { load_ratio });
        }
        if line.duration < 0.0 {
            return Err(SegmentError::NegativeDuration {
                duration: line.duration,
            });
        }
        // A segment that ends on η = 0 up to rounding reaches the zero; one
        // that goes further crosses it.
        let eta_end = line.eta_end();
        let rounding = 1e-12 * libm::fabs(line.eta0);
        if line.eta0 * eta_end < 0.0 && libm::fabs(eta_end) > rounding {
            return Err(SegmentError::CrossesZero {
                eta0: line.eta0,
                nu: line.nu,
                duration: line.duration,
            });
        }
        q0.map_or(Ok(()), |q0| Self::validate_velocity(line, q0))
    }

    /// The checks of `q0` on `line`: finite, and not against the opening
    /// (see the module doc). [`Segment::validate`] tests finiteness first
    /// with the line's values, so that a NaN is named before the mass.
    #[inline(always)]
    fn validate_velocity(line: Line, q0: f64) -> Result<(), SegmentError> {
        if !q0.is_finite() {
            return Err(SegmentError::NotFinite {
                name: "q0",
                value: q0,
            });
        }
        if q0 * line.eta0 < 0.0 {
            return Err(SegmentError::VelocityAgainstOpening {
                q0,
                eta0: line.eta0,
            });
        }
        Ok(())
    }

    /// [`Segment::prepare`] for valid inputs, the end's ratio as `end` says.
    #[inline(always)]
    fn prepare_valid(m: f64, load_ratio: f64, line: Line, end: End) -> Prepared {
        // Mirror η < 0 onto η > 0 (Eq. 3 is odd in (η, q)).
        let negative = line.eta0 < 0.0 || (line.eta0 == 0.0 && line.nu < 0.0);
        let sign = if negative { -1.0 } else { 1.0 };
        // Static load: κ = 1 − sgn(η) λ, then solve in (q̃, τ̃).
        // (Without load √κ = 1 and the divisions by it are exact: skipped.)
        let unloaded = load_ratio == 0.0;
        let sqrt_kappa = if unloaded {
            1.0
        } else {
            libm::sqrt(1.0 - sign * load_ratio)
        };
        let eta0 = sign * line.eta0;
        let nu = if unloaded {
            sign * line.nu
        } else {
            sign * line.nu / sqrt_kappa
        };
        let shape = LineShape::new(m, eta0, nu);
        let tau = line.duration * sqrt_kappa;
        let end = match end {
            End::Skip => None,
            End::Pending => shape.end_ratio(tau, false),
            End::Complete => shape.end_ratio(tau, true),
        };
        Prepared {
            line,
            sign,
            sqrt_kappa,
            eta0,
            shape,
            end,
        }
    }

    /// The input line this segment was solved on.
    pub fn line(&self) -> Line {
        self.line
    }

    /// η at τ (from the segment start).
    pub fn eta(&self, tau: f64) -> f64 {
        self.line.eta0 + self.line.nu * tau
    }

    /// Normalized piston velocity q at τ (from the segment start).
    pub fn q(&self, tau: f64) -> f64 {
        self.sign * self.sqrt_kappa * self.q_frame(tau * self.sqrt_kappa)
    }

    /// Normalized piston displacement ξ(τ) = ∫₀^τ q dτ (Eq. 34).
    pub fn displacement(&self, tau: f64) -> f64 {
        self.sign * self.displacement_frame(tau * self.sqrt_kappa)
    }

    /// q at the segment end.
    pub fn q_end(&self) -> f64 {
        self.q(self.line.duration)
    }

    /// ξ at the segment end.
    pub fn displacement_end(&self) -> f64 {
        self.displacement(self.line.duration)
    }

    /// q and ξ at the segment end with φ's power computed once for both
    /// (`exp2` of φ log₂e times a `log1p`, as [`Segment::q`] takes it: not
    /// `pow` of the rounded ratio τ₁/τ₁₀, whose rounding φ amplifies; from
    /// [`Segment::prepare`] when the segment was prepared), q from U's
    /// fraction (one division after the velocity is known). ξ is the same integral as
    /// [`Segment::displacement_end`]'s incomplete beta function summed as a
    /// geometric series in U or 1/U from U at both ends, a few terms, where
    /// U stays a decade or more from 1 on the segment and changes by a
    /// factor e or more; `None` elsewhere: where U passes near 1 (the
    /// velocity relaxing onto the straight solution within the segment)
    /// and where U barely changes (a smooth velocity, which a quadrature
    /// rule takes more cheaply). The straight solutions' polynomial
    /// displacement of Eq. 11 is taken with τ₂₀ − τ₂ as τ, not as a
    /// difference, which loses the digits of τ where τ ≪ τ₂₀
    /// (`displacement_end` 1e-10 at τ/τ₂₀ = 4e-7).
    #[inline(always)]
    pub fn end(&self) -> (f64, Option<f64>) {
        let tau = self.line.duration * self.sqrt_kappa;
        let (q, xi) = match self.shape {
            Shape::Opening(o) => o.end(
                tau,
                self.end
                    .unwrap_or_else(|| EndRatio::opening(tau, o.tau1_start, o.phi)),
            ),
            Shape::Closing(c) => c.end(
                tau,
                self.end
                    .unwrap_or_else(|| EndRatio::closing(tau, c.tau2_start, c.phi)),
            ),
            _ => (self.q_frame(tau), Some(self.displacement_frame(tau))),
        };
        (self.sign * self.sqrt_kappa * q, xi.map(|xi| self.sign * xi))
    }

    /// q̃(τ̃) in the η ≥ 0, load-free frame.
    fn q_frame(&self, tau: f64) -> f64 {
        match self.shape {
            Shape::Closed => 0.0,
            Shape::OpeningStraight { nu, tau1, w } => nu * (tau1 + tau) * w,
            Shape::Opening(o) => o.q(tau),
            Shape::Constant { eta0, k, s, .. } => {
                let t = libm::tanh(k * tau);
                eta0 / SQRT_2 * (t + s) / (1.0 + s * t)
            }
            Shape::ClosingStraight { nu, tau2_start, w } => nu * (tau2_start - tau) * w,
            Shape::Closing(c) => c.q(tau),
        }
    }

    /// ∫₀^τ̃ q̃ dτ̃ in the η ≥ 0, load-free frame.
    fn displacement_frame(&self, tau: f64) -> f64 {
        match self.shape {
            Shape::Closed => 0.0,
            Shape::OpeningStraight { nu, tau1, w } => nu * w * tau * (tau1 + 0.5 * tau),
            Shape::Opening(o) => o.displacement(tau),
            Shape::Constant { eta0, k, s, m } => {
                // ∫ q dτ = (m η₀²/2) ln(cosh kτ + s sinh kτ), for both branches.
                let x = k * tau;
                let log_term = if x < 1.0 {
                    let half_sinh = libm::sinh(0.5 * x);
                    libm::log1p(2.0 * half_sinh * half_sinh + s * libm::sinh(x))
                } else {
                    x + libm::log(0.5 * (1.0 + s) + 0.5 * (1.0 - s) * libm::exp(-2.0 * x))
                };
                0.5 * m * eta0 * eta0 * log_term
            }
            Shape::ClosingStraight { nu, tau2_start, w } => nu * w * tau * (tau2_start - 0.5 * tau),
            Shape::Closing(c) => c.displacement(tau),
        }
    }
}
