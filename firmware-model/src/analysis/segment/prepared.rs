//! A segment's solution before its initial velocity is known
//! ([`Prepared`]): what [`Segment::prepare`] computes from the input line
//! alone, and how [`Prepared::solve`] completes it.

use core::f64::consts::SQRT_2;

use super::general::{Closing, EndRatio, Opening};
use super::{straight_solutions, Line, Segment, SegmentError, Shape, StraightSolutions};

/// The closed form's parts that do not depend on the initial velocity, in
/// the η ≥ 0, load-free frame (see [`Prepared`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum LineShape {
    /// η ≡ 0.
    Closed,
    /// Constant input, Eqs. 8–9, k = √2/(m η₀).
    Constant { eta0: f64, k: f64, m: f64 },
    /// Opening from η₀ = 0: the closed valve holds the piston at the start,
    /// and only Eq. 4's straight solution leaves the origin with q ≥ 0.
    OpeningFromClosed { nu: f64, tau1: f64, w: f64 },
    /// Opening (Eqs. 4–5), ν = `nu` > 0.
    Opening {
        nu: f64,
        tau1_start: f64,
        straight: Slopes,
        two_a_phi: f64,
    },
    /// Closing (Eqs. 10–11), |ν| = `nu`.
    Closing {
        nu: f64,
        tau2_start: f64,
        straight: Slopes,
        two_a_phi: f64,
    },
}

/// The two valid straight solutions' slopes and φ ([`StraightSolutions`]
/// without the invalid ones, which a prepared piece does not carry).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Slopes {
    opening: f64,
    closing: f64,
    phi: f64,
}

impl From<StraightSolutions> for Slopes {
    fn from(s: StraightSolutions) -> Self {
        Slopes {
            opening: s.opening,
            closing: s.closing,
            phi: s.phi,
        }
    }
}

/// A segment's solution before its initial velocity is known: the input
/// line validated and mirrored, the straight solutions and φ, and at the
/// segment end the ratio r of τ there to its start, with its `log1p` and
/// `exp2`; [`Prepared::solve`] adds the velocity. A simulator stepping
/// piece after piece prepares a batch of pieces before it finishes any
/// ([`Segment::prepare_batch`]), so that their chains of divisions, square
/// root and transcendentals, which need only the spool's path, overlap
/// instead of each waiting on the velocity of the piece before
/// (`crate::plant::hydraulics::paper`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prepared {
    pub(super) line: Line,
    pub(super) sign: f64,
    pub(super) sqrt_kappa: f64,
    /// η₀ in the η ≥ 0 frame.
    pub(super) eta0: f64,
    pub(super) shape: LineShape,
    pub(super) end: Option<EndRatio>,
}

impl Prepared {
    /// The input line.
    pub fn line(&self) -> Line {
        self.line
    }

    /// The segment from the initial velocity `q0`, with the errors of
    /// [`Segment::solve`] that concern `q0`.
    #[inline(always)]
    pub fn solve(&self, q0: f64) -> Result<Segment, SegmentError> {
        Segment::validate_velocity(self.line, q0)?;
        Ok(self.solve_valid(q0))
    }

    /// [`Prepared::solve`] for a `q0` already checked.
    #[inline(always)]
    pub(super) fn solve_valid(&self, q0: f64) -> Segment {
        // At η₀ = 0 the closed valve holds the piston whatever came before.
        let q0 = if self.eta0 == 0.0 {
            0.0
        } else if self.sqrt_kappa == 1.0 {
            self.sign * q0
        } else {
            self.sign * q0 / self.sqrt_kappa
        };
        Segment {
            line: self.line,
            shape: self.shape.with_velocity(self.eta0, q0),
            sign: self.sign,
            sqrt_kappa: self.sqrt_kappa,
            end: self.end,
        }
    }
}

