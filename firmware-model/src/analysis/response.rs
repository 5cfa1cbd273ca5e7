//! The response to any input made of straight lines (Sec. 3): a propagator
//! that chains the exact segment solutions over a list of breakpoints.
//!
//! The breakpoints are (τ, η) pairs with increasing τ; between them η is
//! linear. A piece on which η changes sign is split at its zero, where the
//! closed valve stops the piston (q = 0, see [`crate::analysis::segment`]). The
//! propagator holds no buffer: it walks the caller's slice and yields one
//! solved piece at a time.

use thiserror::Error;

use crate::analysis::segment::{Line, Segment, SegmentError};

/// Why an input cannot be propagated.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum ResponseError {
    /// Breakpoint times must increase strictly.
    #[error("breakpoint {index} at tau = {tau} does not come after the previous one at tau = {previous_tau}")]
    TimeNotIncreasing {
        /// Index of the offending breakpoint.
        index: usize,
        /// Its τ.
        tau: f64,
        /// The previous breakpoint's τ.
        previous_tau: f64,
    },
    /// At least two breakpoints are needed.
    #[error("an input needs at least two breakpoints, got {count}")]
    TooFewBreakpoints {
        /// How many were given.
        count: usize,
    },
    /// A segment could not be solved.
    #[error("segment starting at breakpoint {index}: {source}")]
    Segment {
        /// Index of the breakpoint that starts the segment.
        index: usize,
        /// What went wrong.
        source: SegmentError,
    },
}

/// A point of the input: η at τ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Breakpoint {
    /// Normalized time τ.
    pub tau: f64,
    /// Normalized spool displacement η.
    pub eta: f64,
}

/// One solved piece of the response.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Piece {
    /// τ at the start of the piece.
    pub tau_start: f64,
    /// Piston displacement ξ at the start of the piece.
    pub xi_start: f64,
    /// The exact solution on the piece (τ measured from `tau_start`).
    pub segment: Segment,
}

impl Piece {
    /// τ at the end of the piece.
    pub fn tau_end(&self) -> f64 {
        self.tau_start + self.segment.line().duration
    }

    /// q at absolute τ inside the piece.
    pub fn q_at(&self, tau: f64) -> f64 {
        self.segment.q(tau - self.tau_start)
    }

    /// ξ at absolute τ inside the piece.
    pub fn xi_at(&self, tau: f64) -> f64 {
        self.xi_start + self.segment.displacement(tau - self.tau_start)
    }
}

/// Walks a breakpoint list and yields the solved pieces in order.
#[derive(Debug, Clone)]
pub struct Propagator<'a> {
    breakpoints: &'a [Breakpoint],
    m: f64,
    load_ratio: f64,
    /// Index of the breakpoint that starts the current input line.
    index: usize,
    /// τ and q at the start of the next piece.
    tau: f64,
    q: f64,
    xi: f64,
    /// Whether ξ is accumulated (see [`Propagator::velocity_only`]).
    track_xi: bool,
}

impl<'a> Propagator<'a> {
    /// Starts at the first breakpoint with velocity `q0` and ξ = 0, for
    /// mass parameter `m` and load ratio λ.
    pub fn new(
        breakpoints: &'a [Breakpoint],
        m: f64,
        load_ratio: f64,
        q0: f64,
    ) -> Result<Self, ResponseError> {
        if breakpoints.len() < 2 {
            return Err(ResponseError::TooFewBreakpoints {
                count: breakpoints.len(),
            });
        }
        for (index, pair) in breakpoints.windows(2).enumerate() {
            if pair[1].tau.partial_cmp(&pair[0].tau) != Some(core::cmp::Ordering::Greater) {
                return Err(ResponseError::TimeNotIncreasing {
                    index: index + 1,
                    tau: pair[1].tau,
                    previous_tau: pair[0].tau,
                });
            }
        }
        Ok(Propagator {
            breakpoints,
            m,
            load_ratio,
            index: 0,
            tau: breakpoints[0].tau,
            q: q0,
            xi: 0.0,
            track_xi: true,
        })
    }

    /// The same walk without the piston displacement: each piece's
    /// `xi_start` is NaN, and the closed-form displacement (the dearer half
    /// of a segment's solution) is never evaluated. For callers that need
    /// only the velocities, such as a search for a periodic steady state.
    pub fn velocity_only(mut self) -> Self {
        self.track_xi = false;
        self.xi = f64::NAN;
        self
    }

