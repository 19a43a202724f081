//! The iceoryx2 0.10 transport.
//!
//! Each link is a pub-sub service with payload `[u8]` (the frame's postcard bytes) and a
//! `u64` user header (the sender's `CLOCK_MONOTONIC` in ns, for latency figures), paired with
//! an event service of the **same name** for wake-ups. A receiving endpoint attaches every
//! link's listener to one `WaitSet` and blocks in it: no busy loop anywhere.
//!
//! QoS is explicit ([`LinkQos`], sized by [`SwarmQos`] from the team size): every limit is
//! per service and the defaults (2 publishers, 8 subscribers, buffer 2) are far too small.
//! Services are lossy (`enable_safe_overflow(true)`): a dead or stalled receiver never blocks
//! a sender. The protocol keeps every buffer below its size in normal operation (lockstep
//! round trips, the coordinator's acks), so nothing is overwritten unless a process is stuck.
//!
//! Isolation: every run uses its own `config.global.prefix` ([`make_config`]), built on
//! `Config::default()` so no config file is read; two swarms never see each other.
//!
//! Signals: this module never lets iceoryx2 install signal handlers
//! ([`SignalHandlingMode::Disabled`]); [`super::supervise::install_stop_handler`] owns
//! SIGINT/SIGTERM, and [`IoxTransport::wait`] reports [`Wake::Stop`] once it fired.

use std::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::port::{DegradationAction, DegradationCause, DegradationInfo};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use iceoryx2::waitset::WaitSetRunResult;

use super::memory::LinkRole;
use super::supervise::{self, clock_monotonic_ns, stop_requested};
use super::{LinkId, Received, Transport, Wake};

pub type Svc = ipc::Service;
type PubSub = publish_subscribe::PortFactory<Svc, [u8], u64>;
type Events = event::PortFactory<Svc>;

/// Event id emitted to every listener of a link when a dead node's ports are cleaned up.
/// Event ids are kept small (`event_id_max_value`): a listener's `try_wait` scans a bitset of
/// every possible id, and the default range of 256 ids made that scan a visible share of an
/// agent's CPU time.
pub const DEAD_NODE_EVENT: usize = 3;
const EVENT_ID_MAX: usize = 7;

#[derive(Debug, thiserror::Error)]
pub enum IoxError {
    #[error("iceoryx2: {what}: {detail}")]
    Iox { what: String, detail: String },
    #[error("frame of {len} bytes exceeds link `{link}`'s {max}-byte slots")]
    TooLarge {
        link: String,
        len: usize,
        max: usize,
    },
    #[error("no link {0}")]
    NoLink(usize),
    #[error("link `{0}` is receive-only on this endpoint")]
    ReceiveOnly(String),
    /// A port could not connect to a peer's port because this process has no file
    /// descriptor left (iceoryx2 itself says only that the connection failed).
    #[error("iceoryx2: {what}: a connection to a peer failed: {note}")]
    OutOfFiles { what: String, note: String },
}

/// What a port does when it cannot connect to a peer's port: out of file descriptors, it
/// fails the send or receive that tried (so the process stops and says why) instead of
/// running on without that peer, which a swarm's start would only notice as a time-out.
/// Otherwise (a peer that died while connecting) it warns and goes on, as iceoryx2 does.
fn degradation(_: DegradationCause, _: &DegradationInfo) -> DegradationAction {
    match supervise::out_of_files_note() {
        Some(_) => DegradationAction::DegradeAndFail,
        None => DegradationAction::Warn,
    }
}

/// A send's or receive's error, naming the file-descriptor limit when that is the cause.
fn io_failure<E: std::fmt::Debug>(what: impl FnOnce() -> String) -> impl FnOnce(E) -> IoxError {
    move |e| {
        let what = what();
        match supervise::out_of_files_note() {
            Some(note) => IoxError::OutOfFiles { what, note },
            None => IoxError::Iox {
                what,
                detail: format!("{e:?}"),
            },
        }
    }
}

/// Like [`iox`], formatting the context only when there is an error (hot paths).
fn iox_lazy<E: std::fmt::Debug>(what: impl FnOnce() -> String) -> impl FnOnce(E) -> IoxError {
    move |e| IoxError::Iox {
        what: what(),
        detail: format!("{e:?}"),
    }
}

