//! The control socket: how an operator (or a tool) reaches a running
//! `servod run` without a signal. The supervisor serves it; the real-time
//! thread never sees it: a request that changes the loop reaches it as
//! SIGUSR2's reset and SIGHUP's reload do, through an atomic or the
//! reconfigure ring.
//!
//! - [`protocol`]: the JSON-lines requests and responses, the status;
//! - [`server`]: the Unix socket, its connections and their bounded queues;
//! - [`subscriptions`]: status lines every N cycles to the clients that
//!   asked;
//! - [`client`]: `servod ctl`.

pub mod client;
pub mod protocol;
pub mod server;
pub mod subscriptions;

/// Where the systemd unit puts the socket (`RuntimeDirectory=servod`), and
/// where `servod ctl` looks by default.
pub const DEFAULT_SOCKET: &str = "/run/servod/control.sock";
