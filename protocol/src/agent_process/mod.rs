//! The agent process's loop (it owns the frame handling of `swarmrank-agent`): a thin shell
//! that turns frames into calls of the sans-IO
//! [`Agent`] and its results back into frames. Generic over [`Transport`], so the same loop
//! runs over iceoryx2 in `swarmrank-agent` and over in-process queues in tests.
//!
//! Per `Step` frame it does exactly what the in-process runner does for one agent, through
//! the same [`AgentHost`]: feed every relayed envelope in order, then the visit (start or
//! arrival), and answer with the next target, the new envelopes and the resulting telemetry.
//!
//! With a [`Journal`] the robot's own measurements survive the process: the host journals
//! before acting, replays the journal on restart and de-duplicates re-sent visits (see
//! [`swarmrank_agent::machine::host`]).

use std::borrow::Cow;
use std::time::Duration;

use crate::frames::{
    Bytes, FromAgent, LatencySummary, ProcessStats, TelemetryRef, ToAgent, Visit, decode_frame,
    encode_frame,
};
use crate::table_chunks::{chunk_len, chunks};
use crate::transport::{LinkId, Received, Transport, Wake, monotonic_ns};
use swarmrank_agent::journal::{Journal, JournalRecord};
use swarmrank_agent::machine::{Agent, AgentHost, EstimatorKind, MeasurementLog};
use swarmrank_agent::wire::{Envelope, encode};

/// The longest pause between two hellos before the world answered.
const HELLO_BACKOFF_MAX: Duration = Duration::from_secs(1);

/// How long an agent waits, after its final account, for the world's [`ToAgent::Release`]
/// (a driver that never sends one costs this much at the end).
pub const RELEASE_TIMEOUT: Duration = Duration::from_secs(2);

/// What the shell does to the frames of the peers' `gbp` link besides sending and
/// delivering them: nothing in simulation (and on rovers whose peers file says `[signing]
/// enabled = false`); on rovers, `provenance::Provenance`'s signatures (feature `zenoh`).
pub trait PeerSeal: Send {
    /// The frame to send for `env`, encoded as `bytes`.
    fn seal(&mut self, env: &Envelope, bytes: &[u8]) -> Vec<u8>;
    /// The envelope bytes to deliver from a received `frame`; `None` drops it (counted by
    /// the implementation).
    fn open<'a>(&mut self, frame: &'a [u8]) -> Option<Cow<'a, [u8]>>;
}

/// The links the shell uses.
#[derive(Debug, Clone, Copy)]
pub struct ShellLinks {
    /// From the world (receive).
    pub down: LinkId,
    /// To the world (send).
    pub up: LinkId,
    /// Realtime only: the agents' broadcast bus (send and receive).
    pub gbp: Option<LinkId>,
}

#[derive(Debug, Clone, Copy)]
pub struct ShellOptions {
    pub run_id: u64,
    /// Longest single wait before the shell checks on its parent (and, until the world has
    /// spoken, re-sends its hello).
    pub poll: Duration,
}

/// Why the shell returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShellExit {
    /// The world said stop.
    Stopped,
    /// SIGINT/SIGTERM (or the transport's stop request).
    Signal,
    /// The liveness check failed (parent process gone).
    ParentGone,
}

pub struct AgentShell {
    host: AgentHost,
    opts: ShellOptions,
    links: ShellLinks,
    pid: u32,
    step: u64,
    greeted: bool,
    stop: bool,
    /// Realtime: peer messages changed the state since the last telemetry sent.
    dirty: bool,
    frames_dropped: u64,
    wakeups: u64,
    down_latency_ns: Vec<u64>,
    gbp_latency_ns: Vec<u64>,
    encoded: Vec<Vec<u8>>,
    unaries: Vec<(f64, f64)>,
    telemetry: Vec<u8>,
    /// Frames produced while receiving, sent once `receive` returns: (link, bytes, wake).
    pending: Vec<(LinkId, Vec<u8>, bool)>,
    journal: Option<Journal>,
    /// Journal syncs that failed at the end.
    journal_errors: u64,
    /// Signatures on the `gbp` link (see [`PeerSeal`]).
    seal: Option<Box<dyn PeerSeal>>,
}

