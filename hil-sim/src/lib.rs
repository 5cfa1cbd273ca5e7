//! `hil-sim`: the two-stage servo valve and actuator of Sawamura &
//! Hanafusa's Fig. 11 as CANopen nodes, for hardware-in-the-loop tests of a
//! controller over SocketCAN.
//!
//! quinn-proto style: everything here is sans-IO. The [`node`] state
//! machine takes the time and the received frames as arguments and returns
//! the frames to send, with the plant (`firmware_model::plant`) stepped to
//! that time; the [`faults`] layer sits between it and the socket; the
//! [`pair`] runs servod's real controller against them in process, on
//! simulated time (the closed-loop tests, the cycle-cost benchmark and
//! `servod bench loop`'s loopback use it or its node). The binary
//! (`src/main.rs`, `src/can.rs`) is the thin shell that reads the clock and
//! the socket. The [`experiment`] reproduces the paper's Fig. 12 on the
//! simulated rig without CAN.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod experiment;
pub mod fault_config;
pub mod faults;
pub mod identify;
pub mod negative_numbers;
pub mod node;
pub mod pair;
pub mod record;
