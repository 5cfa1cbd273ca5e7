//! `servod run` as NMT master, off the real-time thread: the boot
//! sequence of `firmware_model::canopen::master` driven over a [`Link`]
//! before the first SYNC, then a watcher thread with a heartbeat consumer
//! per node that feeds `bus_health`'s policy and re-configures a node that
//! reset or fell silent, and the NMT commands of the shutdown.
//!
//! ```text
//! Master::boot(iface, ..)   every node: boot-up/heartbeat, 0x1000, 0x1018, writes, read-back, NMT start
//! Master::watch(shared)     thread `servod-canopen`: heartbeat consumer → BusHealth →
//!                             shared.node_fault (the loop faults), shared.nodes_pending
//!                             (the loop stays in init) → boot that node again
//! Master::finish()          after the ramp-down: NMT stop / pre-operational / nothing, per node
//! ```
//!
//! The real-time thread sees only the two atomics of [`Shared`].

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::{anyhow, bail, Context, Result};
use firmware_model::bus_health::{BusEvent, BusHealth, Input, Phase, PolicyConfig};
use firmware_model::canopen::heartbeat::{Consumer, HeartbeatEvent};
use firmware_model::canopen::master::{BootError, BootOutput, Booted, NodeBoot, NodeConfig};
use firmware_model::canopen::nmt::{NmtCommand, NmtFrame, NmtTarget};
use firmware_model::canopen::od::ObjectAddress;
use firmware_model::canopen::sdo::{SdoAbort, Side};
use firmware_model::canopen::{function_code, Frame};
use firmware_model::protocol::NodeIds;
use tracing::{error, info, warn};

use crate::canopen::config::{CanopenConfig, NodePlan, OnShutdown};
use crate::canopen::link::{Link, Received};
use crate::run::rt::Shared;

/// How often the watcher looks at the stop flag when the bus is quiet.
const WATCH_TICK: Duration = Duration::from_millis(50);

