//! The channel between agents in lockstep: how the envelopes sent at step t−1 become the
//! batches of step t. One relay for every driver of the world core (in-process, the world
//! process, tests), so the seeded channel draws are the same wherever a run executes.
//!
//! * [`Relay::Ideal`] (the paper's channel, `[comms]` at its defaults): every envelope sent in
//!   step t−1 goes to every agent at step t, in global send order (agent id, then the order
//!   the agent sent them). One shared batch.
//! * [`Relay::Channel`]: every envelope goes through [`Channel`] (sent with the robots'
//!   positions and the alive mask at the step it was sent; `deliver(step)` gives each
//!   receiver its envelopes in channel order): seeded loss, range, latency, jitter,
//!   duplication, bandwidth and partitions. The batches are per receiver.
//!
//! A receiver's batch never outgrows the byte budget of one frame to an agent: envelopes
//! beyond it wait for the receiver's next batch (in order, counted as deferred). The budget
//! holds two maximal envelopes per agent, so this only happens after long jitter bursts.

use std::sync::Arc;

use swarmrank_agent::wire::{Envelope, MAX_MESSAGE_BYTES, encode, fold_counts};

use crate::channel::{Channel, ChannelStats, CommsConfig};
use crate::faults::FaultAction;

/// Bytes of envelopes one batch may carry in a team of `agents` (what one `down` frame of
/// the world process holds, less its framing).
pub fn batch_budget(agents: usize) -> usize {
    agents * 2 * (MAX_MESSAGE_BYTES + 8)
}

/// What one agent gets in one step, in delivery order.
#[derive(Debug, Clone)]
pub enum Batch {
    /// The same envelopes for everyone (ideal channel).
    Shared(Arc<[Envelope]>),
    /// This agent's own envelopes.
    Own(Vec<Envelope>),
}

impl Batch {
    pub fn empty() -> Batch {
        Batch::Own(Vec::new())
    }
    pub fn as_slice(&self) -> &[Envelope] {
        match self {
            Batch::Shared(all) => all,
            Batch::Own(own) => own,
        }
    }
    pub fn is_empty(&self) -> bool {
        self.as_slice().is_empty()
    }
}

pub enum Relay {
    Ideal {
        /// Envelopes sent since the last [`Relay::take`], in global send order.
        in_flight: Vec<Envelope>,
    },
    Channel {
        channel: Box<Channel>,
        /// Per receiver: envelopes that did not fit the last batch.
        carry: Vec<Vec<Envelope>>,
        budget: usize,
        deferred: u64,
    },
}

impl Relay {
    /// The channel model runs when `comms` is not ideal or `model` asks for it (a plan with
    /// channel faults).
    pub fn new(comms: &CommsConfig, model: bool, seed: u64, agents: usize) -> Relay {
        if comms.is_ideal() && !model {
            Relay::Ideal {
                in_flight: Vec::new(),
            }
        } else {
            Relay::Channel {
                channel: Box::new(Channel::new(comms.clone(), seed, agents)),
                carry: vec![Vec::new(); agents],
                budget: batch_budget(agents),
                deferred: 0,
            }
        }
    }

    /// The channel's clock runs at `rounds` radio rounds per world step ([`Channel::set_rounds`]):
    /// [`Relay::post`] and [`Relay::take`] are then given rounds, not steps. The ideal relay
    /// hands on everything at the next take whatever the clock.
    pub fn set_rounds(&mut self, rounds: u32) {
        if let Relay::Channel { channel, .. } = self {
            channel.set_rounds(rounds);
        }
    }

    /// Agent `sender` sent `out` at `step`; `positions` (metres) and `alive` (who can
    /// receive) are those of `step`.
    pub fn post(
        &mut self,
        step: u64,
        sender: usize,
        out: Vec<Envelope>,
        positions: &[[f64; 2]],
        alive: &[bool],
    ) {
        match self {
            Relay::Ideal { in_flight } => in_flight.extend(out),
            Relay::Channel { channel, .. } => {
                for env in &out {
                    channel.send(step, sender, env, positions, alive);
                }
            }
        }
    }

