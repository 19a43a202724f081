//! The channel's state: messages in flight and what it dropped, and the run-time changes a
//! fault plan makes to it (loss, range, partitions without a fixed end, dropping what is queued
//! for a killed receiver).

use std::collections::BTreeMap;

use rand::RngExt;
use swarmrank_agent::rng::{SimRng, Stream, rng_for};
use swarmrank_agent::wire::{Envelope, encode};

use super::comms::{CommsConfig, Partition};
use crate::faults::FaultAction;
/// The channel's totals: defined in the protocol (the world reports them to the coordinator
/// in each step record), re-exported here where the channel keeps them.
pub use swarmrank_protocol::channel_stats::ChannelStats;

pub struct Channel {
    cfg: CommsConfig,
    rng: SimRng,
    /// Delivery step → (receiver, arrival order, message).
    in_flight: BTreeMap<u64, Vec<(usize, u64, Envelope)>>,
    order: u64,
    /// Bytes sent by each agent in the current step.
    sent_bytes: Vec<u64>,
    sent_step: u64,
    stats: ChannelStats,
    /// Partitions started at run time, by id, until healed (id order: deterministic).
    runtime_partitions: BTreeMap<u32, Partition>,
    /// Radio rounds per world step (see [`Channel::set_rounds`]).
    rounds: u64,
}

impl Channel {
    pub fn new(cfg: CommsConfig, seed: u64, agents: usize) -> Channel {
        Channel {
            cfg,
            rng: rng_for(seed, Stream::Channel),
            in_flight: BTreeMap::new(),
            order: 0,
            sent_bytes: vec![0; agents],
            sent_step: 0,
            stats: ChannelStats::default(),
            runtime_partitions: BTreeMap::new(),
            rounds: 1,
        }
    }

    /// The channel's clock runs at `rounds` radio rounds per world step: the `step` of
    /// [`Channel::send`] and [`Channel::deliver`] is then a round, `world step × rounds +
    /// round`. A message sent in one round arrives in the next (plus the latency and jitter,
    /// which stay in world steps); the bandwidth cap and the partitions stay per world step.
    /// With 1 (the default) rounds are world steps.
    pub fn set_rounds(&mut self, rounds: u32) {
        self.rounds = u64::from(rounds.max(1));
    }

    /// The loss probability from now on (a probability; the plan validated it).
    pub fn set_loss(&mut self, loss: f64) {
        self.cfg.loss = loss;
    }

    /// The range from now on (`None`: global).
    pub fn set_range(&mut self, range_m: Option<f64>) {
        self.cfg.range_m = range_m;
    }

    /// From now on, `groups` cannot hear each other and agents in no group hear nobody, until
    /// [`Channel::heal_partition`] with the same id (starting an id again replaces it).
    pub fn start_partition(&mut self, id: u32, groups: Vec<Vec<usize>>) {
        self.runtime_partitions.insert(
            id,
            Partition {
                groups,
                from: 0,
                until: u64::MAX,
            },
        );
    }

    /// Ends the run-time partition `id` (nothing if there is none).
    pub fn heal_partition(&mut self, id: u32) {
        self.runtime_partitions.remove(&id);
    }

    /// Carries out the channel's kinds of fault action (loss, range, partitions); false for
    /// every other kind, which is not the channel's business.
    pub fn apply(&mut self, action: &FaultAction) -> bool {
        match action {
            FaultAction::SetLoss { loss } => self.set_loss(*loss),
            FaultAction::SetRange { range_m } => self.set_range(*range_m),
            FaultAction::PartitionStart { id, groups } => self.start_partition(*id, groups.clone()),
            FaultAction::PartitionHeal { id } => self.heal_partition(*id),
            _ => return false,
        }
        true
    }

    /// Drops every message still travelling to `receiver` (a killed process loses what was in
    /// flight to it); returns how many, also counted in `dropped_dead`.
    pub fn forget_receiver(&mut self, receiver: usize) -> u64 {
        let mut n = 0;
        for queue in self.in_flight.values_mut() {
            let before = queue.len();
            queue.retain(|(r, _, _)| *r != receiver);
            n += (before - queue.len()) as u64;
        }
        self.in_flight.retain(|_, q| !q.is_empty());
        self.stats.dropped_dead += n;
        n
    }

