//! The realtime clock: the world ticks at a fixed rate whatever the agents do; arrivals are
//! sent as they happen, replies set targets when they come (a robot waits on its node
//! meanwhile), and agents exchange envelopes among themselves on `gbp` (so the world's channel
//! model and fault plan do not apply: `swarmrank launch` refuses both in realtime). It moves
//! the core's world on its own clock: the core's step loop is lockstep only so far.

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use swarmrank_agent::transport::Transport;
use swarmrank_agent::transport::frames::{
    Bytes, StepRecord, StopReason, ToAgent, ToCoordinator, Visit, VisitRecord, encode_frame,
};
use swarmrank_sim_world::world::Measurement;

use super::{NOTIFY_EVERY, Stepper};

impl Stepper {
    /// A reply in realtime: the robot's next target, if it waits on that arrival.
    pub(super) fn on_realtime_reply(
        &mut self,
        agent: usize,
        step: u64,
        next: Option<u32>,
        telemetry: &[u8],
    ) {
        self.rt_telemetry[agent] = Some(telemetry.to_vec());
        match self.pending_arrival[agent] {
            Some(m) if m.step == step => {
                self.pending_arrival[agent] = None;
                let world = self.core.world_mut();
                if let Some(next) = next
                    && world.set_target(agent, next as usize).is_err()
                {
                    // A target outside the graph: refused, the robot stays put.
                    self.frames_dropped += 1;
                }
                let next = world.target(agent) as u32;
                self.rt_visits.push(VisitRecord {
                    step: m.step,
                    agent: agent as u16,
                    node: m.node as u32,
                    value: m.value,
                    next,
                });
            }
            _ => self.late_replies += 1,
        }
    }

    pub(super) fn realtime<T: Transport>(&mut self, t: &mut T, hz: f64) -> Result<()> {
        let period = Duration::from_secs_f64(1.0 / hz.max(0.001));
        let t0 = Instant::now();
        for step in 1..=self.spec.steps {
            self.idle_until(t, t0 + period.mul_f64(step as f64))?;
            self.flow_control(t, step)?;
            if self.stop.is_some() {
                return Ok(());
            }
            if self.core.all_dead() {
                self.stop = Some(StopReason::NoAgents);
                return Ok(());
            }
            let arrivals: Vec<Measurement> = self.core.world_mut().step().to_vec();
            let mut arrived = vec![false; self.n];
            for m in &arrivals {
                if !self.core.exists(m.agent) {
                    continue;
                }
                arrived[m.agent] = true;
                self.pending_arrival[m.agent] = Some(*m);
                let frame = ToAgent::Step {
                    step,
                    visit: Some(Visit::Arrive {
                        node: m.node as u32,
                        value: m.value,
                    }),
                    batch: Vec::new(),
                };
                encode_frame(self.spec.run_id, &frame, &mut self.buf)?;
                t.send(self.links.down[m.agent], &self.buf, true)
                    .with_context(|| format!("sending step {step} to agent {}", m.agent))?;
            }
            encode_frame(self.spec.run_id, &ToAgent::Tick { step }, &mut self.buf)?;
            for (a, &arrived) in arrived.iter().enumerate() {
                if self.core.exists(a) && !arrived {
                    t.send(self.links.down[a], &self.buf, true)
                        .with_context(|| format!("sending tick {step} to agent {a}"))?;
                }
            }
            // The record of this tick: replies and telemetry that came in since the last one.
            let visits = std::mem::take(&mut self.rt_visits);
            let telemetry_owned: Vec<(u16, Vec<u8>)> = (0..self.n)
                .filter_map(|a| self.rt_telemetry[a].take().map(|b| (a as u16, b)))
                .collect();
            let record = StepRecord {
                step,
                visits,
                positions: self.core.positions(step),
                telemetry: telemetry_owned
                    .iter()
                    .map(|(a, b)| (*a, Bytes(b)))
                    .collect(),
                missing: Vec::new(),
                channel: None,
            };
            let wake = step.is_multiple_of(NOTIFY_EVERY.min(8)) || step == self.spec.steps;
            self.send_coordinator(t, &ToCoordinator::Step(record), wake)?;
        }
        Ok(())
    }
}
