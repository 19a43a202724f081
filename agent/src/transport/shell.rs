//! The agent process's loop: a thin shell that turns frames into calls of the sans-IO
//! [`Agent`] and its results back into frames. Generic over [`Transport`], so the same loop
//! runs over iceoryx2 in `swarmrank-agent` and over in-process queues in tests.
//!
//! Per `Step` frame it does exactly what the in-process step loop does for one agent: feed
//! every relayed envelope in order to [`Agent::on_bytes`], then the visit (start or arrival),
//! and answer with the next target, the new envelopes and the resulting telemetry.

use std::time::Duration;

use super::frames::{
    FromAgent, LatencySummary, ProcessStats, TelemetryRef, ToAgent, Visit, WireCounters,
    decode_frame, encode_frame,
};
use super::{LinkId, Received, Transport, Wake, monotonic_ns};
use crate::machine::{Agent, EstimatorKind};
use crate::wire::{Envelope, encode};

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
    agent: Agent,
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
    outbox: Vec<Envelope>,
    encoded: Vec<Vec<u8>>,
    unaries: Vec<(f64, f64)>,
    telemetry: Vec<u8>,
    /// Frames produced while receiving, sent once `receive` returns: (link, bytes, wake).
    pending: Vec<(LinkId, Vec<u8>, bool)>,
}

impl AgentShell {
    pub fn new(agent: Agent, links: ShellLinks, opts: ShellOptions) -> Self {
        let n = agent.table().nodes();
        AgentShell {
            agent,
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
            outbox: Vec::new(),
            encoded: Vec::new(),
            unaries: vec![(0.0, 0.0); n],
            telemetry: Vec::new(),
            pending: Vec::new(),
        }
    }

    pub fn agent(&self) -> &Agent {
        &self.agent
    }

    fn id(&self) -> u16 {
        self.agent.id()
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
        let exit = loop {
            let timeout = if self.greeted {
                self.opts.poll
            } else {
                self.opts.poll.min(Duration::from_millis(20))
            };
            match t.wait(timeout)? {
                Wake::Stop => break ShellExit::Signal,
                Wake::Timeout => {
                    if !alive() {
                        break ShellExit::ParentGone;
                    }
                    if !self.greeted {
                        self.hello(t)?;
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
        }
        Ok(exit)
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
            let before = self.agent.counters().messages_received;
            self.agent.on_bytes(self.step, r.bytes);
            if self.agent.counters().messages_received != before {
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
        }
    }

    fn on_step(&mut self, step: u64, visit: Option<Visit>, batch: &[&[u8]]) {
        self.step = step;
        for bytes in batch {
            self.agent.on_bytes(step, bytes);
        }
        let nodes = self.agent.table().nodes();
        self.outbox.clear();
        let next = match visit {
            Some(Visit::Start { node, value }) if (node as usize) < nodes => Some(
                self.agent
                    .start(step, node as usize, value, &mut self.outbox),
            ),
            Some(Visit::Arrive { node, value }) if (node as usize) < nodes => Some(
                self.agent
                    .on_arrival(step, node as usize, value, &mut self.outbox),
            ),
            Some(_) => {
                // A node outside the graph: the world is broken or an impostor spoke.
                self.frames_dropped += 1;
                None
            }
            None => None,
        };
        self.encoded.clear();
        for env in &self.outbox {
            match encode(env) {
                Ok(b) => self.encoded.push(b),
                Err(e) => tracing::warn!(agent = self.agent.id(), "not sent: {e}"),
            }
        }
        let realtime = self.links.gbp;
        if let Some(gbp) = realtime {
            let n = self.encoded.len();
            for (i, b) in self.encoded.drain(..).enumerate() {
                self.pending.push((gbp, b, i + 1 == n));
            }
        }
        self.encode_telemetry();
        let out: Vec<&[u8]> = self.encoded.iter().map(Vec::as_slice).collect();
        let reply = FromAgent::Reply {
            agent: self.agent.id(),
            step,
            next: next.map(|n| n as u32),
            out,
            telemetry: &self.telemetry,
        };
        let mut buf = Vec::new();
        if encode_frame(self.opts.run_id, &reply, &mut buf).is_ok() {
            self.pending.push((self.links.up, buf, true));
        }
        self.dirty = false;
    }

    fn push_telemetry_frame(&mut self, step: u64) {
        self.encode_telemetry();
        let frame = FromAgent::Telemetry {
            agent: self.agent.id(),
            step,
            telemetry: &self.telemetry,
        };
        let mut buf = Vec::new();
        if encode_frame(self.opts.run_id, &frame, &mut buf).is_ok() {
            // No wake-up: the world drains `up` on its own tick.
            self.pending.push((self.links.up, buf, false));
        }
        self.dirty = false;
    }

    fn encode_telemetry(&mut self) {
        self.agent.table().unaries_into(&mut self.unaries);
        let t = TelemetryRef {
            simple: self.agent.estimates(EstimatorKind::Simple),
            weighted: self.agent.estimates(EstimatorKind::Weighted),
            gbp: self.agent.estimates(EstimatorKind::Gbp),
            unaries: &self.unaries,
            counters: WireCounters::from(self.agent.counters()),
        };
        let buf = std::mem::take(&mut self.telemetry);
        self.telemetry = postcard::to_extend(&t, {
            let mut b = buf;
            b.clear();
            b
        })
        .unwrap_or_default();
    }
}
