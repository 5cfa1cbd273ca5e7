//! The NMT, heartbeat and EMCY state machines in simulated time, alone
//! (property tests against the CiA 301 rules) and together in
//! `slave::Slave` driven by an SDO client and NMT frames as a master
//! would: a written 0x1017 changes the heartbeat period on the bus, a
//! reset restores it and sends boot-up, a stopped node serves no SDO.

use firmware_model::canopen::devices::{valve, ERROR_HISTORY_LEN};
use firmware_model::canopen::emcy::{EmcyMessage, EmcyProducer};
use firmware_model::canopen::heartbeat::{self, Consumer, HeartbeatEvent, Producer};
use firmware_model::canopen::nmt::{
    NmtAction, NmtCommand, NmtFrame, NmtSlave, NmtState, NmtTarget, SlaveState,
};
use firmware_model::canopen::od::ObjectAddress;
use firmware_model::canopen::sdo::{DownloadMode, Response, SdoClient};
use firmware_model::canopen::slave::Slave;
use firmware_model::canopen::{Duration, Frame, NodeId};
use proptest::prelude::*;

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

fn node() -> NodeId {
    NodeId::new(0x10).unwrap()
}

fn command() -> impl Strategy<Value = NmtCommand> {
    proptest::sample::select(NmtCommand::ALL.to_vec())
}

proptest! {
    /// CiA 301 Fig. 48: start → operational, stop → stopped, enter
    /// pre-operational → pre-operational, from any running state; resets
    /// → initialising; nothing but resets while initialising; commands for
    /// other nodes change nothing.
    #[test]
    fn nmt_slave_follows_the_state_diagram(
        steps in proptest::collection::vec((command(), 0u8..=3, any::<bool>()), 1..60)
    ) {
        let mut s = NmtSlave::new(node());
        for (cmd, target, boot) in steps {
            if boot {
                let initialising = s.state() == SlaveState::Initialising;
                prop_assert_eq!(s.boot().is_some(), initialising, "boot-up once, from initialising");
            }
            let before = s.state();
            let target = match target {
                0 => NmtTarget::All,
                1 | 2 => NmtTarget::Node(node()),
                _ => NmtTarget::Node(NodeId::new(0x11).unwrap()),
            };
            let action = s.on_frame(&NmtFrame { command: cmd, target }.emit());
            let expected = if !target.addresses(node()) {
                before
            } else {
                match (cmd, before) {
                    (NmtCommand::ResetNode | NmtCommand::ResetCommunication, _) => SlaveState::Initialising,
                    (_, SlaveState::Initialising) => SlaveState::Initialising,
                    (NmtCommand::Start, _) => SlaveState::Operational,
                    (NmtCommand::Stop, _) => SlaveState::Stopped,
                    (NmtCommand::EnterPreOperational, _) => SlaveState::PreOperational,
                }
            };
            prop_assert_eq!(s.state(), expected);
            match action {
                NmtAction::Changed { from, to } => {
                    prop_assert!(from == before && to == expected && from != to, "{:?} → {:?}", from, to)
                }
                NmtAction::ResetNode => prop_assert_eq!(cmd, NmtCommand::ResetNode),
                NmtAction::ResetCommunication => prop_assert_eq!(cmd, NmtCommand::ResetCommunication),
                NmtAction::None => prop_assert_eq!(before, expected),
            }
            prop_assert_eq!(s.sdo_allowed(), matches!(expected, SlaveState::PreOperational | SlaveState::Operational));
            prop_assert_eq!(s.pdo_allowed(), expected == SlaveState::Operational);
        }
    }

    /// Polled every millisecond, a producer with period P sends exactly
    /// one heartbeat at each multiple of P; polled at random times, never
    /// more than T / P by time T.
    #[test]
    fn heartbeat_producer_keeps_its_period(
        period in 1u16..200,
        polls in proptest::collection::vec(0u64..5_000, 0..300),
    ) {
        let mut p = Producer::new(node(), period, Duration::ZERO);
        let sent: Vec<u64> = (0..2_000u64)
            .filter(|t| p.poll(ms(*t), NmtState::Operational).is_some())
            .collect();
        let expected: Vec<u64> = (1..).map(|k| k * u64::from(period)).take_while(|t| *t < 2_000).collect();
        prop_assert_eq!(sent, expected);
        let mut p = Producer::new(node(), period, Duration::ZERO);
        let mut polls = polls;
        polls.sort_unstable();
        let mut count = 0u64;
        for t in polls {
            if p.poll(ms(t), NmtState::Operational).is_some() {
                count += 1;
            }
            prop_assert!(count <= t / u64::from(period));
        }
    }

    /// A consumer polled every millisecond reports a loss exactly once for
    /// each silence longer than the timeout, and `Seen` again after it.
    #[test]
    fn heartbeat_consumer_reports_each_loss_once(
        timeout in 5u16..100,
        gaps in proptest::collection::vec(1u64..200, 1..40),
    ) {
        let mut c = Consumer::<2>::new();
        c.watch(node(), timeout).unwrap();
        let mut arrivals = vec![0u64];
        for g in &gaps {
            arrivals.push(arrivals.last().unwrap() + g);
        }
        let end = arrivals.last().unwrap() + 300;
        let hb = heartbeat::emit(node(), NmtState::Operational);
        let (mut lost, mut seen) = (0, 0);
        let mut next = 0;
        for t in 0..=end {
            // Timers due at t fire before a frame that arrives at t.
            while let Some(e) = c.poll(ms(t)) {
                let is_lost = matches!(e, HeartbeatEvent::Lost { .. });
                prop_assert!(is_lost, "{:?}", e);
                lost += 1;
            }
            if next < arrivals.len() && arrivals[next] == t {
                if let Some(HeartbeatEvent::Seen { .. }) = c.on_frame(ms(t), &hb) {
                    seen += 1;
                }
                next += 1;
            }
        }
        let silences = gaps.iter().filter(|g| **g > u64::from(timeout)).count() + 1;
        prop_assert_eq!(lost, silences, "the last silence counts too");
        prop_assert_eq!(seen, silences, "the first heartbeat and one after each loss");
    }

    /// The error history is the last H raised codes, newest first; reset
    /// clears the register, not the history; writing 0 clears it.
    #[test]
    fn emcy_history_is_the_newest_errors(
        ops in proptest::collection::vec((0u8..4, any::<u16>(), any::<u8>()), 0..50)
    ) {
        const H: usize = ERROR_HISTORY_LEN;
        let mut p = EmcyProducer::<H>::new(node());
        let mut model: Vec<u16> = Vec::new();
        let mut register = 0u8;
        for (op, code, bits) in ops {
            match op {
                0 | 1 => {
                    let f = p.raise(code, bits, [0; 5]);
                    register |= bits | 1;
                    model.insert(0, code);
                    model.truncate(H);
                    let m = EmcyMessage::parse(&f).unwrap();
                    prop_assert_eq!((m.error_code, m.error_register), (code, register));
                }
                2 => {
                    prop_assert!(EmcyMessage::parse(&p.reset()).unwrap().is_reset());
                    register = 0;
                }
                _ => {
                    p.write_history_len(0).unwrap();
                    model.clear();
                }
            }
            prop_assert_eq!(p.error_register(), register);
            prop_assert_eq!(usize::from(p.history_len()), model.len());
            for (i, code) in model.iter().enumerate() {
                prop_assert_eq!(p.history(i as u8 + 1).map(|e| e as u16), Some(*code));
            }
        }
    }
}