fn iox<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> IoxError {
    move |e| IoxError::Iox {
        what: what.into(),
        detail: format!("{e:?}"),
    }
}

/// Where iceoryx2's shared memory lives (a tmpfs on Linux).
const SHM_DIR: &str = "/dev/shm";

/// The folder of iceoryx2's service and node files (every run's, told apart by its prefix).
/// iceoryx2 puts it in the system temp directory by default and creates, and syncs, a few
/// files there per service and port: with `/tmp` on a disk that was a large share of a
/// launch's start-up (two thousand services and their ports for a thousand agents, each file
/// created on ext4 and `fsync`ed). On the shared-memory tmpfs it costs next to nothing.
pub const ROOT_PATH: &str = "/dev/shm/swarmrank-iceoryx2/";

/// Compiled-in defaults (no config file is read) with a per-run prefix, and the service
/// files on tmpfs ([`ROOT_PATH`], when `/dev/shm` exists).
///
/// iceoryx2's automatic dead-node cleanup (on node creation, service open and node drop) is
/// switched off: with nine processes creating nodes at once, one process's cleanup met
/// another's half-created node (iceoryx2 then falls back to the global config and warns; see
/// upstream #1880 for the race). The coordinator cleans explicitly instead, when no child is
/// being created: before spawning, right after reaping a dead child, and at the end.
pub fn make_config(prefix: &str) -> Result<Config, IoxError> {
    let mut cfg = Config::default();
    cfg.global.prefix =
        FileName::new(prefix.as_bytes()).map_err(iox_lazy(|| format!("prefix `{prefix}`")))?;
    if std::path::Path::new(SHM_DIR).is_dir() {
        let root = Path::new(ROOT_PATH.as_bytes())
            .map_err(iox_lazy(|| format!("root path `{ROOT_PATH}`")))?;
        cfg.global.set_root_path(&root);
    }
    cfg.global.node.cleanup_dead_nodes_on_creation = false;
    cfg.global.node.cleanup_dead_nodes_on_destruction = false;
    cfg.global.service.cleanup_dead_nodes_on_open = false;
    Ok(cfg)
}

/// Sets the prefix's iceoryx2 management segment (`/dev/shm/<prefix>…global_mgmt`) to 0600.
///
/// iceoryx2 0.10 creates that segment — the domain's node counter, from which node ids are
/// made — with mode 0666, hard-coded: `GlobalManagementSegment::open_or_create` asks its
/// dynamic storage for global access, and no configuration key changes it (every other
/// file of a prefix is 0600). Every process of a swarm runs as one user, so each node's
/// process narrows it right after creating its node: another local user can then neither
/// read nor reset the counter (which would make node ids repeat). A file this user does
/// not own is left alone (chmod would fail anyway).
fn narrow_management_file(prefix: &str) {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    // SAFETY: geteuid has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    for name in supervise::shm_files(prefix) {
        if !supervise::is_management_file(&name) {
            continue;
        }
        let path = std::path::Path::new("/dev/shm").join(&name);
        let Ok(meta) = std::fs::metadata(&path) else {
            continue;
        };
        if meta.uid() == me && meta.permissions().mode() & 0o077 != 0 {
            let narrowed = std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600));
            if let Err(e) = narrowed {
                tracing::debug!("chmod 600 {}: {e}", path.display());
            }
        }
    }
}

/// [`make_config`] for a process of a swarm of `agents`: each subscriber keeps the unread
/// samples of as many publishers that disconnected as the swarm has
/// (`subscriber_expired_connection_buffer`; iceoryx2's default is 128). At the end of a run
/// every agent exits once the world read its account or after a bounded wait; with more
/// than 128 gone before the world read them, iceoryx2 discarded the rest ("Expired
/// connection buffer exceeded"): 440 of 1 024 final accounts and tables were lost on a
/// loaded machine.
pub fn make_swarm_config(prefix: &str, agents: usize) -> Result<Config, IoxError> {
    let mut cfg = make_config(prefix)?;
    let ps = &mut cfg.defaults.publish_subscribe;
    ps.subscriber_expired_connection_buffer = ps
        .subscriber_expired_connection_buffer
        .max(agents + SwarmQos::SPARE);
    Ok(cfg)
}

