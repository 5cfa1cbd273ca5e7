//! `servod`: the daemon and user-facing commands of the servo stack.
//!
//! This crate is a shell around `firmware-model`: it parses arguments and
//! files, prints results, and (for `servod run`) does the I/O. Every number
//! it prints is computed by `firmware-model`.

pub mod analyze;
pub mod bench;
pub mod check_config;
pub mod cli;
pub mod design;
pub mod logging;
pub mod output;
pub mod plot_record;
pub mod rig_load;
pub mod run;
