//! Subscriptions: a status line every N cycles to each connection that
//! asked, made from the records the supervisor drains off the loop's ring.
//! A line that does not fit a connection's queue is dropped and counted
//! for that connection ([`Client::offer`]): a client that stops reading
//! costs the supervisor one failed `try_send` per line, and nothing else.

use crate::control::protocol::{Response, Status};
use crate::control::server::{Client, Offer};

/// One connection's subscription.
#[derive(Debug)]
struct Subscription {
    client: Client,
    every_cycles: u64,
    /// The next cycle due a line (`None`: the next record seen).
    next_cycle: Option<u64>,
    gone: bool,
}

/// Every subscription.
#[derive(Debug, Default)]
pub struct Subscriptions {
    list: Vec<Subscription>,
}

impl Subscriptions {
    /// Subscribes `client` (replacing its earlier subscription): a line
    /// for the next record seen, then every `every_cycles` cycles.
    pub fn subscribe(&mut self, client: Client, every_cycles: u64) {
        self.list.retain(|s| s.client.id != client.id);
        self.list.push(Subscription {
            client,
            every_cycles: every_cycles.max(1),
            next_cycle: None,
            gone: false,
        });
    }

    /// Whether nobody subscribed.
    pub fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// How many subscriptions there are.
    pub fn len(&self) -> usize {
        self.list.len()
    }

    /// Calls `due(index)` for every subscription due a line at `cycle`,
    /// and moves each on by its period.
    pub fn due(&mut self, cycle: u64, mut due: impl FnMut(usize)) {
        for (i, s) in self.list.iter_mut().enumerate() {
            if s.next_cycle.map_or(true, |next| cycle >= next) {
                s.next_cycle = Some(cycle.saturating_add(s.every_cycles));
                due(i);
            }
        }
    }

    /// Offers subscription `index` its line with the status `make` builds,
    /// never waiting; when the connection's queue is full the line is
    /// counted as dropped without being built.
    pub fn offer(&mut self, index: usize, make: impl FnOnce() -> Status) {
        let Some(s) = self.list.get_mut(index).filter(|s| !s.gone) else {
            return;
        };
        if s.client.lines.is_closed() {
            s.gone = true;
            return;
        }
        if !s.client.has_room() {
            s.client.count_dropped();
            return;
        }
        let mut line = Response::status(make());
        line.dropped_lines = Some(s.client.dropped());
        if s.client.offer(line.to_line()) == Offer::Gone {
            s.gone = true;
        }
    }

    /// Forgets the subscriptions whose connection is gone.
    pub fn prune(&mut self) {
        self.list.retain(|s| !s.gone);
    }
}
