//! `servod`: the daemon and user-facing commands of the servo stack.
//!
//! This crate is a shell around `firmware-model`: it parses arguments and
//! files, prints results, and (for `servod run`) does the I/O. Every number
//! it prints is computed by `firmware-model`.

mod analyze;
mod bench;
mod canopen;
mod check_config;
pub mod cli;
pub mod control;
mod design;
mod figure;
mod identify;
mod logging;
pub mod metrics;
mod output;
mod plot_record;
mod record_cmd;
mod rig_load;
pub mod run;
mod top;
mod tune;
