//! The main stage: zero-lapped 4-way spool valve, piston and load, driven by
//! a prescribed spool motion. Two models, one type each:
//!
//! * [`PaperHydraulics`] (`paper` fidelity, the default): incompressible
//!   oil, exactly Eq. 1 / Eq. 43; reproduces the paper's exact solutions.
//! * [`CompressibleHydraulics`] (`compressible` fidelity): chamber
//!   pressures as states, four-edge orifice flows, leakage, cavitation
//!   floor, stiction and viscous friction.
//!
//! [`Hydraulics`] is the one the plant holds: either model, chosen by
//! [`PlantConfig::fidelity`]. What both share lives here and in `piston`:
//! the stepping (each call cut into equal internal steps, each step split
//! where the spool crosses centre), the piston's state and its inelastic
//! end stops at ± `piston_stroke_m` (a piston driven into a stop stays
//! there with v = 0 until the net force pulls it away).

mod compressible;
mod paper;
mod piston;

pub use compressible::CompressibleHydraulics;
pub use paper::{
    PaperHydraulics, MAX_HALVINGS, QUADRATURE_AGREEMENT, SPLIT_AGREEMENT, STIFFNESS_LIMIT,
};

use crate::plant::config::{Fidelity, PlantConfig};
use crate::rig::Rig;
use piston::Piston;

/// The hydraulic state. In the `paper` model the pressures are not states
/// but follow from Eq. 1's orifice law at the last spool position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HydraulicState {
    /// Piston displacement x from centre, m (Eq. 34's x).
    pub piston_position_m: f64,
    /// Piston velocity v, m/s.
    pub piston_velocity_m_s: f64,
    /// Chamber A pressure (gauge; the side fed from supply for y > 0), Pa.
    pub pressure_a_pa: f64,
    /// Chamber B pressure (gauge), Pa.
    pub pressure_b_pa: f64,
}

/// The valve + piston + load of Eq. 1 / Eq. 43 or its compressible
/// extension, driven by a spool position that the caller prescribes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Hydraulics {
    /// Incompressible oil, Eq. 1 / Eq. 43.
    Paper(PaperHydraulics),
    /// Compressible oil in two chambers.
    Compressible(CompressibleHydraulics),
}

impl Hydraulics {
    /// The model `config.fidelity` of `rig` with `config`, piston at rest
    /// at centre (see each model's `new`). Both must be valid
    /// ([`Rig::validate`], [`PlantConfig::validate`]);
    /// [`crate::plant::Plant::new`] checks them.
    pub fn new(rig: &Rig, config: &PlantConfig) -> Self {
        match config.fidelity {
            Fidelity::Paper => Hydraulics::Paper(PaperHydraulics::new(rig, config)),
            Fidelity::Compressible => {
                Hydraulics::Compressible(CompressibleHydraulics::new(rig, config))
            }
        }
    }

    /// The fidelity being integrated.
    pub fn fidelity(&self) -> Fidelity {
        match self {
            Hydraulics::Paper(_) => Fidelity::Paper,
            Hydraulics::Compressible(_) => Fidelity::Compressible,
        }
    }

    fn piston(&self) -> &Piston {
        match self {
            Hydraulics::Paper(m) => m.piston(),
            Hydraulics::Compressible(m) => m.piston(),
        }
    }

    fn piston_mut(&mut self) -> &mut Piston {
        match self {
            Hydraulics::Paper(m) => m.piston_mut(),
            Hydraulics::Compressible(m) => m.piston_mut(),
        }
    }

    /// The fixed internal step, s.
    pub fn internal_step_s(&self) -> f64 {
        self.piston().internal_step_s
    }

    /// The spool position at the end of the last step, m.
    pub fn spool_m(&self) -> f64 {
        self.piston().spool_m
    }

    /// The current state ([`PaperHydraulics::state`],
    /// [`CompressibleHydraulics::state`]).
    pub fn state(&self) -> HydraulicState {
        match self {
            Hydraulics::Paper(m) => m.state(),
            Hydraulics::Compressible(m) => m.state(),
        }
    }

    /// Overwrites the state (e.g. an initial velocity q_B for Eq. 9). The
    /// position is clipped to the end stops and the pressures to ≥ 0; the
    /// `paper` model ignores the pressures.
    pub fn set_state(&mut self, state: HydraulicState) {
        match self {
            Hydraulics::Paper(m) => m.set_state(state),
            Hydraulics::Compressible(m) => m.set_state(state),
        }
    }

    /// Advances by `dt_s` while the spool moves linearly from
    /// `spool_start_m` to `spool_end_m` (a constant spool when they are
    /// equal; the paper's rectilinear inputs exactly). The interval is cut
    /// into ⌈dt/h⌉ equal steps no longer than the internal step h. A
    /// non-positive or non-finite `dt_s` does nothing.
    pub fn step(&mut self, dt_s: f64, spool_start_m: f64, spool_end_m: f64) {
        if !dt_s.is_finite() || dt_s <= 0.0 {
            return;
        }
        let n = step_count(dt_s, self.internal_step_s());
        let h = dt_s / n as f64;
        let dy = spool_end_m - spool_start_m;
        for i in 0..n {
            let y0 = spool_start_m + dy * (i as f64 / n as f64);
            let y1 = if i + 1 == n {
                spool_end_m
            } else {
                spool_start_m + dy * ((i + 1) as f64 / n as f64)
            };
            self.advance(h, y0, y1);
        }
    }