    pub fn stats(&self) -> ChannelStats {
        self.stats
    }

    /// The messages still travelling to `receiver`, in delivery order (what it would get if
    /// the run went on: the ledger check counts them as delivered).
    pub fn pending_for(&self, receiver: usize) -> impl Iterator<Item = &Envelope> {
        self.in_flight
            .values()
            .flat_map(move |q| q.iter().filter(move |(r, _, _)| *r == receiver))
            .map(|(_, _, env)| env)
    }

    /// Messages still travelling (e.g. for a test's "heal then drain").
    pub fn in_flight(&self) -> usize {
        self.in_flight.values().map(Vec::len).sum()
    }

    /// Agent `sender` broadcasts `env` at `step`; `positions[a]` is agent a's position in metres
    /// and `alive[a]` whether it can receive.
    pub fn send(
        &mut self,
        step: u64,
        sender: usize,
        env: &Envelope,
        positions: &[[f64; 2]],
        alive: &[bool],
    ) {
        let (round, step) = (step, step / self.rounds);
        if step != self.sent_step {
            self.sent_step = step;
            self.sent_bytes.iter_mut().for_each(|b| *b = 0);
        }
        if let Some(cap) = self.cfg.bandwidth_bytes_per_step {
            let size = encode(env).map_or(u64::MAX, |b| b.len() as u64);
            let used = &mut self.sent_bytes[sender];
            if used.saturating_add(size) > cap {
                self.stats.dropped_bandwidth += 1;
                return;
            }
            *used += size;
        }
        for receiver in 0..positions.len() {
            if receiver == sender {
                continue;
            }
            if !alive[receiver] {
                self.stats.dropped_dead += 1;
                continue;
            }
            if self
                .cfg
                .partitions
                .iter()
                .chain(self.runtime_partitions.values())
                .any(|p| p.blocks(step, sender, receiver))
            {
                self.stats.dropped_partition += 1;
                continue;
            }
            if let Some(r) = self.cfg.range_m {
                let (a, b) = (positions[sender], positions[receiver]);
                if (a[0] - b[0]).hypot(a[1] - b[1]) > r {
                    self.stats.dropped_range += 1;
                    continue;
                }
            }
            if self.cfg.loss > 0.0 && self.rng.random_bool(self.cfg.loss) {
                self.stats.dropped_loss += 1;
                continue;
            }
            let jitter = if self.cfg.jitter_steps > 0 {
                self.rng.random_range(0..=self.cfg.jitter_steps)
            } else {
                0
            };
            let late = (u64::from(self.cfg.latency_steps) + u64::from(jitter)) * self.rounds;
            let at = round + 1 + late;
            self.push(at, receiver, env.clone());
            if self.cfg.duplicate > 0.0 && self.rng.random_bool(self.cfg.duplicate) {
                self.stats.duplicated += 1;
                self.push(at + self.rounds, receiver, env.clone());
            }
        }
    }

    fn push(&mut self, at: u64, receiver: usize, env: Envelope) {
        self.order += 1;
        self.in_flight
            .entry(at)
            .or_default()
            .push((receiver, self.order, env));
    }

