//! `firmware-model`: the allocation-free, sans-IO core of the servo stack.
//!
//! Everything here is a pure function of its arguments: no I/O, no clock
//! reads, no heap. Time and inputs come in as arguments, so the same code runs
//! on a microcontroller (`--no-default-features`, `thumbv7em-none-eabihf`), in
//! `servod`'s real-time thread, in `hil-sim` and in deterministic tests.
//!
//! The mathematics follows T. Sawamura and H. Hanafusa, *Analysis and Design
//! of a Valve-Controlled Hydraulic Device* (1961), cited below as "the paper";
//! doc comments give its equation numbers. Where a printed constant differs
//! from what this crate computes, the doc comment says so.
#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod beta_integral;
pub mod control;
pub mod design;
pub mod dither;
pub mod frequency_response;
pub mod line_fit;
pub mod normalize;
pub mod plant;
pub mod protocol;
pub mod pulse;
pub mod quadrature;
pub mod response;
pub mod rig;
pub mod rig_file;
pub mod segment;
pub mod static_load;
pub mod step_ramp;
pub mod transfer_function;
pub mod trapezoid;