    /// Whether one call of [`Hydraulics::advance`] on a line of any length
    /// gives what the internal steps on it would, to round-off: true for
    /// the `paper` model, whose pieces are the exact solutions. (At an end
    /// stop too: within a piece of one spool sign the piston moves one
    /// way, and the stop leaves it at the stop with v = 0 at the end of the
    /// piece whether it arrived in its first step or its last.) Never for
    /// the compressible model, whose RK4 needs every step.
    pub(crate) fn exact_on_any_line(&self) -> bool {
        matches!(self, Hydraulics::Paper(_))
    }

    /// One step of length `h` (≤ the internal step, or any length where
    /// [`Hydraulics::exact_on_any_line`]) with the spool moving linearly
    /// from `y0` to `y1`.
    pub(crate) fn advance(&mut self, h: f64, y0: f64, y1: f64) {
        split_by_sign(h, y0, y1, |h, y0, y1| match self {
            Hydraulics::Paper(m) => m.advance_one_sign(h, y0, y1),
            Hydraulics::Compressible(m) => m.advance_one_sign(h, y0, y1),
        });
        self.piston_mut().spool_m = y1;
    }

    /// Pieces of one spool sign each as [`split_by_sign`] gives them, in
    /// turn, the spool then at `spool_end_m`: [`Hydraulics::advance`] on
    /// the pieces they came from. The `paper` model prepares their exact
    /// solutions together ([`PaperHydraulics::advance_batch`]), with the
    /// same result.
    pub(crate) fn advance_one_sign_pieces(&mut self, pieces: &[(f64, f64, f64)], spool_end_m: f64) {
        match self {
            Hydraulics::Paper(m) => m.advance_batch(pieces),
            Hydraulics::Compressible(m) => {
                for &(h, y0, y1) in pieces {
                    m.advance_one_sign(h, y0, y1);
                }
            }
        }
        self.piston_mut().spool_m = spool_end_m;
    }
}

/// How many pieces the `paper` model prepares together
/// ([`PaperHydraulics::advance_batch`]).
pub(crate) const BATCH_PIECES: usize = 32;

/// The piece `(h, y0, y1)` as the pieces of one spool sign each that the
/// models integrate, each handed to `piece`: none for a NaN or
/// non-positive `h`, two where the valve closes and reopens within it
/// (split at the crossing), else itself; pieces of no length are dropped.
#[inline(always)]
pub(crate) fn split_by_sign(h: f64, y0: f64, y1: f64, mut piece: impl FnMut(f64, f64, f64)) {
    if h.is_nan() || h <= 0.0 {
        return;
    }
    if y0 * y1 < 0.0 {
        let crossing = h * y0 / (y0 - y1);
        if crossing > 0.0 {
            piece(crossing, y0, 0.0);
        }
        if h - crossing > 0.0 {
            piece(h - crossing, 0.0, y1);
        }
    } else {
        piece(h, y0, y1);
    }
}

/// ⌈dt/h⌉ (at least 1), tolerant of dt being a rounded multiple of h.
pub(crate) fn step_count(dt_s: f64, h_s: f64) -> usize {
    let ratio = dt_s / h_s * (1.0 - 4.0 * f64::EPSILON);
    let n = libm::ceil(ratio);
    if n < 1.0 {
        1
    } else if n > usize::MAX as f64 {
        usize::MAX
    } else {
        n as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_count_rounds_up_but_forgives_rounding() {
        assert_eq!(step_count(1.0e-3, 1.0e-5), 100);
        assert_eq!(step_count(1.0e-3 + 1e-9, 1.0e-5), 101);
        assert_eq!(step_count(1.0e-9, 1.0e-5), 1);
        assert_eq!(step_count(3.0e-5, 1.0e-5), 3);
    }

    #[test]
    fn the_fidelity_picks_the_model() {
        let rig = Rig::FIG11;
        let paper = Hydraulics::new(&rig, &PlantConfig::DEFAULT);
        assert!(matches!(paper, Hydraulics::Paper(_)));
        assert_eq!(paper.fidelity(), Fidelity::Paper);
        let config = PlantConfig {
            fidelity: Fidelity::Compressible,
            ..PlantConfig::DEFAULT
        };
        let compressible = Hydraulics::new(&rig, &config);
        assert!(matches!(compressible, Hydraulics::Compressible(_)));
        assert_eq!(compressible.fidelity(), Fidelity::Compressible);
        // At rest with no load the chambers of both hold p_s / 2.
        for h in [paper, compressible] {
            let s = h.state();
            assert_eq!(s.pressure_a_pa, 0.5 * rig.supply_pressure_pa);
            assert_eq!(s.pressure_b_pa, 0.5 * rig.supply_pressure_pa);
        }
    }
}