/// Limits of one link's services.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinkQos {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
    /// Samples a subscriber holds per publisher connection before the oldest is overwritten.
    pub buffer: usize,
    /// Largest frame in bytes (publishers pre-allocate slots of this size: static allocation,
    /// since growing slices can lose the last samples at shutdown).
    pub max_frame: usize,
}

/// Every link of a swarm of `agents` agents on a graph of `nodes` nodes.
///
/// Slots are N + spare: `SPARE` extra publishers/subscribers/nodes per service leave room for
/// a respawned process whose dead predecessor is not cleaned yet, and for diagnostics
/// (`iox2`, a test's rogue publisher).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SwarmQos {
    /// world → agent i (one service per agent).
    pub down: LinkQos,
    /// agents → world.
    pub up: LinkQos,
    /// agents ↔ agents (realtime).
    pub gbp: LinkQos,
    /// world → coordinator.
    pub report: LinkQos,
    /// coordinator → world.
    pub control: LinkQos,
}

impl SwarmQos {
    pub const SPARE: usize = 2;

    /// `report_window`: how many step records the world may send ahead of the coordinator's
    /// ack; the report buffer holds it with room to spare.
    pub fn for_swarm(agents: usize, nodes: usize, report_window: usize) -> SwarmQos {
        use swarmrank_agent::wire::MAX_MESSAGE_BYTES;
        let s = Self::SPARE;
        // world + coordinator + agents, plus spare.
        let nodes_all = agents + 2 + s;
        let telemetry = crate::frames::telemetry_bound(nodes, agents);
        // A step batch holds at most two envelopes per agent (visit + stats).
        let batch = agents * 2 * (MAX_MESSAGE_BYTES + 8) + 256;
        let reply = 2 * (MAX_MESSAGE_BYTES + 8) + telemetry + 256;
        let record = agents * (telemetry + 64) + agents * 64 + 256;
        // At the stop an agent sends its whole table (team × nodes counts, in chunks) and its
        // final account at once; the overflow policy drops the oldest, so the queue holds
        // them all (from 512 agents on broughton a table is more than 32 chunks).
        let table_frames = (agents * nodes).div_ceil(crate::table_chunks::chunk_len(nodes)) + 8;
        SwarmQos {
            // One frame per step, answered before the next: 16 is ample.
            down: LinkQos {
                max_publishers: 1 + s,
                max_subscribers: 1 + s,
                max_nodes: 2 + 2 * s,
                buffer: 16,
                max_frame: batch,
            },
            // At most one reply (+ one telemetry frame in realtime) per agent per step; the
            // table at the stop.
            up: LinkQos {
                max_publishers: agents + s,
                max_subscribers: 1 + s,
                max_nodes: nodes_all,
                buffer: table_frames.max(32),
                max_frame: reply,
            },
            // Realtime: two envelopes per arrival; peers drain at every wake-up.
            gbp: LinkQos {
                max_publishers: agents + s,
                max_subscribers: agents + s,
                max_nodes: nodes_all,
                buffer: 64,
                max_frame: MAX_MESSAGE_BYTES + 8,
            },
            report: LinkQos {
                max_publishers: 1 + s,
                max_subscribers: 1 + s,
                max_nodes: 2 + 2 * s,
                // The records in flight, then every agent's forwarded table and final account.
                buffer: report_window + report_window / 2 + 2 * agents + 8,
                max_frame: record,
            },
            control: LinkQos {
                max_publishers: 1 + s,
                max_subscribers: 1 + s,
                max_nodes: 2 + 2 * s,
                buffer: 64,
                max_frame: 256,
            },
        }
    }
}

/// Service names of a swarm (the prefix isolates swarms; names are fixed).
pub mod names {
    pub fn down(agent: usize) -> String {
        format!("swarmrank/down/{agent}")
    }
    pub const UP: &str = "swarmrank/up";
    pub const GBP: &str = "swarmrank/gbp";
    pub const REPORT: &str = "swarmrank/report";
    pub const CONTROL: &str = "swarmrank/control";
}

struct IoxLink {
    name: String,
    qos: LinkQos,
    publisher: Option<iceoryx2::port::publisher::Publisher<Svc, [u8], u64>>,
    notifier: Option<iceoryx2::port::notifier::Notifier<Svc>>,
    subscriber: Option<iceoryx2::port::subscriber::Subscriber<Svc, [u8], u64>>,
    listener: Option<iceoryx2::port::listener::Listener<Svc>>,
    _services: (PubSub, Events),
}

