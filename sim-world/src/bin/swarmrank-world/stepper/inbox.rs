//! What comes in: agents' frames on `up` (hellos, replies, final accounts and tables) and
//! the coordinator's on `control` (acks, deaths, stop, answers to process faults). A frame
//! that does not decode, or names an agent outside the team, is dropped and counted.

use anyhow::{Context, Result};
use swarmrank_agent::wire::{Envelope, decode};
use swarmrank_protocol::frames::{Bytes, FromAgent, ToWorld, decode_frame};
use swarmrank_protocol::table_chunks::TableAssembly;
use swarmrank_protocol::transport::{LinkId, Received, Transport, monotonic_ns};
use swarmrank_sim_world::world_core::{Reply, SettledAnswer};

use super::{Stepper, StopReason};

impl Stepper {
    /// Handles every pending frame.
    pub(super) fn drain<T: Transport>(&mut self, t: &mut T) -> Result<()> {
        let mut frames: Vec<(LinkId, Vec<u8>)> = Vec::new();
        t.receive(&mut |r: Received<'_>| frames.push((r.link, r.bytes.to_vec())))
            .context("receiving")?;
        for (link, bytes) in frames {
            if link == self.links.up {
                self.on_agent_frame(&bytes);
            } else if link == self.links.control {
                self.on_control_frame(&bytes);
            }
        }
        Ok(())
    }

    fn on_control_frame(&mut self, bytes: &[u8]) {
        match decode_frame::<ToWorld>(bytes, self.run_id()) {
            Ok(ToWorld::Ack { step }) => self.acked = self.acked.max(step),
            Ok(ToWorld::AgentDead { agent }) => {
                let a = usize::from(agent);
                if a < self.n {
                    self.core.handle_agent_dead(a);
                    // From the first step the coordinator has no record of (as it does).
                    let from = self
                        .records
                        .front()
                        .map_or(self.core.step() + 1, |r| r.step);
                    if let Some(c) = &mut self.consensus_stop {
                        c.killed(a, from);
                    }
                }
            }
            Ok(ToWorld::Stop) => {
                self.stop.get_or_insert(StopReason::Requested);
            }
            Ok(ToWorld::Finish) => {
                self.finish = true;
                // A finish that reaches a world already settling (it stopped at consensus on
                // its own, and the coordinator saw the same consensus later) asks for what is
                // under way: it must not cut the settle phase short, or the ledger check would
                // depend on how fast the coordinator read the records.
                if !self.core.is_settling() {
                    self.stop.get_or_insert(StopReason::Requested);
                }
            }
            Ok(ToWorld::ControlDone {
                step,
                agent,
                request,
                ok,
            }) => self.on_control_done(step, agent, request, ok),
            Err(_) => self.frames_dropped += 1,
        }
    }

    fn on_agent_frame(&mut self, bytes: &[u8]) {
        let frame: FromAgent<'_> = match decode_frame(bytes, self.run_id()) {
            Ok(f) => f,
            Err(_) => {
                self.frames_dropped += 1;
                return;
            }
        };
        let agent = match &frame {
            FromAgent::Hello { agent, .. }
            | FromAgent::Reply { agent, .. }
            | FromAgent::Telemetry { agent, .. }
            | FromAgent::Final { agent, .. }
            | FromAgent::Table { agent, .. }
            | FromAgent::Settled { agent, .. }
            | FromAgent::FinalTelemetry { agent, .. } => usize::from(*agent),
        };
        if agent >= self.n {
            self.frames_dropped += 1;
            return;
        }
        match frame {
            FromAgent::Hello { pid, .. } => self.on_hello(agent, pid),
            FromAgent::Final { stats, .. } => self.finals[agent] = Some(stats),
            FromAgent::FinalTelemetry { telemetry, .. } => {
                self.final_telemetry[agent] = Some(telemetry.0.to_vec());
            }
            FromAgent::Table {
                census_step,
                offset,
                total,
                counts,
                ..
            } => {
                let table = match census_step {
                    None => &mut self.tables[agent],
                    Some(step) => {
                        let (at, t) = &mut self.census[agent];
                        if *at != step {
                            (*at, *t) = (step, TableAssembly::default());
                        }
                        t
                    }
                };
                if !table.add(offset, total, &counts) {
                    self.frames_dropped += 1;
                }
            }
            FromAgent::Settled {
                step,
                out,
                rows,
                quiet,
                ..
            } => {
                let out = self.decode_out(&out);
                let reply = Reply { next: None, out };
                // At the census its table came ahead, in chunks.
                let (at, t) = &mut self.census[agent];
                let counts = if *at == step { t.take() } else { None };
                let answer = SettledAnswer {
                    rows,
                    quiet,
                    counts,
                };
                self.core.handle_settled(agent, step, reply, answer);
            }
            // Direct realtime: estimates changed by peer messages, sent on a tick.
            FromAgent::Telemetry {
                step, telemetry, ..
            } => {
                if self.core.exists(agent) {
                    self.take_telemetry(agent, step, &telemetry, false);
                }
            }
            FromAgent::Reply {
                step,
                next,
                out,
                telemetry,
                ..
            } => self.on_reply(agent, step, next, &out, &telemetry),
        }
    }

    /// An agent's envelopes; one that does not decode is dropped and counted.
    fn decode_out(&mut self, out: &[Bytes<'_>]) -> Vec<Envelope> {
        out.iter()
            .filter_map(|b| match decode(b, self.spec.run_id) {
                Ok(env) => Some(env),
                Err(_) => {
                    self.envelopes_undecodable += 1;
                    None
                }
            })
            .collect()
    }

    /// A lockstep reply: its answer goes to the core, its telemetry to the step's record.
    fn on_reply(
        &mut self,
        a: usize,
        step: u64,
        next: Option<u32>,
        out: &[Bytes<'_>],
        telemetry: &[u8],
    ) {
        let alive = self.core.exists(a);
        let out = self.decode_out(out);
        self.core
            .handle_reply(monotonic_ns(), a, step, Reply { next, out });
        if !alive {
            // A killed incarnation's last words (or a dead agent's): not reported.
            return;
        }
        self.take_telemetry(a, step, telemetry, true);
    }

    /// Agent `a`'s telemetry as of `step`: into that step's record, or (its record gone)
    /// kept for the next record the agent does not answer. A newer one supersedes an older
    /// one still waiting, and a later reply of the same step (its next exchange round, fusion
    /// mode `gbp`) the earlier: the record holds the agent as the step closed, as `run` reads
    /// it.
    fn take_telemetry(&mut self, a: usize, step: u64, telemetry: &[u8], reply: bool) {
        if self.late_telemetry[a]
            .as_ref()
            .is_some_and(|(late, _)| *late <= step)
        {
            self.late_telemetry[a] = None;
        }
        match self.records.iter_mut().find(|r| r.step == step) {
            Some(r) => r.telemetry[a] = Some(telemetry.to_vec()),
            None => {
                if reply {
                    // Its record is gone: a late reply.
                    self.late_replies += 1;
                }
                self.late_telemetry[a] = Some((step, telemetry.to_vec()));
            }
        }
    }
}
