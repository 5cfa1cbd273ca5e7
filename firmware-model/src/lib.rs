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
//!
//! # Layout
//!
//! * [`analysis`]: the paper's mathematics, one module per result (exact
//!   segments, trapezoids, frequency response, dither, static load,
//!   equivalent transfer functions, design criteria).
//! * [`rig`] and [`rig_file`]: the valve and actuator being analysed or
//!   simulated, and the TOML file that describes it.
//! * [`protocol`]: the CAN frames, their codec and the bus-load budget.
//! * [`control`]: the sans-IO controller that `servod` runs each cycle.
//! * [`plant`]: the simulated valve and actuator that `hil-sim` answers from.
//! * [`bus_health`]: CAN error frames and the reaction to each (bus off,
//!   error passive, node resets, transmit drops).
//!
//! The types most callers need are re-exported at the crate root.
#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_code)]
#![warn(missing_docs)]
#![warn(unreachable_pub)]

pub mod analysis;
pub mod bus_health;
pub mod canopen;
pub mod control;
pub mod plant;
pub mod protocol;
pub mod readable;
pub mod rig;
pub mod rig_file;

pub use analysis::normalize::Normalization;
pub use analysis::segment::{Line, Segment, SegmentError};
pub use analysis::transfer_function::{DitherCoefficients, FirstOrder};
pub use analysis::trapezoid::Trapezoid;
pub use control::cycle::Controller;
pub use rig::{Rig, RigError};
pub use rig_file::{RigFile, RigFileError};