    /// Every message due at or before `step`, as (receiver, message), ordered by receiver and
    /// then by the order they were put on the channel.
    pub fn deliver(&mut self, step: u64) -> Vec<(usize, Envelope)> {
        let later = self.in_flight.split_off(&(step + 1));
        let due = std::mem::replace(&mut self.in_flight, later);
        let mut out: Vec<(usize, u64, Envelope)> = due.into_values().flatten().collect();
        out.sort_by_key(|(r, o, _)| (*r, *o));
        self.stats.delivered += out.len() as u64;
        out.into_iter().map(|(r, _, e)| (r, e)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::super::comms::Partition;
    use super::*;
    use swarmrank_agent::wire::{Header, PROTOCOL_VERSION, Payload};

    fn env(sender: u16, seq: u64) -> Envelope {
        Envelope {
            header: Header {
                version: PROTOCOL_VERSION,
                run_id: 1,
                sender,
                seq,
                step: 0,
            },
            payload: Payload::Visit { node: 1, next: 2 },
        }
    }

    const POS: [[f64; 2]; 3] = [[0.0, 0.0], [3.0, 0.0], [10.0, 0.0]];
    const ALIVE: [bool; 3] = [true, true, true];

    #[test]
    fn ideal_channel_delivers_next_step_to_everyone_else_in_order() {
        let mut c = Channel::new(CommsConfig::default(), 1, 3);
        c.send(5, 0, &env(0, 0), &POS, &ALIVE);
        c.send(5, 2, &env(2, 0), &POS, &ALIVE);
        assert!(c.deliver(5).is_empty());
        let got: Vec<(usize, u16)> = c
            .deliver(6)
            .into_iter()
            .map(|(r, e)| (r, e.header.sender))
            .collect();
        assert_eq!(got, vec![(0, 2), (1, 0), (1, 2), (2, 0)]);
    }

    #[test]
    fn range_partition_and_dead_receivers_drop() {
        let cfg = CommsConfig {
            range_m: Some(5.0),
            partitions: vec![Partition {
                groups: vec![vec![0], vec![1, 2]],
                from: 10,
                until: 20,
            }],
            ..CommsConfig::default()
        };
        let mut c = Channel::new(cfg, 1, 3);
        c.send(1, 0, &env(0, 0), &POS, &ALIVE); // 1 in range, 2 out of range
        assert_eq!(
            c.deliver(2).iter().map(|(r, _)| *r).collect::<Vec<_>>(),
            vec![1]
        );
        c.send(12, 0, &env(0, 1), &POS, &ALIVE); // partitioned from 1
        c.send(12, 1, &env(1, 0), &POS, &[true, true, false]); // 0 partitioned, 2 dead
        assert!(c.deliver(13).is_empty());
        c.send(20, 0, &env(0, 2), &POS, &ALIVE); // healed
        assert_eq!(c.deliver(21).len(), 1);
        let s = c.stats();
        assert_eq!((s.dropped_range, s.dropped_partition), (2, 3));
    }

    #[test]
    fn loss_rate_and_determinism() {
        let cfg = CommsConfig {
            loss: 0.5,
            jitter_steps: 3,
            duplicate: 0.1,
            ..CommsConfig::default()
        };
        let run = || {
            let mut c = Channel::new(cfg.clone(), 9, 3);
            let mut got = Vec::new();
            for step in 0..2000 {
                c.send(step, 0, &env(0, step), &POS, &ALIVE);
                got.extend(c.deliver(step).into_iter().map(|(r, e)| (r, e.header.seq)));
            }
            (got, c.stats())
        };
        let (a, sa) = run();
        let (b, _) = run();
        assert_eq!(a, b, "same seed, same deliveries");
        let sent = 2.0 * 2000.0;
        let lost = sa.dropped_loss as f64 / sent;
        assert!((lost - 0.5).abs() < 0.05, "loss rate {lost}");
        assert!(sa.duplicated > 0);
        // Jitter reorders: some receiver sees a lower seq after a higher one.
        assert!(a.windows(2).any(|w| w[0].0 == w[1].0 && w[1].1 < w[0].1));
    }

    #[test]
    fn bandwidth_cap_drops_the_excess() {
        let size = encode(&env(0, 0)).unwrap().len() as u64;
        let cfg = CommsConfig {
            bandwidth_bytes_per_step: Some(2 * size),
            ..CommsConfig::default()
        };
        let mut c = Channel::new(cfg, 1, 3);
        for seq in 0..3 {
            c.send(1, 0, &env(0, seq), &POS, &ALIVE);
        }
        assert_eq!(c.stats().dropped_bandwidth, 1);
        c.send(2, 0, &env(0, 3), &POS, &ALIVE); // a new step, a new budget
        assert_eq!(c.stats().dropped_bandwidth, 1);
    }

    #[test]
    fn validation_names_the_key() {
        let bad = CommsConfig {
            loss: 1.5,
            ..CommsConfig::default()
        };
        assert!(bad.validate(3).unwrap_err().contains("comms.loss"));
        let bad = CommsConfig {
            range_m: Some(-1.0),
            ..CommsConfig::default()
        };
        assert!(bad.validate(3).unwrap_err().contains("comms.range_m"));
        let bad = CommsConfig {
            partitions: vec![Partition {
                groups: vec![vec![0], vec![7]],
                from: 1,
                until: 2,
            }],
            ..CommsConfig::default()
        };
        assert!(bad.validate(3).unwrap_err().contains("agent 7"));
    }
}