impl AgentShell {
    pub fn new(agent: Agent, links: ShellLinks, opts: ShellOptions) -> Self {
        let n = agent.node_count();
        AgentShell {
            host: AgentHost::new(agent),
            opts,
            links,
            pid: std::process::id(),
            step: 0,
            greeted: false,
            stop: false,
            dirty: false,
            frames_dropped: 0,
            wakeups: 0,
            down_latency_ns: Vec::new(),
            gbp_latency_ns: Vec::new(),
            encoded: Vec::new(),
            unaries: vec![(0.0, 0.0); n],
            telemetry: Vec::new(),
            pending: Vec::new(),
            journal: None,
            journal_errors: 0,
            seal: None,
        }
    }

    /// Signs and checks what goes over the `gbp` link with `seal` from now on.
    pub fn with_peer_seal(mut self, seal: Box<dyn PeerSeal>) -> Self {
        self.seal = Some(seal);
        self
    }

    /// Journals this robot's measurements from now on, after replaying `recovered` (the
    /// records [`Journal::open`] found, in order) into a fresh agent
    /// ([`AgentHost::restored`]). Visits up to the last recovered step count as handled.
    pub fn with_journal(mut self, journal: Journal, recovered: &[JournalRecord]) -> Self {
        self.host.replay(recovered);
        self.journal = Some(journal);
        self
    }

    /// Moves the shell onto other link ids (the same links, renumbered by a composite
    /// transport such as [`crate::transport::split::Split`]).
    pub fn relink(&mut self, links: ShellLinks) {
        self.links = links;
    }

    /// Visits answered without being handled again (their step was already handled).
    pub fn duplicate_visits(&self) -> u64 {
        self.host.duplicate_visits()
    }

    /// Journal appends (or syncs) that failed; the shell goes on without that durability.
    pub fn journal_errors(&self) -> u64 {
        self.journal_errors + self.host.log_errors()
    }

    pub fn agent(&self) -> &Agent {
        self.host.agent()
    }

    fn id(&self) -> u16 {
        self.host.agent().id()
    }

    /// Runs until the world says stop, a signal arrives, or `alive()` turns false.
    /// `usage()` fills the resource figures of the final account.
    pub fn run<T: Transport>(
        &mut self,
        t: &mut T,
        alive: &mut dyn FnMut() -> bool,
        usage: &mut dyn FnMut() -> ProcessStats,
    ) -> Result<ShellExit, T::Error> {
        let started = monotonic_ns();
        self.hello(t)?;
        // Until the world's first frame the hello is repeated (it may have been sent before
        // the world listened), 20 ms apart at first, then backing off to a second: a thousand
        // agents repeating every 20 ms flooded the world while it was still starting.
        let mut hello_every = Duration::from_millis(20);
        let exit = loop {
            let timeout = if self.greeted {
                self.opts.poll
            } else {
                self.opts.poll.min(hello_every)
            };
            match t.wait(timeout)? {
                Wake::Stop => break ShellExit::Signal,
                Wake::Timeout => {
                    if !alive() {
                        break ShellExit::ParentGone;
                    }
                    if !self.greeted {
                        self.hello(t)?;
                        hello_every = (hello_every * 2).min(HELLO_BACKOFF_MAX);
                    }
                }
                Wake::Activity => self.wakeups += 1,
            }
            t.receive(&mut |r| self.on_frame(r))?;
            // Several frames handled in one go: wake the world once, with the last reply.
            let up = self.links.up;
            if let Some(last) = self.pending.iter().rposition(|(l, _, w)| *l == up && *w) {
                for (i, p) in self.pending.iter_mut().enumerate() {
                    if p.0 == up && i != last {
                        p.2 = false;
                    }
                }
            }
            for (link, bytes, wake) in self.pending.drain(..) {
                t.send(link, &bytes, wake)?;
            }
            if self.stop {
                break ShellExit::Stopped;
            }
        };
        if let Some(j) = &mut self.journal
            && let Err(e) = j.sync()
        {
            self.journal_errors += 1;
            tracing::warn!(agent = self.host.agent().id(), "{e}");
        }
        // The estimates as the run left them, the table's counts for the end-of-run ledger
        // check, then the final account.
        self.encode_telemetry();
        let last = FromAgent::FinalTelemetry {
            agent: self.id(),
            telemetry: Bytes(&self.telemetry),
        };
        let mut buf = Vec::new();
        if encode_frame(self.opts.run_id, &last, &mut buf).is_ok()
            && let Err(e) = t.send(self.links.up, &buf, false)
        {
            tracing::warn!(
                agent = self.host.agent().id(),
                "final telemetry not sent: {e}"
            );
        }
        for buf in self.table_frames(None) {
            if let Err(e) = t.send(self.links.up, &buf, false) {
                // A chunk that cannot go must not cost the final account.
                tracing::warn!(agent = self.host.agent().id(), "table not sent: {e}");
                break;
            }
        }
        let mut stats = usage();
        stats.pid = self.pid;
        stats.wall_s = monotonic_ns().saturating_sub(started) as f64 / 1e9;
        stats.wakeups = self.wakeups;
        stats.frames_dropped = self.frames_dropped;
        stats.down_latency = LatencySummary::from_ns(&mut self.down_latency_ns);
        stats.gbp_latency = LatencySummary::from_ns(&mut self.gbp_latency_ns);
        let mut buf = Vec::new();
        if encode_frame(
            self.opts.run_id,
            &FromAgent::Final {
                agent: self.id(),
                stats,
            },
            &mut buf,
        )
        .is_ok()
        {
            t.send(self.links.up, &buf, true)?;
            self.await_release(t)?;
        }
        Ok(exit)
    }