/// One process's iceoryx2 node and ports. [`IoxEndpoint::transport`] borrows it to wait.
pub struct IoxEndpoint {
    node: Node<Svc>,
    links: Vec<IoxLink>,
    waitset: WaitSet<Svc>,
}

impl IoxEndpoint {
    /// A node named `name` (not unique; for `iox2 node list`) in `cfg`'s domain.
    pub fn new(cfg: &Config, name: &str) -> Result<IoxEndpoint, IoxError> {
        let node = NodeBuilder::new()
            .name(&NodeName::new(name).map_err(iox_lazy(|| format!("node name `{name}`")))?)
            .config(cfg)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(iox("creating the node"))?;
        narrow_management_file(&String::from_utf8_lossy(cfg.global.prefix.as_bytes()));
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(iox("creating the waitset"))?;
        Ok(IoxEndpoint {
            node,
            links: Vec::new(),
            waitset,
        })
    }

    pub fn node(&self) -> &Node<Svc> {
        &self.node
    }

    /// Opens (or creates) the services of link `name` with `qos` and the ports for `role`.
    /// Transient failures while a dead node's leftovers are cleaned concurrently are retried.
    pub fn add_link(
        &mut self,
        name: &str,
        role: LinkRole,
        qos: &LinkQos,
    ) -> Result<LinkId, IoxError> {
        let mut attempt = 0;
        loop {
            match self.try_add_link(name, role, qos) {
                Ok(id) => return Ok(id),
                Err(e) if attempt < 20 => {
                    attempt += 1;
                    tracing::debug!("opening `{name}` (attempt {attempt}): {e}");
                    let _ = self.node.try_cleanup_dead_nodes();
                    std::thread::sleep(Duration::from_millis(10));
                }
                Err(e) => return Err(e),
            }
        }
    }

    fn try_add_link(
        &mut self,
        name: &str,
        role: LinkRole,
        qos: &LinkQos,
    ) -> Result<LinkId, IoxError> {
        let sname =
            ServiceName::new(name).map_err(iox_lazy(|| format!("service name `{name}`")))?;
        let ps = self
            .node
            .service_builder(&sname)
            .publish_subscribe::<[u8]>()
            .user_header::<u64>()
            .max_publishers(qos.max_publishers)
            .max_subscribers(qos.max_subscribers)
            .max_nodes(qos.max_nodes)
            .subscriber_max_buffer_size(qos.buffer)
            .subscriber_max_borrowed_samples(2)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(iox_lazy(|| format!("opening pub-sub `{name}`")))?;
        let ev = self
            .node
            .service_builder(&sname)
            .event()
            .max_notifiers(qos.max_publishers)
            .max_listeners(qos.max_subscribers)
            .max_nodes(qos.max_nodes)
            .event_id_max_value(EVENT_ID_MAX)
            .notifier_dead_event(EventId::new(DEAD_NODE_EVENT))
            .open_or_create()
            .map_err(iox_lazy(|| format!("opening event `{name}`")))?;
        let (publisher, notifier) = if role.sends() {
            let p = ps
                .publisher_builder()
                .initial_max_slice_len(qos.max_frame)
                .allocation_strategy(AllocationStrategy::Static)
                .max_loaned_samples(2)
                .set_degradation_handler(degradation)
                .create()
                .map_err(iox_lazy(|| format!("publisher on `{name}`")))?;
            let n = ev
                .notifier_builder()
                .create()
                .map_err(iox_lazy(|| format!("notifier on `{name}`")))?;
            (Some(p), Some(n))
        } else {
            (None, None)
        };
        let (subscriber, listener) = if role.receives() {
            let s = ps
                .subscriber_builder()
                .buffer_size(qos.buffer)
                .set_degradation_handler(degradation)
                .create()
                .map_err(iox_lazy(|| format!("subscriber on `{name}`")))?;
            let l = ev
                .listener_builder()
                .create()
                .map_err(iox_lazy(|| format!("listener on `{name}`")))?;
            (Some(s), Some(l))
        } else {
            (None, None)
        };
        self.links.push(IoxLink {
            name: name.to_string(),
            qos: *qos,
            publisher,
            notifier,
            subscriber,
            listener,
            _services: (ps, ev),
        });
        Ok(LinkId(self.links.len() - 1))
    }

