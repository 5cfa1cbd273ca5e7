//! The paper's analysis: exact responses of a spool valve driving a mass
//! with Coulomb friction, and what follows from them.
//!
//! | module | result |
//! |---|---|
//! | [`normalize`] | Eq. 2 both ways, Ω and mΩ (Eq. 26), ν, ξ, λ (Eq. 45) |
//! | [`segment`] | the exact response to one straight input (Eqs. 4–12, 43–44) |
//! | [`response`] | a propagator over breakpoints, split at the zeros of η |
//! | [`line_fit`] | the least-squares continuous straight-line fit of Sec. 3 |
//! | [`step_ramp`] | step and ramp from rest (Eqs. 13–18) |
//! | [`trapezoid`] | the optimal trapezoid (Eqs. 20–23) |
//! | [`pulse`] | the response to one trapezoidal half wave (Secs. 3(3), 4) |
//! | [`frequency_response`] | q₁, φ₁ versus mΩ (Fig. 5) |
//! | [`transfer_function`] | equivalent first-order G_v(s): Eqs. 15, 18, 33, 49 |
//! | [`dither`] | dither by trapezoids (Eqs. 34–42) |
//! | [`static_load`] | a static load with dither (Eqs. 43–46) |
//! | [`design`] | design criteria (Eqs. 50–56) |
//!
//! Numerical helpers (Gauss–Legendre rules, the incomplete-beta integral of
//! Eqs. 5/11) are private to this module.

pub(crate) mod beta_integral;
pub mod design;
pub mod dither;
pub mod frequency_response;
pub mod line_fit;
pub mod normalize;
pub mod pulse;
pub(crate) mod quadrature;
pub mod response;
pub mod segment;
pub mod static_load;
pub mod step_ramp;
pub mod transfer_function;
pub mod trapezoid;