    /// After the final account: waits until the world confirms it has read it
    /// ([`ToAgent::Release`]), at most [`RELEASE_TIMEOUT`].
    fn await_release<T: Transport>(&mut self, t: &mut T) -> Result<(), T::Error> {
        let deadline = monotonic_ns().saturating_add(RELEASE_TIMEOUT.as_nanos() as u64);
        let (down, run_id) = (self.links.down, self.opts.run_id);
        let mut released = false;
        while !released {
            t.receive(&mut |r: Received<'_>| {
                released |=
                    r.link == down && matches!(decode_frame(r.bytes, run_id), Ok(ToAgent::Release));
            })?;
            let now = monotonic_ns();
            if released || now >= deadline {
                break;
            }
            let left = Duration::from_nanos(deadline - now);
            t.wait(left.min(Duration::from_millis(50)))?;
        }
        Ok(())
    }

    fn hello<T: Transport>(&mut self, t: &mut T) -> Result<(), T::Error> {
        let mut buf = Vec::new();
        let hello = FromAgent::Hello {
            agent: self.id(),
            pid: self.pid,
        };
        if encode_frame(self.opts.run_id, &hello, &mut buf).is_ok() {
            t.send(self.links.up, &buf, true)?;
        }
        Ok(())
    }

    /// Handles one received frame; never fails: what does not decode is counted.
    pub fn on_frame(&mut self, r: Received<'_>) {
        if r.link == self.links.down {
            self.on_world_frame(r);
        } else if Some(r.link) == self.links.gbp {
            if r.sent_at_ns > 0 {
                self.gbp_latency_ns
                    .push(monotonic_ns().saturating_sub(r.sent_at_ns));
            }
            let before = self.host.agent().counters().messages_received;
            let bytes = match &mut self.seal {
                None => Cow::Borrowed(r.bytes),
                Some(seal) => match seal.open(r.bytes) {
                    Some(b) => b,
                    None => return,
                },
            };
            self.host.deliver_bytes(self.step, &bytes);
            if self.host.agent().counters().messages_received != before {
                self.dirty = true;
            }
        }
    }

    fn on_world_frame(&mut self, r: Received<'_>) {
        let frame: ToAgent<'_> = match decode_frame(r.bytes, self.opts.run_id) {
            Ok(f) => f,
            Err(_) => {
                self.frames_dropped += 1;
                return;
            }
        };
        self.greeted = true;
        if r.sent_at_ns > 0 {
            self.down_latency_ns
                .push(monotonic_ns().saturating_sub(r.sent_at_ns));
        }
        match frame {
            ToAgent::Step { step, visit, batch } => self.on_step(step, visit, &batch),
            ToAgent::Tick { step } => {
                self.step = step;
                if self.dirty {
                    self.push_telemetry_frame(step);
                }
            }
            ToAgent::Stop => self.stop = true,
            ToAgent::Release => {}
            ToAgent::Settle {
                step,
                census,
                batch,
            } => self.on_settle(step, census, &batch),
        }
    }

    fn on_step(&mut self, step: u64, visit: Option<Visit>, batch: &[Bytes<'_>]) {
        self.step = step;
        for bytes in batch {
            self.host.deliver_bytes(step, bytes);
        }
        self.host.clear_outbox();
        let next = match visit {
            Some(v) => {
                let log: &mut dyn MeasurementLog = match &mut self.journal {
                    Some(j) => j,
                    None => &mut (),
                };
                match self.host.visit(step, v, log) {
                    Ok(next) => Some(next),
                    Err(_) => {
                        // A node outside the graph: the world is broken or an impostor spoke.
                        self.frames_dropped += 1;
                        None
                    }
                }
            }
            None => {
                // In fusion mode `gbp` the world waits for every agent each step and takes
                // its GBP messages; in the replica this sends nothing.
                self.host.tick(step);
                None
            }
        };
        self.encoded.clear();
        let mut sealed = Vec::new();
        for env in self.host.outbox() {
            match encode(env) {
                Ok(b) => {
                    if let Some(seal) = &mut self.seal {
                        sealed.push(seal.seal(env, &b));
                    }
                    self.encoded.push(b);
                }
                Err(e) => tracing::warn!(agent = self.host.agent().id(), "not sent: {e}"),
            }
        }
        let realtime = self.links.gbp;
        if let Some(gbp) = realtime {
            let frames = if self.seal.is_some() {
                self.encoded.clear();
                sealed
            } else {
                std::mem::take(&mut self.encoded)
            };
            let n = frames.len();
            for (i, b) in frames.into_iter().enumerate() {
                self.pending.push((gbp, b, i + 1 == n));
            }
        }
        self.encode_telemetry();
        let out: Vec<Bytes<'_>> = self.encoded.iter().map(|b| Bytes(b)).collect();
        let reply = FromAgent::Reply {
            agent: self.host.agent().id(),
            step,
            next,
            out,
            telemetry: Bytes(&self.telemetry),
        };
        let mut buf = Vec::new();
        if encode_frame(self.opts.run_id, &reply, &mut buf).is_ok() {
            self.pending.push((self.links.up, buf, true));
        }
        self.dirty = false;
    }

    /// A settle frame: the batch, then anti-entropy only; the answer carries the table's row
    /// sums.
    fn on_settle(&mut self, step: u64, census: bool, batch: &[Bytes<'_>]) {
        self.step = step;
        for bytes in batch {
            self.host.deliver_bytes(step, bytes);
        }
        let answer = self.host.settle(step);
        let encoded: Vec<Vec<u8>> = self
            .host
            .outbox()
            .iter()
            .filter_map(|env| encode(env).ok())
            .collect();
        if census {
            for buf in self.table_frames(Some(step)) {
                self.pending.push((self.links.up, buf, false));
            }
        }
        let reply = FromAgent::Settled {
            agent: self.host.agent().id(),
            step,
            out: encoded.iter().map(|b| Bytes(b)).collect(),
            rows: answer.rows,
            quiet: answer.quiet,
        };
        let mut buf = Vec::new();
        if encode_frame(self.opts.run_id, &reply, &mut buf).is_ok() {
            self.pending.push((self.links.up, buf, true));
        }
    }

    /// The table's counts as [`FromAgent::Table`] frames of one chunk each.
    fn table_frames(&self, census_step: Option<u64>) -> Vec<Vec<u8>> {
        let counts = self.host.agent().counts();
        let len = chunk_len(self.host.agent().node_count());
        chunks(&counts, len)
            .into_iter()
            .filter_map(|(offset, part)| {
                let frame = FromAgent::Table {
                    agent: self.host.agent().id(),
                    census_step,
                    offset,
                    total: counts.len() as u32,
                    counts: part.to_vec(),
                };
                let mut buf = Vec::new();
                encode_frame(self.opts.run_id, &frame, &mut buf).ok()?;
                Some(buf)
            })
            .collect()
    }

    fn push_telemetry_frame(&mut self, step: u64) {
        self.encode_telemetry();
        let frame = FromAgent::Telemetry {
            agent: self.host.agent().id(),
            step,
            telemetry: Bytes(&self.telemetry),
        };
        let mut buf = Vec::new();
        if encode_frame(self.opts.run_id, &frame, &mut buf).is_ok() {
            // No wake-up: the world drains `up` on its own tick.
            self.pending.push((self.links.up, buf, false));
        }
        self.dirty = false;
    }

    fn encode_telemetry(&mut self) {
        let agent = self.host.agent();
        agent.model_unaries_into(&mut self.unaries);
        let fit = agent.fit();
        let t = TelemetryRef {
            simple: agent.estimates(EstimatorKind::Simple),
            weighted: agent.estimates(EstimatorKind::Weighted),
            gbp: agent.estimates(EstimatorKind::Gbp),
            unaries: &self.unaries,
            kappa: fit.params().kappa,
            sigma: agent.sigma(),
            reliability: fit.reported_reliability(),
            counters: *agent.counters(),
        };
        self.telemetry = t.encode_into(std::mem::take(&mut self.telemetry));
    }
}

#[cfg(test)]
mod tests;