    /// The batches of `step`, one per agent.
    pub fn take(&mut self, step: u64, agents: usize) -> Vec<Batch> {
        match self {
            Relay::Ideal { in_flight } => {
                let all: Arc<[Envelope]> = std::mem::take(in_flight).into();
                vec![Batch::Shared(all); agents]
            }
            Relay::Channel {
                channel,
                carry,
                budget,
                deferred,
            } => {
                let mut per: Vec<Vec<Envelope>> = carry.iter_mut().map(std::mem::take).collect();
                per.resize(agents, Vec::new());
                for (receiver, env) in channel.deliver(step) {
                    if let Some(b) = per.get_mut(receiver) {
                        b.push(env);
                    }
                }
                for (a, batch) in per.iter_mut().enumerate() {
                    if let Some(rest) = over_budget(batch, *budget) {
                        *deferred += rest.len() as u64;
                        carry[a] = rest;
                    }
                }
                per.into_iter().map(Batch::Own).collect()
            }
        }
    }

    /// A channel fault (partition, loss, range); false if this relay has no channel model.
    pub fn apply(&mut self, action: &FaultAction) -> bool {
        match self {
            Relay::Ideal { .. } => false,
            Relay::Channel { channel, .. } => channel.apply(action),
        }
    }

    /// Drops every envelope still travelling to `agent` (it was killed).
    pub fn forget_receiver(&mut self, agent: usize) {
        if let Relay::Channel { channel, carry, .. } = self {
            channel.forget_receiver(agent);
            if let Some(c) = carry.get_mut(agent) {
                c.clear();
            }
        }
    }

    /// Every envelope still travelling to `receiver`.
    pub fn pending_for(&self, receiver: usize) -> Box<dyn Iterator<Item = &Envelope> + '_> {
        match self {
            Relay::Ideal { in_flight } => Box::new(in_flight.iter()),
            Relay::Channel { channel, carry, .. } => Box::new(
                channel
                    .pending_for(receiver)
                    .chain(carry.get(receiver).into_iter().flatten()),
            ),
        }
    }

    /// Folds the table entries of every envelope still travelling to `receiver` into its
    /// robot-major `counts` as its merge would ([`fold_counts`]).
    pub fn fold_pending(&self, receiver: usize, nodes: usize, counts: &mut [u32]) {
        for env in self.pending_for(receiver) {
            fold_counts(env, receiver, nodes, counts);
        }
    }

    /// Envelopes still travelling to anyone.
    pub fn in_flight(&self) -> usize {
        match self {
            Relay::Ideal { in_flight } => in_flight.len(),
            Relay::Channel { channel, carry, .. } => {
                channel.in_flight() + carry.iter().map(Vec::len).sum::<usize>()
            }
        }
    }

    pub fn stats(&self) -> Option<ChannelStats> {
        match self {
            Relay::Ideal { .. } => None,
            Relay::Channel { channel, .. } => Some(channel.stats()),
        }
    }

    /// Envelopes held back a step because a batch was full.
    pub fn deferred(&self) -> u64 {
        match self {
            Relay::Ideal { .. } => 0,
            Relay::Channel { deferred, .. } => *deferred,
        }
    }
}

/// Splits off the envelopes of `batch` past `budget` bytes (each counted with 8 bytes of
/// framing; at least one envelope always goes). Every envelope is at most
/// [`MAX_MESSAGE_BYTES`], so a batch short enough cannot be over and is not measured.
fn over_budget(batch: &mut Vec<Envelope>, budget: usize) -> Option<Vec<Envelope>> {
    if batch.len() * (MAX_MESSAGE_BYTES + 8) <= budget {
        return None;
    }
    let mut used = 0usize;
    let fit = batch
        .iter()
        .position(|e| {
            used += encode(e).map_or(MAX_MESSAGE_BYTES, |b| b.len()) + 8;
            used > budget
        })
        .unwrap_or(batch.len());
    (fit < batch.len()).then(|| batch.split_off(fit.max(1)))
}