/// The boot sequence of every node in `configs` at once; the result of
/// each, in order, or none when `stop` was set first (looked at every
/// [`WATCH_TICK`]: servod stopping does not wait for a node's boot
/// timeout). `observe` sees every frame received meanwhile. `late`: the
/// object whose request of an earlier attempt timed out (its answer may
/// still come, and is no second device).
fn run_boot(
    link: &mut Link,
    configs: &[NodeConfig<'_>],
    observe: &mut dyn FnMut(Duration, &Frame),
    stop: Option<&AtomicBool>,
    late: Option<ObjectAddress>,
) -> Result<Vec<Result<Booted, BootError>>> {
    let start = link.now();
    let mut boots: Vec<NodeBoot<'_>> = configs
        .iter()
        .map(|c| {
            let mut b = NodeBoot::new(*c, start);
            if let Some(a) = late {
                b.expect_late_answer(a);
            }
            b
        })
        .collect();
    let mut results: Vec<Option<Result<Booted, BootError>>> = vec![None; boots.len()];
    loop {
        if results.iter().all(Option::is_some) {
            return Ok(results.into_iter().flatten().collect());
        }
        let Some(mut deadline) = boots.iter().filter_map(NodeBoot::poll_timeout).min() else {
            bail!("the CANopen boot sequence stopped without a result");
        };
        if let Some(stop) = stop {
            if stop.load(Ordering::Relaxed) {
                return Ok(Vec::new());
            }
            deadline = deadline.min(link.now() + WATCH_TICK);
        }
        match link.recv_until(deadline)? {
            Some(Received::Frame(frame)) => {
                let now = link.now();
                observe(now, &frame);
                for (boot, result) in boots.iter_mut().zip(&mut results) {
                    let out = boot.on_frame(now, &frame);
                    take(link, out, result)?;
                }
            }
            Some(Received::Error) if link.check_acknowledged().is_err() => {
                boots.iter_mut().for_each(NodeBoot::on_unacknowledged);
            }
            Some(Received::Error) | None => {}
        }
        // Timeouts are due whether or not frames keep coming.
        let now = link.now();
        for (boot, result) in boots.iter_mut().zip(&mut results) {
            let out = boot.poll(now);
            take(link, out, result)?;
        }
    }
}

fn take(
    link: &Link,
    out: BootOutput,
    result: &mut Option<Result<Booted, BootError>>,
) -> Result<()> {
    for frame in out.frames() {
        link.send(frame)?;
    }
    if let Some(r) = out.result {
        *result = Some(r);
    }
    Ok(())
}

fn log_booted(b: &Booted, plan: &NodePlan) {
    let or_dash = |v: Option<u32>| v.map_or("-".to_string(), |v| format!("{v:#010x}"));
    info!(
        node = %b.node,
        arrival = ?b.arrival,
        device_type = format_args!("{:#010x}", b.device_type),
        vendor_id = format_args!("{:#010x}", b.identity.vendor_id),
        product_code = %or_dash(b.identity.product_code),
        revision = %or_dash(b.identity.revision),
        serial_number = %or_dash(b.identity.serial_number),
        written = b.written,
        "CANopen {} configured and started",
        plan.role.key()
    );
}

/// servod's NMT master for one run: the nodes booted, the watcher, the
/// shutdown.
pub struct Master {
    iface: String,
    config: CanopenConfig,
    plans: Vec<NodePlan>,
    watch: Option<Watch>,
}

impl Master {
    /// With `[canopen] manage = true`: boots and configures every node on
    /// `iface`, before the loop's first SYNC; `None` when not managing.
    /// Fails naming each node that may not be used and why.
    pub fn boot(iface: &str, config: &CanopenConfig, nodes: &NodeIds) -> Result<Option<Master>> {
        if !config.manage {
            return Ok(None);
        }
        let plans = config.plans(nodes.valve(), nodes.sensor())?;
        boot(iface, config, &plans)?;
        Ok(Some(Master {
            iface: iface.to_owned(),
            config: config.clone(),
            plans,
            watch: None,
        }))
    }

    /// Starts watching the nodes while the loop runs with `shared`.
    pub fn watch(&mut self, shared: Arc<Shared>) -> Result<()> {
        self.watch = Some(Watch::start(
            &self.iface,
            &self.config,
            &self.plans,
            shared,
        )?);
        Ok(())
    }

    /// After the loop stopped (the ramp-down done): stops watching and
    /// sends each node's NMT command of the shutdown.
    pub fn finish(self) -> Result<()> {
        if let Some(w) = self.watch {
            w.stop()?;
        }
        shutdown(&self.iface, &self.plans)
    }
}

/// Boots and configures every node of `plans` on `iface`.
fn boot(iface: &str, config: &CanopenConfig, plans: &[NodePlan]) -> Result<()> {
    let mut link = Link::open(iface)?;
    let configs: Vec<NodeConfig<'_>> = plans
        .iter()
        .map(|p| p.boot_config(config.sdo_timeout_ms))
        .collect();
    info!(
        iface,
        nodes = plans.len(),
        "CANopen: waiting for the nodes' boot-up or heartbeat"
    );
    let results = run_boot(&mut link, &configs, &mut |_, _| {}, None, None)?;
    let mut failed = Vec::new();
    for (result, plan) in results.iter().zip(plans) {
        match result {
            Ok(b) => log_booted(b, plan),
            Err(e) => failed.push(format!("{} ({}): {e}", plan.role.key(), plan.node)),
        }
    }
    if !failed.is_empty() {
        // Those that were started go back to their shutdown state.
        let started: Vec<NodePlan> = results
            .iter()
            .zip(plans)
            .filter(|(r, _)| r.is_ok())
            .map(|(_, p)| p.clone())
            .collect();
        if let Err(e) = shutdown(iface, &started) {
            warn!("CANopen: {e:#}");
        }
        bail!(
            "CANopen boot on {iface} failed; the loop does not start:\n  {}",
            failed.join("\n  ")
        );
    }
    Ok(())
}

/// The watcher thread while the loop runs.
struct Watch {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<()>,
}

impl Watch {
    /// Starts watching the nodes' heartbeats on `iface`; faults and
    /// pending re-configurations go to the loop through `shared`.
    fn start(
        iface: &str,
        config: &CanopenConfig,
        plans: &[NodePlan],
        shared: Arc<Shared>,
    ) -> Result<Watch> {
        let link = Link::open(iface)?;
        // Heartbeats and SDO answers of our nodes only, not the PDOs.
        let ids: Vec<u16> = plans
            .iter()
            .flat_map(|p| {
                [
                    p.node.cob_id(function_code::HEARTBEAT),
                    p.node.cob_id(function_code::SDO_TX),
                ]
            })
            .collect();
        link.only(&ids)?;
        let mut consumer = Consumer::<2>::new();
        for p in plans {
            consumer
                .watch(p.node, p.settings.heartbeat_timeout_ms)
                .with_context(|| format!("canopen.{}.heartbeat_timeout_ms", p.role.key()))?;
        }
        let ids: Vec<u8> = plans.iter().map(|p| p.node.get()).collect();
        let stop = Arc::new(AtomicBool::new(false));
        let mut watcher = Watcher {
            link,
            consumer,
            health: BusHealth::new(PolicyConfig::DEFAULT, &ids),
            plans: plans.to_vec(),
            sdo_timeout_ms: config.sdo_timeout_ms,
            shared,
            stop: stop.clone(),
            late: HashMap::new(),
        };
        let thread = std::thread::Builder::new()
            .name("servod-canopen".into())
            .spawn(move || watcher.run())
            .context("starting the CANopen watcher thread")?;
        Ok(Watch { stop, thread })
    }

    /// Stops the watcher.
    fn stop(self) -> Result<()> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .join()
            .map_err(|_| anyhow!("the CANopen watcher thread panicked"))
    }
}

