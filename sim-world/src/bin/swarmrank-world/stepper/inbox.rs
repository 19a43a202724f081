//! What comes in: agents' frames on `up` (hellos, replies, final accounts and tables) and
//! the coordinator's on `control` (acks, deaths, stop, answers to process faults). A frame
//! that does not decode, or names an agent outside the team, is dropped and counted.

use anyhow::{Context, Result};
use swarmrank_agent::transport::frames::{FromAgent, ToWorld, decode_frame};
use swarmrank_agent::transport::{LinkId, Received, Transport};

use super::{Reply, Stepper, StopReason};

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

    pub(super) fn on_control_frame(&mut self, bytes: &[u8]) {
        match decode_frame::<ToWorld>(bytes, self.run_id()) {
            Ok(ToWorld::Ack { step }) => self.acked = self.acked.max(step),
            Ok(ToWorld::AgentDead { agent }) => {
                let a = usize::from(agent);
                if a < self.n {
                    self.live[a] = false;
                    self.parked[a] = None;
                }
            }
            Ok(ToWorld::Stop) => {
                self.stop.get_or_insert(StopReason::Requested);
            }
            Ok(ToWorld::ControlDone {
                step,
                agent,
                request,
                ok,
            }) => self.faults.done(step, agent, request, ok),
            Err(_) => self.frames_dropped += 1,
        }
    }

    pub(super) fn on_agent_frame(&mut self, bytes: &[u8]) {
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
            | FromAgent::Table { agent, .. } => usize::from(*agent),
        };
        if agent >= self.n {
            self.frames_dropped += 1;
            return;
        }
        match frame {
            FromAgent::Hello { .. } => self.hello[agent] = true,
            FromAgent::Final { stats, .. } => self.finals[agent] = Some(stats),
            FromAgent::Table { counts, .. } => self.tables[agent] = Some(counts),
            FromAgent::Telemetry { telemetry, .. } => {
                self.rt_telemetry[agent] = Some(telemetry.to_vec());
            }
            FromAgent::Reply {
                step,
                next,
                out,
                telemetry,
                ..
            } => {
                if !self.live[agent] {
                    // A killed incarnation's last words (or a dead agent's): not applied.
                    self.late_replies += 1;
                    return;
                }
                let reply = Reply {
                    next,
                    out: out.iter().map(|b| b.to_vec()).collect(),
                    telemetry: telemetry.to_vec(),
                };
                // A newer answer supersedes a late one's telemetry that is still waiting.
                if self.late_telemetry[agent]
                    .as_ref()
                    .is_some_and(|(late, _)| *late < step)
                {
                    self.late_telemetry[agent] = None;
                }
                let slot = self
                    .pending
                    .iter_mut()
                    .find(|p| p.step == step && p.contacted[agent] && p.replies[agent].is_none());
                match slot {
                    Some(p) if p.closed.is_none() => p.replies[agent] = Some(reply),
                    _ if self.spec.realtime() => {
                        self.on_realtime_reply(agent, step, next, &telemetry);
                    }
                    Some(p) => {
                        // The step closed, its record is not sent yet: the record carries the
                        // telemetry. A batch-only reply is never waited for (the normal case);
                        // an arrival's reply missed the close (timeout): its answer is late.
                        let arrived = p.arrived[agent];
                        p.replies[agent] = Some(Reply {
                            telemetry: reply.telemetry,
                            next: None,
                            out: Vec::new(),
                        });
                        if arrived {
                            self.on_late_reply(agent, step, reply.next, reply.out, None);
                        }
                    }
                    None => self.on_late_reply(
                        agent,
                        step,
                        reply.next,
                        reply.out,
                        Some(reply.telemetry),
                    ),
                }
            }
        }
    }
}