impl LineShape {
    /// The parts of the closed form on η = η₀ + ν τ (η₀ ≥ 0) that need no
    /// velocity.
    #[inline(always)]
    pub(super) fn new(m: f64, eta0: f64, nu: f64) -> Self {
        if eta0 == 0.0 && nu == 0.0 {
            return LineShape::Closed;
        }
        if nu == 0.0 {
            return LineShape::Constant {
                eta0,
                k: SQRT_2 / (m * eta0),
                m,
            };
        }
        let m_nu = m * libm::fabs(nu);
        let a = m_nu / 4.0;
        let straight = Slopes::from(straight_solutions(m_nu));
        let two_a_phi = 2.0 * a * straight.phi;
        if nu > 0.0 {
            let tau1_start = eta0 / nu;
            if eta0 == 0.0 {
                return LineShape::OpeningFromClosed {
                    nu,
                    tau1: tau1_start,
                    w: straight.opening,
                };
            }
            LineShape::Opening {
                nu,
                tau1_start,
                straight,
                two_a_phi,
            }
        } else {
            let nu = -nu;
            LineShape::Closing {
                nu,
                tau2_start: eta0 / nu,
                straight,
                two_a_phi,
            }
        }
    }

    /// The ratio at the segment end, τ (frame) after the start, where the
    /// general solutions need it, with its r − 1 alone
    /// ([`EndRatio::pending`]) unless `complete`.
    #[inline(always)]
    pub(super) fn end_ratio(&self, tau: f64, complete: bool) -> Option<EndRatio> {
        let (x, phi) = match *self {
            LineShape::Opening {
                tau1_start,
                straight,
                ..
            } => (EndRatio::opening_x(tau, tau1_start), straight.phi),
            LineShape::Closing {
                tau2_start,
                straight,
                ..
            } => (EndRatio::closing_x(tau, tau2_start), straight.phi),
            _ => return None,
        };
        Some(if complete {
            EndRatio::new(x, phi)
        } else {
            EndRatio::pending(x)
        })
    }

    /// φ of the general solutions (NaN for the other shapes).
    #[inline(always)]
    pub(super) fn phi(&self) -> f64 {
        match *self {
            LineShape::Opening { straight, .. } | LineShape::Closing { straight, .. } => {
                straight.phi
            }
            _ => f64::NAN,
        }
    }

    /// The closed form from the initial velocity q₀ (η ≥ 0 frame).
    #[inline(always)]
    fn with_velocity(self, eta0: f64, q0: f64) -> Shape {
        match self {
            LineShape::Closed => Shape::Closed,
            LineShape::Constant { eta0, k, m } => Shape::Constant {
                eta0,
                k,
                s: SQRT_2 * q0 / eta0,
                m,
            },
            LineShape::OpeningFromClosed { nu, tau1, w } => Shape::OpeningStraight { nu, tau1, w },
            LineShape::Opening {
                nu,
                tau1_start,
                straight,
                two_a_phi,
            } => {
                let w_plus = straight.opening;
                let w_start = q0 / eta0;
                if w_start == w_plus {
                    return Shape::OpeningStraight {
                        nu,
                        tau1: tau1_start,
                        w: w_plus,
                    };
                }
                // Eq. 7 times τ₁A^φ.
                let u_fraction = (straight.closing + w_start, w_plus - w_start);
                let u_start = u_fraction.0 / u_fraction.1;
                Shape::Opening(Opening {
                    nu,
                    tau1_start,
                    w_plus,
                    two_a_phi,
                    phi: straight.phi,
                    u_start,
                    u_fraction,
                })
            }
            LineShape::Closing {
                nu,
                tau2_start,
                straight,
                two_a_phi,
            } => {
                let w_straight = straight.closing;
                let w_start = q0 / eta0;
                if w_start == w_straight {
                    return Shape::ClosingStraight {
                        nu,
                        tau2_start,
                        w: w_straight,
                    };
                }
                // Eq. 12 times τ₂C^φ.
                let u_fraction = (w_straight - w_start, straight.opening + w_start);
                let u_start = u_fraction.0 / u_fraction.1;
                Shape::Closing(Closing {
                    nu,
                    tau2_start,
                    a_phi_minus_one: straight.opening,
                    two_a_phi,
                    phi: straight.phi,
                    u_start,
                    u_fraction,
                })
            }
        }
    }
}
