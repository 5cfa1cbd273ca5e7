//! Bus and node health: what the CAN controller, the socket and the
//! CANopen layer report about the bus, and the servo's defined reaction to
//! each (the policy table of docs/reliability.md).
//!
//! * [`error_frame`]: SocketCAN error frames (`linux/can/error.h`) read
//!   into [`BusEvent`]s, and written the way the kernel writes them (for a
//!   simulator: `vcan` never produces any).
//! * [`table`]: [`table::POLICY`], the reaction to each class, as data.
//! * [`policy`]: [`BusHealth`], the state (error active, warning, passive,
//!   bus off), the latched fault, the nodes to re-configure and a counter
//!   per class, driven by [`Input`]s and answering with a [`Reaction`].

pub mod error_frame;
pub mod policy;
pub mod table;

pub use error_frame::{BusEvent, ErrorFrame, ErrorFrameError};
pub use policy::{BusHealth, BusState, Fault, Input, Phase, PolicyConfig, Reaction, Recover};
pub use table::Class;