type ValveSlave = Slave<{ valve::LEN }, ERROR_HISTORY_LEN>;

/// A master's view of one slave: every frame the slave sends, with time.
struct Bus {
    slave: ValveSlave,
    client: SdoClient<1, 64>,
    now: Duration,
    sent: Vec<(Duration, Frame)>,
}

impl Bus {
    fn new() -> Bus {
        let mut slave = ValveSlave::new(valve::OBJECTS, node()).unwrap();
        let boot = slave.boot(Duration::ZERO).unwrap();
        Bus {
            slave,
            client: SdoClient::new(ms(100)),
            now: Duration::ZERO,
            sent: vec![(Duration::ZERO, boot)],
        }
    }

    /// Runs the slave's timers up to `t`, 1 ms at a time.
    fn advance_to(&mut self, t: Duration) {
        while self.now < t {
            self.now += ms(1);
            while let Some(f) = self.slave.poll(self.now) {
                self.sent.push((self.now, f));
            }
        }
    }

    fn deliver(&mut self, f: &Frame) -> Option<Frame> {
        let out = self.slave.on_frame(self.now, f, &mut ());
        if let Some(r) = out.frame {
            self.sent.push((self.now, r));
        }
        out.frame
    }

    fn sdo(&mut self, request: Frame) -> Option<Response<64>> {
        let mut f = request;
        loop {
            let r = self.deliver(&f)?;
            let out = self.client.on_frame(self.now, &r);
            if let Some(done) = out.completed {
                return done.result.ok();
            }
            f = out.frame?;
        }
    }

    fn write_u16(&mut self, index: u16, value: u16) -> bool {
        let at = ObjectAddress { index, sub: 0 };
        let f = self
            .client
            .start_download(
                self.now,
                node(),
                at,
                &value.to_le_bytes(),
                DownloadMode::Auto,
            )
            .unwrap();
        self.sdo(f).is_some()
    }

