//! The position controller of `servod`, sans-IO: one control cycle is a
//! function of the frames received and the time, and returns the frames to
//! send. The daemon's real-time thread only moves frames and reads clocks.
//!
//! Data path of one cycle (SYNC-driven, CiA 301), for SYNC slot k:
//!
//! ```text
//! begin_cycle(k)                 → sync frame (counter of SYNC k)
//! on_frame(id, data) × n         ← valve_status(k), actuator_position(k), valve_pressures,
//!                                   position_setpoint, EMCY … (stale/foreign ones counted)
//! end_cycle(overrun, external)   → valve_command(k) [+ EMCY, controller_status, heartbeat]
//! ```
//!
//! Inside `end_cycle`: the [`supervisor`] decides the state (CiA 408-like:
//! init → ready → active, fault), the [`law`] turns position error into the
//! average spool opening y_d and the torque-motor current, and the
//! [`dither_signal`] superimposes the rectangular dither. Gains come from the
//! [`schedule`], which the daemon recomputes off the real-time path.
//!
//! One cycle in code, the bus left out (no feedback arrives, so the
//! controller stays in `init` and commands the valve disabled):
//!
//! ```
//! use firmware_model::control::config::ControlConfig;
//! use firmware_model::control::cycle::{Controller, ReferenceSource};
//! use firmware_model::control::reference::Reference;
//! use firmware_model::control::schedule;
//! use firmware_model::control::supervisor::State;
//! use firmware_model::protocol::{Codec, ControlWord, Message, NodeIds};
//! use firmware_model::RigFile;
//!
//! let rig = RigFile::FIG11;
//! let config = ControlConfig::DEFAULT;
//! // α and β of Eq. 49; the daemon computes them exactly.
//! let alpha_beta = |_m_omega: f64, _ramp_rad: f64| (1.0, 1.0);
//! let schedule = schedule::compute(&rig.hydraulics, &rig.pilot, &config, None, &alpha_beta);
//! let hold = ReferenceSource::Program(Reference::HOLD);
//! let mut controller = Controller::new(NodeIds::DEFAULT, config, schedule, hold);
//!
//! let sync = controller.begin_cycle(0); // SYNC slot k = 0: send this now
//! assert_eq!(sync.id(), 0x080);
//! // … then each received frame: controller.on_frame(id, data) …
//! let out = controller.end_cycle(false, None); // at the receive deadline
//! assert_eq!(out.state, State::Init);
//! let codec = Codec::new(NodeIds::DEFAULT);
//! let command = out.frames[0].expect("a valve_command every cycle");
//! match codec.parse(command.id(), command.data()) {
//!     Ok(Message::ValveCommand(c)) => assert_eq!(c.control_word, ControlWord::DISABLED),
//!     other => panic!("{other:?}"),
//! }
//! ```

pub mod config;
pub mod cycle;
pub mod dither_signal;
pub mod dither_tuning;
pub mod law;
pub mod model;
pub mod reference;
pub mod schedule;
pub mod supervisor;
pub mod tracking;
