//! The position controller of `servod`, sans-IO: one control cycle is a
//! function of the frames received and the time, and returns the frames to
//! send. The daemon's real-time thread only moves frames and reads clocks.
//!
//! Data path of one cycle (SYNC-driven, CiA 301):
//!
//! ```text
//! begin_cycle(now)      → sync frame (counter k)
//! on_frame(frame) × n   ← valve_status(k), actuator_position(k), valve_pressures,
//!                          position_setpoint, EMCY … (stale/foreign ones counted)
//! end_cycle(reference)  → valve_command(k) [+ EMCY, controller_status, heartbeat]
//! ```
//!
//! Inside `end_cycle`: the [`supervisor`] decides the state (CiA 408-like:
//! init → ready → active, fault), the [`law`] turns position error into the
//! average spool opening y_d and the torque-motor current, and the
//! [`dither_signal`] superimposes the rectangular dither. Gains come from the
//! [`schedule`], which the daemon recomputes off the real-time path.

pub mod config;
pub mod cycle;
pub mod dither_signal;
pub mod law;
pub mod model;
pub mod reference;
pub mod schedule;
pub mod supervisor;
