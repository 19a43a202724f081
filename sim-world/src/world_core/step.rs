//! One step's deliveries, movement and close (items 1–4 of the order in [`super`]).

use swarmrank_protocol::contact::FirstVisit;
use swarmrank_protocol::frames::{Visit, VisitRecord};

use super::process::Process;
use super::{AgentInput, Batch, OpenStep, Output, Phase, StepEvent, WorldCore};
use crate::world::Measurement;

impl WorldCore {
    /// Re-sends, movement, and this step's inputs.
    pub(super) fn deliver_and_move(&mut self, now: u64) {
        let step = self.step;
        self.resend_parked(step);
        self.round = 0;
        let batches = self.relay.take(self.radio_time(step), self.n);
        let arrivals: Vec<Measurement> = self.world.step().to_vec();
        let mut visits: Vec<Option<(Visit, Option<Measurement>)>> = vec![None; self.n];
        let mut held = Vec::new();
        for m in arrivals {
            match &mut self.procs[m.agent] {
                Process::Paused { held: h, .. } => {
                    *h = Some(m);
                    held.push(m);
                }
                Process::Alive => {
                    let visit = Visit::Arrive {
                        node: m.node as u32,
                        value: m.value,
                        pose_var: self.world.pose_variance(),
                    };
                    visits[m.agent] = Some((visit, Some(m)));
                }
                // An inactive robot never arrives.
                Process::Dead => {}
            }
        }
        for &a in &self.restarted {
            // The new incarnation's first visit: its arrival, else a start at its target.
            let (arrival, measured) = visits[a].map_or((None, None), |(v, m)| (Some(v), m));
            let node = self.world.target(a) as u32;
            let first = FirstVisit::AsIs.visit(arrival, node, self.world.pose_variance());
            visits[a] = Some((first, measured));
        }
        let mut batches: Vec<Batch> = batches;
        for &a in &self.resumed {
            let Process::Paused { inbox, held: h } =
                std::mem::replace(&mut self.procs[a], Process::Alive)
            else {
                continue;
            };
            let mut all = inbox;
            all.extend(batches[a].as_slice().iter().cloned());
            batches[a] = Batch::Own(all);
            if let Some(m) = h {
                // Its visit record went with the step it arrived in.
                let visit = Visit::Arrive {
                    node: m.node as u32,
                    value: m.value,
                    pose_var: self.world.pose_variance(),
                };
                visits[a] = Some((visit, None));
            }
        }
        self.open_step(now, visits, held, batches);
    }

    /// Sends the step's inputs and waits for the visited agents' replies.
    pub(super) fn open_step(
        &mut self,
        now: u64,
        visits: Vec<Option<(Visit, Option<Measurement>)>>,
        held: Vec<Measurement>,
        batches: Vec<Batch>,
    ) {
        let mut contacted = vec![false; self.n];
        let mut awaited: Vec<bool> = visits.iter().map(Option::is_some).collect();
        for (a, batch) in batches.into_iter().enumerate() {
            let Some(batch) = self.batch_for(a, batch) else {
                continue;
            };
            let visit = visits[a].map(|(v, _)| v);
            if batch.is_empty() && visit.is_none() && self.rounds == 0 {
                continue;
            }
            contacted[a] = true;
            awaited[a] |= self.rounds > 0;
            self.out.push_back(Output::Agent(AgentInput {
                agent: a,
                step: self.step,
                batch,
                visit,
                settle: false,
                census: false,
            }));
        }
        self.open = Some(OpenStep {
            step: self.step,
            contacted,
            awaited,
            visits,
            held,
            replies: vec![None; self.n],
            deadline: now.saturating_add(self.cfg.step_timeout_ns),
        });
        self.phase = Phase::Replies;
        self.try_close();
    }

    /// Agent `a`'s batch if it is alive; a paused agent's goes to its queue, a dead one's is
    /// dropped.
    pub(super) fn batch_for(&mut self, a: usize, batch: Batch) -> Option<Batch> {
        match &mut self.procs[a] {
            Process::Dead => None,
            Process::Paused { inbox, .. } => {
                inbox.extend(batch.as_slice().iter().cloned());
                None
            }
            Process::Alive => Some(batch),
        }
    }

    /// Closes the open step once every live visited agent answered.
    pub(super) fn try_close(&mut self) {
        let Some(open) = self.open.as_ref() else {
            return;
        };
        let answered = (0..self.n).all(|a| {
            !open.awaited[a]
                || open.replies[a].is_some()
                || !matches!(self.procs[a], Process::Alive)
        });
        if answered {
            self.close();
        }
    }