    fn heartbeat_times(&self, from: Duration) -> Vec<u64> {
        self.sent
            .iter()
            .filter(|(t, f)| *t > from && f.id() == 0x710 && f.data() != [0])
            .map(|(t, _)| t.as_millis() as u64)
            .collect()
    }
}

#[test]
fn slave_heartbeat_follows_0x1017_and_resets() {
    let mut bus = Bus::new();
    assert_eq!(bus.sent[0].1.data(), &[0x00], "boot-up first");
    bus.advance_to(ms(350));
    assert_eq!(bus.heartbeat_times(ms(0)), [100, 200, 300]);
    assert!(bus.write_u16(0x1017, 20));
    let written = bus.now;
    bus.advance_to(ms(420));
    let after = bus.heartbeat_times(written);
    let w = written.as_millis() as u64;
    assert_eq!(
        after,
        (1..)
            .map(|k| w + 20 * k)
            .take_while(|t| *t <= 420)
            .collect::<Vec<_>>()
    );
    // NMT start: heartbeats report operational.
    let _ = bus.deliver(
        &NmtFrame {
            command: NmtCommand::Start,
            target: NmtTarget::All,
        }
        .emit(),
    );
    bus.advance_to(ms(460));
    assert_eq!(bus.sent.last().unwrap().1.data(), &[0x05]);
    // Reset communication: boot-up, 0x1017 back to 100 ms, pre-operational.
    let reset = NmtFrame {
        command: NmtCommand::ResetCommunication,
        target: NmtTarget::Node(node()),
    };
    let boot = bus.deliver(&reset.emit()).unwrap();
    assert_eq!((boot.id(), boot.data()), (0x710, &[0u8][..]));
    let t_reset = bus.now;
    bus.advance_to(ms(700));
    let r = t_reset.as_millis() as u64;
    assert_eq!(bus.heartbeat_times(t_reset), [r + 100, r + 200]);
    assert_eq!(bus.sent.last().unwrap().1.data(), &[0x7F]);
}

#[test]
fn stopped_slave_serves_no_sdo_and_sends_no_emcy() {
    let mut bus = Bus::new();
    let f = bus.slave.raise(0x8130, 1 << 4, [0; 5]).unwrap();
    assert_eq!(EmcyMessage::parse(&f).unwrap().error_code, 0x8130);
    // The history and the register over SDO.
    let at = |index, sub| ObjectAddress { index, sub };
    let req = bus
        .client
        .start_upload(bus.now, node(), at(0x1003, 1))
        .unwrap();
    let Some(Response::Uploaded(d)) = bus.sdo(req) else {
        panic!()
    };
    assert_eq!(d.as_bytes(), 0x8130u32.to_le_bytes());
    let req = bus
        .client
        .start_upload(bus.now, node(), at(0x1001, 0))
        .unwrap();
    let Some(Response::Uploaded(d)) = bus.sdo(req) else {
        panic!()
    };
    assert_eq!(d.as_bytes(), [0x11]);
    // Writing 1 to 0x1003:00 is refused, 0 clears.
    let req = bus
        .client
        .start_download(bus.now, node(), at(0x1003, 0), &[1], DownloadMode::Auto)
        .unwrap();
    assert!(bus.sdo(req).is_none());
    assert_eq!(bus.slave.emcy().history_len(), 1);
    let req = bus
        .client
        .start_download(bus.now, node(), at(0x1003, 0), &[0], DownloadMode::Auto)
        .unwrap();
    assert!(bus.sdo(req).is_some());
    assert_eq!(bus.slave.emcy().history_len(), 0);
    // Stopped: no SDO answer, no EMCY, heartbeat says stopped.
    let _ = bus.deliver(
        &NmtFrame {
            command: NmtCommand::Stop,
            target: NmtTarget::All,
        }
        .emit(),
    );
    assert_eq!(bus.slave.state(), SlaveState::Stopped);
    let req = bus
        .client
        .start_upload(bus.now, node(), at(0x1000, 0))
        .unwrap();
    assert_eq!(bus.deliver(&req), None);
    assert_eq!(bus.slave.raise(0x1000, 0, [0; 5]), None);
    bus.advance_to(ms(150));
    assert_eq!(bus.sent.last().unwrap().1.data(), &[0x04]);
    // Reset node: the error history is gone, boot-up again.
    let reset = NmtFrame {
        command: NmtCommand::ResetNode,
        target: NmtTarget::All,
    };
    assert!(bus.deliver(&reset.emit()).is_some());
    assert_eq!(
        (bus.slave.emcy().history_len(), bus.slave.state()),
        (0, SlaveState::PreOperational)
    );
}