    /// Number of publishers currently connected to link `link`'s service (for start-up checks).
    pub fn publishers(&self, link: LinkId) -> Result<usize, IoxError> {
        let l = self.links.get(link.0).ok_or(IoxError::NoLink(link.0))?;
        Ok(l._services.0.dynamic_config().number_of_publishers())
    }

    /// The transport over these ports: attaches every listener to the waitset.
    pub fn transport(&self) -> Result<IoxTransport<'_>, IoxError> {
        let mut guards = Vec::new();
        for (i, l) in self.links.iter().enumerate() {
            if let Some(listener) = &l.listener {
                let g = self
                    .waitset
                    .attach_notification(listener)
                    .map_err(iox_lazy(|| format!("attaching `{}`", l.name)))?;
                guards.push((i, g));
            }
        }
        Ok(IoxTransport {
            ep: self,
            guards,
            stopped: false,
        })
    }
}

/// [`Transport`] over an [`IoxEndpoint`]'s ports.
pub struct IoxTransport<'a> {
    ep: &'a IoxEndpoint,
    guards: Vec<(usize, WaitSetGuard<'a, 'a, Svc>)>,
    stopped: bool,
}

impl IoxTransport<'_> {
    pub fn node(&self) -> &Node<Svc> {
        &self.ep.node
    }

    fn link(&self, link: LinkId) -> Result<&IoxLink, IoxError> {
        self.ep.links.get(link.0).ok_or(IoxError::NoLink(link.0))
    }
}

impl Transport for IoxTransport<'_> {
    type Error = IoxError;

    fn send(&mut self, link: LinkId, bytes: &[u8], wake: bool) -> Result<(), IoxError> {
        let l = self.link(link)?;
        let Some(p) = &l.publisher else {
            return Err(IoxError::ReceiveOnly(l.name.clone()));
        };
        if bytes.len() > l.qos.max_frame {
            return Err(IoxError::TooLarge {
                link: l.name.clone(),
                len: bytes.len(),
                max: l.qos.max_frame,
            });
        }
        let mut sample = p
            .loan_slice_uninit(bytes.len())
            .map_err(iox_lazy(|| format!("loan on `{}`", l.name)))?;
        *sample.user_header_mut() = clock_monotonic_ns();
        sample
            .write_from_slice(bytes)
            .send()
            .map_err(io_failure(|| format!("send on `{}`", l.name)))?;
        if wake && let Some(n) = &l.notifier {
            n.notify()
                .map_err(iox_lazy(|| format!("notify on `{}`", l.name)))?;
        }
        Ok(())
    }

    fn wake(&mut self, link: LinkId) -> Result<(), IoxError> {
        let l = self.link(link)?;
        if let Some(n) = &l.notifier {
            n.notify()
                .map_err(iox_lazy(|| format!("notify on `{}`", l.name)))?;
        }
        Ok(())
    }

    fn receive(&mut self, f: &mut dyn FnMut(Received<'_>)) -> Result<usize, IoxError> {
        let mut count = 0;
        for (i, l) in self.ep.links.iter().enumerate() {
            let Some(sub) = &l.subscriber else { continue };
            // At most what the queues can hold: senders that never pause (a thousand agents
            // repeating their hello) must not keep one call draining for ever.
            let cap = l.qos.max_publishers.max(1) * l.qos.buffer.max(1);
            let mut taken = 0;
            while taken < cap
                && let Some(sample) = sub
                    .receive()
                    .map_err(io_failure(|| format!("receive on `{}`", l.name)))?
            {
                taken += 1;
                count += 1;
                f(Received {
                    link: LinkId(i),
                    bytes: sample.payload(),
                    sent_at_ns: *sample.user_header(),
                });
            }
        }
        Ok(count)
    }

    fn wait(&mut self, timeout: Duration) -> Result<Wake, IoxError> {
        if self.stopped || stop_requested() {
            self.stopped = true;
            return Ok(Wake::Stop);
        }
        let mut woke = false;
        let ep = self.ep;
        let guards = &self.guards;
        let res = ep
            .waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    for (i, g) in guards {
                        if id.has_event_from(g)
                            && let Some(l) = &ep.links[*i].listener
                        {
                            // Consume the events, or the waitset fires again at once.
                            let _ = l.try_wait(|_| {});
                            woke = true;
                        }
                    }
                    CallbackProgression::Continue
                },
                timeout,
            )
            .map_err(iox("waiting"))?;
        if stop_requested() {
            self.stopped = true;
            return Ok(Wake::Stop);
        }
        Ok(match res {
            WaitSetRunResult::TerminationRequest | WaitSetRunResult::StopRequest => {
                self.stopped = true;
                Wake::Stop
            }
            // Some other signal interrupted epoll: let the caller look around.
            WaitSetRunResult::Interrupt => Wake::Activity,
            WaitSetRunResult::AllEventsHandled if woke => Wake::Activity,
            WaitSetRunResult::AllEventsHandled => Wake::Timeout,
        })
    }
}

