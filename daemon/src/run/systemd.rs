//! systemd integration, from the supervisor thread only: readiness after
//! the first consistent feedback, the watchdog while the loop's heartbeat
//! advances, and a STATUS= line. Outside systemd (no NOTIFY_SOCKET) every
//! call is a no-op.

use std::time::{Duration, Instant};

use sd_notify::NotifyState;

/// Watchdog and notification state.
pub struct Systemd {
    watchdog_every: Option<Duration>,
    last_ping: Instant,
    last_heartbeat: u64,
    ready_sent: bool,
}

impl Systemd {
    /// Reads `WATCHDOG_USEC`; pings at half of it.
    pub fn new() -> Self {
        let mut usec = 0;
        let watchdog_every =
            sd_notify::watchdog_enabled(false, &mut usec).then(|| Duration::from_micros(usec / 2));
        Systemd {
            watchdog_every,
            last_ping: Instant::now(),
            last_heartbeat: 0,
            ready_sent: false,
        }
    }

    /// READY=1, once.
    pub fn ready(&mut self, status: &str) {
        if !self.ready_sent {
            self.ready_sent = true;
            let _ = sd_notify::notify(false, &[NotifyState::Ready, NotifyState::Status(status)]);
        }
    }

    /// STATUS=…
    pub fn status(&self, status: &str) {
        let _ = sd_notify::notify(false, &[NotifyState::Status(status)]);
    }

    /// WATCHDOG=1 if due and the loop has advanced since the last ping.
    pub fn watchdog(&mut self, heartbeat: u64) {
        let Some(every) = self.watchdog_every else {
            return;
        };
        if self.last_ping.elapsed() >= every && heartbeat != self.last_heartbeat {
            self.last_heartbeat = heartbeat;
            self.last_ping = Instant::now();
            let _ = sd_notify::notify(false, &[NotifyState::Watchdog]);
        }
    }

    /// STOPPING=1.
    pub fn stopping(&self) {
        let _ = sd_notify::notify(false, &[NotifyState::Stopping]);
    }
}

impl Default for Systemd {
    fn default() -> Self {
        Systemd::new()
    }
}