struct Watcher {
    link: Link,
    consumer: Consumer<2>,
    health: BusHealth,
    plans: Vec<NodePlan>,
    sdo_timeout_ms: u64,
    shared: Arc<Shared>,
    stop: Arc<AtomicBool>,
    /// Per node id: the object whose request timed out in the last
    /// attempt (see `run_boot`).
    late: HashMap<u8, ObjectAddress>,
}

impl Watcher {
    fn run(&mut self) {
        while !self.stop.load(Ordering::Relaxed) {
            let now = self.link.now();
            let deadline = self
                .consumer
                .poll_timeout()
                .map_or(now + WATCH_TICK, |t| t.min(now + WATCH_TICK));
            match self.link.recv_until(deadline) {
                Ok(Some(Received::Frame(frame))) => {
                    self.shared.node_heartbeats.heard(frame.id());
                    if let Some(event) = self.consumer.on_frame(self.link.now(), &frame) {
                        self.on_event(event);
                    }
                }
                Ok(_) => {}
                Err(e) => {
                    error!("CANopen watcher: {e:#}");
                    std::thread::sleep(WATCH_TICK);
                }
            }
            while let Some(event) = self.consumer.poll(self.link.now()) {
                self.on_event(event);
            }
            if self.shared.reboot_nodes.load(Ordering::Acquire) {
                // Bus-on after a bus off (the supervisor's bus watch):
                // every node through the boot sequence again.
                let _ = self
                    .health
                    .on_input(Phase::Running, Input::Bus(BusEvent::Restarted));
                self.shared.nodes_pending.store(true, Ordering::Release);
                self.shared.reboot_nodes.store(false, Ordering::Release);
            }
            let pending: Vec<NodePlan> = self
                .plans
                .iter()
                .filter(|p| self.health.needs_configuration(p.node.get()))
                .cloned()
                .collect();
            for plan in pending {
                if self.stop.load(Ordering::Relaxed) {
                    return;
                }
                self.reconfigure(&plan);
            }
        }
    }