/// What [`cleanup_dead_nodes`] found and did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NodeCensus {
    pub alive: usize,
    pub dead: usize,
    pub cleaned: usize,
}

/// Lists the nodes of `cfg`'s domain and removes the stale resources of dead ones.
pub fn cleanup_dead_nodes(cfg: &Config) -> Result<NodeCensus, IoxError> {
    let mut census = NodeCensus::default();
    Node::<Svc>::list(cfg, |state| {
        match state {
            NodeState::Alive(_) => census.alive += 1,
            NodeState::Dead(view) => {
                census.dead += 1;
                let name = view
                    .details()
                    .as_ref()
                    .map(|d| d.name().as_str().to_string());
                match view.try_remove_stale_resources() {
                    Ok(()) => census.cleaned += 1,
                    Err(e) => tracing::debug!("stale node {name:?} not cleaned: {e:?}"),
                }
            }
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(iox("listing nodes"))?;
    Ok(census)
}

/// `(alive, dead)` node counts of `cfg`'s domain, with the process id of every alive node.
pub fn node_pids(cfg: &Config) -> Result<(Vec<u32>, usize), IoxError> {
    let mut alive = Vec::new();
    let mut dead = 0;
    Node::<Svc>::list(cfg, |state| {
        match state {
            NodeState::Alive(v) => {
                if let Some(d) = v.details() {
                    alive.push(d.process_id().value() as u32);
                }
            }
            NodeState::Dead(_) => dead += 1,
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
        }
        CallbackProgression::Continue
    })
    .map_err(iox("listing nodes"))?;
    Ok((alive, dead))
}

/// iceoryx2 logs at `Warn` unless `IOX2_LOG_LEVEL` says otherwise.
pub fn quiet_logs() {
    set_log_level_from_env_or(LogLevel::Warn);
}

/// Raises iceoryx2's log threshold to `Error` while `f` runs (e.g. while sweeping another
/// launch's leftovers, where iceoryx2 warns about every half-registered dead node).
pub fn with_errors_only<R>(f: impl FnOnce() -> R) -> R {
    set_log_level(LogLevel::Error);
    let r = f();
    quiet_logs();
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The prefix's management segment, which iceoryx2 creates with mode 0666, is owner-only
    /// once a node of the prefix exists; so is every other file of the prefix.
    #[test]
    fn no_shared_memory_file_of_a_prefix_is_readable_by_others() {
        use std::os::unix::fs::PermissionsExt;
        let prefix = format!("srmgmt_{}_", std::process::id());
        let cfg = make_config(&prefix).expect("config");
        let ep = IoxEndpoint::new(&cfg, "mgmt").expect("node");
        let files = supervise::shm_files(&prefix);
        assert!(
            files.iter().any(|f| supervise::is_management_file(f)),
            "no management segment among {files:?}"
        );
        let modes: Vec<(String, u32)> = files
            .iter()
            .filter_map(|f| {
                let meta = std::fs::metadata(std::path::Path::new("/dev/shm").join(f)).ok()?;
                Some((f.clone(), meta.permissions().mode() & 0o777))
            })
            .collect();
        drop(ep);
        supervise::remove_shm_files(&prefix);
        for (f, mode) in modes {
            assert_eq!(mode & 0o077, 0, "{f} is {mode:o}");
        }
    }
}