    /// The next solved piece, or `None` after the last breakpoint.
    pub fn next_piece(&mut self) -> Option<Result<Piece, ResponseError>> {
        let (start, end) = match (
            self.breakpoints.get(self.index),
            self.breakpoints.get(self.index + 1),
        ) {
            (Some(s), Some(e)) => (*s, *e),
            _ => return None,
        };
        let nu = (end.eta - start.eta) / (end.tau - start.tau);
        let mut eta_here = start.eta + nu * (self.tau - start.tau);
        // Resuming right after a split at a zero: that zero is exact.
        let scale = libm::fmax(libm::fabs(start.eta), libm::fabs(end.eta));
        if libm::fabs(eta_here) <= 1e-12 * scale {
            eta_here = 0.0;
        }
        let mut piece_end = end.tau;
        // Split at a zero of η strictly inside the rest of the line.
        if eta_here * end.eta < 0.0 {
            let crossing = self.tau - eta_here / nu;
            if crossing > self.tau && crossing < end.tau {
                piece_end = crossing;
            }
        }
        let reaches_zero = piece_end < end.tau;
        let line = Line {
            eta0: eta_here,
            nu,
            duration: piece_end - self.tau,
        };
        let segment = match Segment::solve(self.m, self.load_ratio, line, self.q) {
            Ok(s) => s,
            Err(source) => {
                let index = self.index;
                self.index = self.breakpoints.len();
                return Some(Err(ResponseError::Segment { index, source }));
            }
        };
        let piece = Piece {
            tau_start: self.tau,
            xi_start: self.xi,
            segment,
        };
        self.q = if reaches_zero { 0.0 } else { segment.q_end() };
        if self.track_xi {
            self.xi += segment.displacement_end();
        }
        self.tau = piece_end;
        if !reaches_zero {
            self.index += 1;
        }
        Some(Ok(piece))
    }
}

impl Iterator for Propagator<'_> {
    type Item = Result<Piece, ResponseError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_piece()
    }
}

/// Samples q and ξ at increasing times, walking a [`Propagator`] once.
#[derive(Debug, Clone)]
pub struct Sampler<'a> {
    propagator: Propagator<'a>,
    current: Option<Piece>,
}

impl<'a> Sampler<'a> {
    /// Wraps a fresh propagator.
    pub fn new(propagator: Propagator<'a>) -> Self {
        Sampler {
            propagator,
            current: None,
        }
    }

    /// (q, ξ) at τ. Calls must come with non-decreasing τ inside the
    /// breakpoints' span; τ past the last breakpoint gives `None`.
    pub fn sample(&mut self, tau: f64) -> Option<Result<(f64, f64), ResponseError>> {
        loop {
            if let Some(piece) = self.current {
                if tau <= piece.tau_end() {
                    return Some(Ok((piece.q_at(tau), piece.xi_at(tau))));
                }
            }
            match self.propagator.next_piece()? {
                Ok(piece) => self.current = Some(piece),
                Err(e) => return Some(Err(e)),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::step_ramp::step_q;

    #[test]
    fn a_steep_step_approaches_eq_13() {
        // η from 0 to 1 in 1e-9 τ, then constant: the step of Eq. 13.
        let m = 2.0;
        let bps = [
            Breakpoint { tau: 0.0, eta: 0.0 },
            Breakpoint {
                tau: 1e-9,
                eta: 1.0,
            },
            Breakpoint {
                tau: 10.0,
                eta: 1.0,
            },
        ];
        let mut s = Sampler::new(Propagator::new(&bps, m, 0.0, 0.0).unwrap());
        for tau in [0.5, 1.0, 3.0, 9.0] {
            let (q, _) = s.sample(tau).unwrap().unwrap();
            assert!(
                (q - step_q(m, tau)).abs() < 1e-8,
                "{tau}: {q} vs {}",
                step_q(m, tau)
            );
        }
    }

    #[test]
    fn crossings_are_split_and_stop_the_piston() {
        let bps = [
            Breakpoint { tau: 0.0, eta: 1.0 },
            Breakpoint {
                tau: 2.0,
                eta: -1.0,
            },
            Breakpoint {
                tau: 3.0,
                eta: -1.0,
            },
        ];
        let pieces: Vec<Piece> = Propagator::new(&bps, 1.0, 0.0, 0.5)
            .unwrap()
            .map(|p| p.unwrap())
            .collect();
        assert_eq!(pieces.len(), 3);
        assert!((pieces[0].tau_end() - 1.0).abs() < 1e-15);
        assert_eq!(pieces[0].segment.q_end(), 0.0);
        assert!(pieces[1].segment.q_end() < 0.0);
        // ξ is continuous across pieces.
        assert!((pieces[1].xi_start - pieces[0].xi_at(1.0)).abs() < 1e-15);
    }

    #[test]
    fn bad_breakpoints_are_rejected() {
        let bps = [
            Breakpoint { tau: 0.0, eta: 1.0 },
            Breakpoint { tau: 0.0, eta: 1.0 },
        ];
        assert!(matches!(
            Propagator::new(&bps, 1.0, 0.0, 0.0),
            Err(ResponseError::TimeNotIncreasing { index: 1, .. })
        ));
        assert!(matches!(
            Propagator::new(&bps[..1], 1.0, 0.0, 0.0),
            Err(ResponseError::TooFewBreakpoints { count: 1 })
        ));
    }
}