    fn on_event(&mut self, event: HeartbeatEvent) {
        let role = |node: u8| {
            self.plans
                .iter()
                .find(|p| p.node.get() == node)
                .map_or("node", |p| p.role.key())
        };
        let input = match event {
            HeartbeatEvent::BootUp { node } => Input::NodeBootUp { node: node.get() },
            HeartbeatEvent::Lost { node, last, .. } => {
                warn!(node = %node, last = last.name(), "CANopen: heartbeat lost");
                Input::HeartbeatLost { node: node.get() }
            }
            HeartbeatEvent::Changed { node, from, to } => {
                warn!(node = %node, "CANopen: node went from {} to {}", from.name(), to.name());
                return;
            }
            HeartbeatEvent::Malformed { node, byte, len } => {
                warn!(node = %node, ?byte, len, "CANopen: malformed heartbeat");
                return;
            }
            HeartbeatEvent::Seen { .. } => return,
        };
        let slot = usize::from(matches!(input, Input::HeartbeatLost { .. }));
        self.shared.node_events[slot].fetch_add(1, Ordering::Relaxed);
        let reaction = self.health.on_input(Phase::Running, input);
        if let Some(fault) = reaction.fault {
            self.shared
                .node_fault
                .store(fault.code().0, Ordering::Release);
            let who = match input {
                Input::NodeBootUp { node } | Input::HeartbeatLost { node } => role(node),
                _ => "bus",
            };
            error!(
                "CANopen: {who}: {fault}; the loop faults (EMCY {:#06x}) and it is re-configured",
                fault.code().0
            );
        }
        if reaction.reconfigure_node.is_some() {
            self.shared.nodes_pending.store(true, Ordering::Release);
        }
    }

    /// The boot sequence for one node again; the heartbeats of the others
    /// are watched meanwhile.
    fn reconfigure(&mut self, plan: &NodePlan) {
        info!(node = %plan.node, "CANopen: re-configuring the {}", plan.role.key());
        let mut seen = Vec::new();
        let config = plan.boot_config(self.sdo_timeout_ms);
        let consumer = &mut self.consumer;
        let result = run_boot(
            &mut self.link,
            &[config],
            &mut |now, frame| {
                seen.extend(consumer.on_frame(now, frame));
            },
            Some(&self.stop),
            self.late.remove(&plan.node.get()),
        );
        for event in seen {
            // Its own boot-up is the boot sequence's business.
            if event != (HeartbeatEvent::BootUp { node: plan.node }) {
                self.on_event(event);
            }
        }
        match result.map(|r| r.into_iter().next()) {
            Ok(Some(Ok(b))) => {
                log_booted(&b, plan);
                let _ = self
                    .health
                    .on_input(Phase::Running, Input::NodeConfigured { node: b.node.get() });
                let pending = self
                    .plans
                    .iter()
                    .any(|p| self.health.needs_configuration(p.node.get()));
                self.shared.nodes_pending.store(pending, Ordering::Release);
                if !pending {
                    info!("CANopen: every node configured; the loop may go active after a reset");
                }
            }
            Ok(Some(Err(e))) => {
                if let BootError::Sdo(sdo) = e {
                    if sdo.abort == SdoAbort::Timeout && sdo.by == Side::Client {
                        // A slow device may still answer it, after listen().
                        self.late.insert(plan.node.get(), sdo.address);
                    }
                }
                error!("CANopen: {e}; the loop stays in init, trying again");
                self.listen();
            }
            Ok(None) => {}
            Err(e) => {
                error!("CANopen: re-configuring node {}: {e:#}", plan.node);
                self.listen();
            }
        }
    }

    /// Before trying again: late answers to the failed attempt come and go
    /// (one SDO timeout), while the heartbeats are watched.
    fn listen(&mut self) {
        let deadline = self.link.now() + Duration::from_millis(self.sdo_timeout_ms);
        while let Ok(Some(received)) = self.link.recv_until(deadline) {
            if let Received::Frame(frame) = received {
                if let Some(event) = self.consumer.on_frame(self.link.now(), &frame) {
                    self.on_event(event);
                }
            }
        }
    }
}

/// After the ramp-down: each node to its configured NMT state.
fn shutdown(iface: &str, plans: &[NodePlan]) -> Result<()> {
    let link = Link::open(iface)?;
    for p in plans {
        let command = match p.settings.on_shutdown {
            OnShutdown::Operational => continue,
            OnShutdown::Stopped => NmtCommand::Stop,
            OnShutdown::PreOperational => NmtCommand::EnterPreOperational,
        };
        let frame = NmtFrame {
            command,
            target: NmtTarget::Node(p.node),
        }
        .emit();
        link.send(&frame)
            .with_context(|| format!("NMT to node {}", p.node))?;
        info!(node = %p.node, "CANopen: {} left {}", p.role.key(), p.settings.on_shutdown.name());
    }
    Ok(())
}
