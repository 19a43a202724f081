//! Agents that do not answer in time: paused on the world's order, slow, or stopped from
//! outside (SIGSTOP for longer than the step timeout).
//!
//! A step closes at its deadline whatever is missing. An arrival closed without its reply
//! *parks* the robot: it keeps its current target (the node it stands on) and waits there.
//! * When the reply comes later (a late reply) and the robot is still parked on that arrival,
//!   its `next` applies and its envelopes go onto the channel as sent now (they reach the
//!   others with the next step's batches); its telemetry goes with the next record. The
//!   visit's record was already sent with the robot's target at the time (its own node).
//! * A parked robot's arrival frame is sent again every [`RESEND_EVERY`] steps (and at once
//!   when a paused agent is continued) until it is answered: frames to a stopped process may
//!   have been overwritten in its full subscriber buffer. The agent shell de-duplicates by
//!   step (it replies with its current target to an arrival it already handled), so a
//!   re-send never records a measurement twice.
//!
//! Late replies without a parked arrival (batch-only steps, an agent that was killed) are
//! only counted.

use anyhow::{Context, Result};
use swarmrank_agent::transport::Transport;
use swarmrank_agent::transport::frames::{ToAgent, Visit, encode_frame};

use super::Stepper;

/// Steps between re-sends of an unanswered arrival.
pub const RESEND_EVERY: u64 = 50;

/// An arrival whose step closed without the agent's reply.
#[derive(Debug, Clone, Copy)]
pub struct Parked {
    pub step: u64,
    pub visit: Visit,
    /// Step at which the arrival was last sent (0: send at the next step).
    pub sent_at: u64,
}

impl Stepper {
    /// Robot `a`'s arrival at `step` closed without an answer.
    pub(super) fn park(&mut self, a: usize, step: u64, visit: Visit) {
        self.parked[a] = self.live[a].then_some(Parked {
            step,
            visit,
            sent_at: step,
        });
    }

    /// A reply that came after its step closed (`telemetry`: its record is gone too, so the
    /// telemetry goes with the first record of a later step the agent does not answer).
    pub(super) fn on_late_reply(
        &mut self,
        a: usize,
        step: u64,
        next: Option<u32>,
        out: Vec<Vec<u8>>,
        telemetry: Option<Vec<u8>>,
    ) {
        self.late_replies += 1;
        if let Some(tel) = telemetry {
            self.late_telemetry[a] = Some((step, tel));
        }
        let Some(p) = self.parked[a] else {
            return;
        };
        if p.step != step {
            return;
        }
        self.parked[a] = None;
        self.late_replies_applied += 1;
        self.apply_next(a, next);
        let alive = self.alive_mask();
        let world = &self.world;
        let n = self.n;
        self.relay.post(
            world.now(),
            a,
            out,
            &|| (0..n).map(|i| world.position_m(i)).collect(),
            &alive,
        );
    }

    /// Sends every parked arrival that is due again (live, unpaused agents only).
    pub(super) fn resend_parked<T: Transport>(&mut self, t: &mut T, now: u64) -> Result<()> {
        for a in 0..self.n {
            let Some(p) = self.parked[a] else { continue };
            if !self.awaited(a) || (p.sent_at != 0 && now < p.sent_at + RESEND_EVERY) {
                continue;
            }
            let frame = ToAgent::Step {
                step: p.step,
                visit: Some(p.visit),
                batch: Vec::new(),
            };
            encode_frame(self.spec.run_id, &frame, &mut self.buf)?;
            t.send(self.links.down[a], &self.buf, true)
                .with_context(|| format!("re-sending step {} to agent {a}", p.step))?;
            self.unwoken[a] = 0;
            self.resends += 1;
            self.parked[a] = Some(Parked { sent_at: now, ..p });
        }
        Ok(())
    }

    /// A continued agent gets its unanswered arrival at the next step.
    pub(super) fn resend_soon(&mut self, a: usize) {
        if let Some(p) = self.parked[a].as_mut() {
            p.sent_at = 0;
        }
    }
}