    /// Applies the replies by agent id and reports the step.
    pub(super) fn close(&mut self) {
        let Some(mut open) = self.open.take() else {
            return;
        };
        if self.settling.is_some() {
            return self.close_settle(open);
        }
        if self.round > 0 {
            return self.close_round(open);
        }
        let step = open.step;
        let at = self.radio_time(step);
        let (positions, alive) = self.channel_view();
        let mut missing = Vec::new();
        let mut records = Vec::new();
        for a in 0..self.n {
            let Some((visit, measured)) = open.visits[a] else {
                // A frame without a visit (frames every step): its envelopes only.
                if let Some(reply) = open.replies[a].take() {
                    self.relay.post(at, a, reply.out, &positions, &alive);
                }
                continue;
            };
            match open.replies[a].take() {
                Some(reply) => {
                    self.relay.post(at, a, reply.out, &positions, &alive);
                    self.apply_next(a, reply.next);
                    self.parked[a].clear();
                }
                None if matches!(self.procs[a], Process::Alive) => {
                    missing.push(a);
                    // Sent at its step, unanswered: parked.
                    self.parked[a].sent(step, visit, step);
                }
                None => {}
            }
            if let Some(m) = measured {
                records.push(record(&m, self.world.target(a)));
            }
        }
        for m in &open.held {
            records.push(record(m, self.world.target(m.agent)));
        }
        records.sort_by_key(|r| r.agent);
        if !missing.is_empty() {
            self.counters.step_timeouts += 1;
        }
        let event = StepEvent {
            step,
            visits: records,
            positions: self.positions(step),
            channel: self.relay.stats(),
            contacted: open.contacted,
            missing,
            settle: false,
        };
        if self.rounds > 1 {
            self.rounds_event = Some(event);
            self.round = 1;
            return self.open_round(open.deadline);
        }
        self.phase = Phase::Closed;
        self.out.push_back(Output::Step(event));
    }

    /// One further exchange round of the open step: what the last round sent, delivered to
    /// every live, unpaused agent, each waited for (no visit). `deadline`: the last round's.
    fn open_round(&mut self, deadline: u64) {
        let batches = self.relay.take(self.radio_time(self.step), self.n);
        self.open_visitless(batches, false, false, deadline);
    }

    /// Hands `batches` (one per agent) without a visit to every agent that can take a frame,
    /// and opens the step awaiting exactly those: a further exchange round, or a settle step.
    pub(super) fn open_visitless(
        &mut self,
        batches: Vec<Batch>,
        settle: bool,
        census: bool,
        deadline: u64,
    ) {
        let mut contacted = vec![false; self.n];
        for (a, batch) in batches.into_iter().enumerate() {
            let Some(batch) = self.batch_for(a, batch) else {
                continue;
            };
            contacted[a] = true;
            self.out.push_back(Output::Agent(AgentInput {
                agent: a,
                step: self.step,
                batch,
                visit: None,
                settle,
                census,
            }));
        }
        self.open = Some(OpenStep {
            step: self.step,
            awaited: contacted.clone(),
            contacted,
            visits: vec![None; self.n],
            held: Vec::new(),
            replies: vec![None; self.n],
            deadline,
        });
        self.phase = Phase::Replies;
        self.try_close();
    }

    /// A further round closed: its envelopes onto the relay by agent id; the next round, or
    /// the step's close.
    fn close_round(&mut self, mut open: OpenStep) {
        let (positions, alive) = self.channel_view();
        let at = self.radio_time(open.step);
        for a in 0..self.n {
            if let Some(reply) = open.replies[a].take() {
                self.relay.post(at, a, reply.out, &positions, &alive);
            }
        }
        let mut event = self.rounds_event.take();
        if let Some(e) = event.as_mut() {
            for (c, &now) in e.contacted.iter_mut().zip(&open.contacted) {
                *c |= now;
            }
        }
        self.round += 1;
        if self.round < self.rounds {
            self.rounds_event = event;
            return self.open_round(open.deadline);
        }
        self.round = 0;
        self.phase = Phase::Closed;
        if let Some(mut e) = event {
            e.channel = self.relay.stats();
            self.out.push_back(Output::Step(e));
        }
    }

    /// A settle step's close: messages onto the relay by agent id; no record.
    fn close_settle(&mut self, mut open: OpenStep) {
        let (positions, alive) = self.channel_view();
        let mut missing = Vec::new();
        for a in 0..self.n {
            match open.replies[a].take() {
                Some(reply) => {
                    let at = self.radio_time(open.step);
                    self.relay.post(at, a, reply.out, &positions, &alive);
                }
                None if open.awaited[a] && self.exists(a) => missing.push(a),
                None => {}
            }
        }
        self.settle_step_closed(!missing.is_empty());
        self.phase = Phase::Closed;
        self.out.push_back(Output::Step(StepEvent {
            step: open.step,
            visits: Vec::new(),
            positions: Vec::new(),
            channel: self.relay.stats(),
            contacted: open.contacted,
            missing,
            settle: true,
        }));
    }
}

fn record(m: &Measurement, next: usize) -> VisitRecord {
    VisitRecord {
        step: m.step,
        agent: m.agent as u16,
        node: m.node as u32,
        value: m.value,
        next: next as u32,
    }
}
