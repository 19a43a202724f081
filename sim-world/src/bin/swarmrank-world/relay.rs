//! The channel between agents in lockstep: how the envelopes of step t−1 become the batches of
//! step t.
//!
//! * [`Relay::Ideal`] (the paper's channel, `[comms]` at its defaults): every envelope sent in
//!   step t−1 goes to every agent at step t, as the agent encoded it, in global send order.
//!   One shared batch; the world never decodes an envelope.
//! * [`Relay::Channel`]: the world decodes each envelope and puts it through
//!   [`Channel`] exactly as `coordinator/src/run/swarm.rs` does in process (sent with the
//!   robots' positions and the alive mask of the step it was sent; `deliver(step)` gives each
//!   receiver its envelopes in channel order), so the seeded loss, range, latency, jitter,
//!   duplication, bandwidth and partition draws are the same as `swarmrank run`'s. The
//!   batches are per receiver. An envelope that does not decode cannot go through the channel:
//!   it is dropped and counted ([`Relay::undecodable`]).
//!
//! A receiver's batch never outgrows one `down` frame: envelopes beyond the byte budget wait
//! for the receiver's next batch (in order, counted as deferred). With the QoS sizes of
//! `SwarmQos` this only happens after long jitter bursts; it keeps a frame from failing to
//! send.

use swarmrank_agent::wire::{Envelope, decode, encode, fold_counts};
use swarmrank_sim_world::channel::{Channel, ChannelStats, CommsConfig};
use swarmrank_sim_world::faults::FaultAction;

/// What one step delivers.
pub enum Batches {
    /// Every agent gets the same envelopes.
    Shared(Vec<Vec<u8>>),
    /// `per_agent[a]`: agent a's envelopes, in delivery order.
    PerAgent(Vec<Vec<Vec<u8>>>),
}

impl Batches {
    pub fn for_agent(&self, a: usize) -> &[Vec<u8>] {
        match self {
            Batches::Shared(all) => all,
            Batches::PerAgent(per) => per.get(a).map_or(&[], Vec::as_slice),
        }
    }
}

pub enum Relay {
    Ideal {
        /// Envelopes of the step being closed, in global send order.
        in_flight: Vec<Vec<u8>>,
        run_id: u64,
    },
    Channel {
        channel: Box<Channel>,
        run_id: u64,
        /// Per receiver: envelopes that did not fit the last batch.
        carry: Vec<Vec<Vec<u8>>>,
        budget: usize,
        undecodable: u64,
        deferred: u64,
    },
}

impl Relay {
    /// `budget`: bytes of envelopes one batch may carry. The channel model runs when `comms`
    /// is not ideal or `model` asks for it (a plan with channel faults).
    pub fn new(
        comms: &CommsConfig,
        model: bool,
        seed: u64,
        agents: usize,
        run_id: u64,
        budget: usize,
    ) -> Self {
        if comms.is_ideal() && !model {
            Relay::Ideal {
                in_flight: Vec::new(),
                run_id,
            }
        } else {
            Relay::Channel {
                channel: Box::new(Channel::new(comms.clone(), seed, agents)),
                run_id,
                carry: vec![Vec::new(); agents],
                budget,
                undecodable: 0,
                deferred: 0,
            }
        }
    }

    /// Agent `sender` sent `out` at `step`. `positions` and `alive` are only read by the
    /// channel model (the robots' positions in metres and who can receive, at `step`).
    pub fn post(
        &mut self,
        step: u64,
        sender: usize,
        out: Vec<Vec<u8>>,
        positions: &dyn Fn() -> Vec<[f64; 2]>,
        alive: &[bool],
    ) {
        match self {
            Relay::Ideal { in_flight, .. } => in_flight.extend(out),
            Relay::Channel {
                channel,
                run_id,
                undecodable,
                ..
            } => {
                if out.is_empty() {
                    return;
                }
                let pos = positions();
                for bytes in out {
                    match decode(&bytes, *run_id) {
                        Ok(env) => channel.send(step, sender, &env, &pos, alive),
                        Err(_) => *undecodable += 1,
                    }
                }
            }
        }
    }

    /// The batches of `step` (ideal: what was posted since the last call).
    pub fn take(&mut self, step: u64, agents: usize) -> Batches {
        match self {
            Relay::Ideal { in_flight, .. } => Batches::Shared(std::mem::take(in_flight)),
            Relay::Channel {
                channel,
                carry,
                budget,
                deferred,
                ..
            } => {
                let mut per: Vec<Vec<Vec<u8>>> = carry.iter_mut().map(std::mem::take).collect();
                per.resize(agents, Vec::new());
                for (receiver, env) in channel.deliver(step) {
                    if let (Some(b), Ok(bytes)) = (per.get_mut(receiver), encode(&env)) {
                        b.push(bytes);
                    }
                }
                for (a, batch) in per.iter_mut().enumerate() {
                    let mut used = 0usize;
                    let fit = batch
                        .iter()
                        .position(|e| {
                            used += e.len() + 8;
                            used > *budget
                        })
                        .unwrap_or(batch.len());
                    if fit < batch.len() {
                        let rest = batch.split_off(fit.max(1));
                        *deferred += rest.len() as u64;
                        carry[a] = rest;
                    }
                }
                Batches::PerAgent(per)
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

    /// Folds the table entries of every envelope still travelling to `receiver` into its
    /// robot-major `counts` as its merge would (max count per entry; its own row and its own
    /// messages skipped): the run stops, the radio does not. The same rule as the in-process
    /// run's ledger check (`coordinator/src/run/ledger.rs`).
    pub fn settle(&self, receiver: usize, nodes: usize, counts: &mut [u32]) {
        let mut fold = |env: &Envelope| fold_counts(env, receiver, nodes, counts);
        match self {
            Relay::Ideal { in_flight, run_id } => {
                for bytes in in_flight {
                    if let Ok(env) = decode(bytes, *run_id) {
                        fold(&env);
                    }
                }
            }
            Relay::Channel {
                channel,
                carry,
                run_id,
                ..
            } => {
                for env in channel.pending_for(receiver) {
                    fold(env);
                }
                for bytes in carry.get(receiver).into_iter().flatten() {
                    if let Ok(env) = decode(bytes, *run_id) {
                        fold(&env);
                    }
                }
            }
        }
    }

    pub fn stats(&self) -> Option<ChannelStats> {
        match self {
            Relay::Ideal { .. } => None,
            Relay::Channel { channel, .. } => Some(channel.stats()),
        }
    }

    /// Envelopes the channel model could not decode (dropped).
    pub fn undecodable(&self) -> u64 {
        match self {
            Relay::Ideal { .. } => 0,
            Relay::Channel { undecodable, .. } => *undecodable,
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
