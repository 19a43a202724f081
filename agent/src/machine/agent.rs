//! One robot: patrol decisions, the data its estimates come from (in fusion mode `replica`
//! its replica of the swarm's statistics table; in mode `gbp` its distributed-GBP state and
//! the statistics it holds), and the three estimators computed side by side on that data.

use std::sync::Arc;

mod gbp_messages;
mod replica_messages;

use serde::{Deserialize, Serialize};

use super::anti_entropy::{AntiEntropy, MAX_DIGEST_ROWS};
use super::gbp_mode::GbpMode;
use super::params::AgentParams;
use crate::estimate::distributed::DistributedError;
use crate::estimate::{
    Estimate, Fusion, FusionMode, ModelFit, Reading, Schedule, SparseStats, StatsTable, means,
};
use crate::map::NodeId;
use crate::patrol::{PatrolContext, PatrolStrategy, make_strategy};
use crate::rng::{SimRng, Stream, rng_for};
use crate::wire::{DropCounters, Envelope, Header, PROTOCOL_VERSION, Payload, decode, encoded_len};

/// The estimators every agent computes on the same data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum EstimatorKind {
    /// Mean of the robots' own estimates, each robot weighted equally.
    Simple,
    /// Robots' estimates weighted by their visit counts (the paper's Eq. 1).
    Weighted,
    /// Gaussian belief propagation on the patrol graph.
    Gbp,
}

impl EstimatorKind {
    pub const ALL: [EstimatorKind; 3] = [
        EstimatorKind::Simple,
        EstimatorKind::Weighted,
        EstimatorKind::Gbp,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            EstimatorKind::Simple => "simple",
            EstimatorKind::Weighted => "weighted",
            EstimatorKind::Gbp => "gbp",
        }
    }
}

/// What an agent did and refused, for the run summary. It also travels in the protocol's
/// telemetry as is (postcard: the fields in declaration order, `dropped` inline), so a field
/// added, removed or moved here changes the link encoding: bump the protocol's `LINK_VERSION`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct AgentCounters {
    pub measurements_taken: u64,
    pub messages_sent: u64,
    pub messages_received: u64,
    /// Measurements of other robots this replica learned from messages.
    pub measurements_learned: u64,
    pub gbp_iterations: u64,
    /// Messages dropped before reaching the state machine (bad bytes, other run or version).
    pub dropped: DropCounters,
    /// Entries inside well-formed messages that were refused (out of range, invalid sums),
    /// and digests of the wrong length.
    pub entries_refused: u64,
    /// Anti-entropy digests (row sums) sent and accepted from peers.
    pub digests_sent: u64,
    pub digests_received: u64,
    /// Entries sent again because a peer's digest showed it behind on their rows.
    pub entries_resent: u64,
    /// Own measurements re-recorded from the journal after a restart (not in
    /// `measurements_taken`: they were taken, and counted, before the crash).
    pub measurements_replayed: u64,
    /// Encoded bytes of every message this agent sent (both fusion modes).
    pub bytes_sent: u64,
    /// Largest fusion state this agent held, in bytes (the replica's table and GBP, or the
    /// distributed-GBP state; see [`Agent::fusion_state_bytes`]).
    pub peak_fusion_bytes: u64,
    /// GBP items sent (fusion mode `gbp`; 0 in replica mode).
    pub gbp_items_sent: u64,
    /// Fusion mode `gbp`: the largest statistics it held besides its fusion state, for the
    /// ledger check and the baselines (bytes of its sparse entries; see
    /// [`Agent::table_bytes`]). 0 in replica mode, where the table is the fusion state.
    pub peak_table_bytes: u64,
}

/// The most new measurements one update pays GBP iterations for (k per measurement). Far above
/// what a message teaches in a run (its own entry plus at most `relay_cap` relayed ones, each a
/// few measurements newer), so it only bounds hostile or corrupt counts.
pub const GBP_MEASUREMENTS_PER_UPDATE: u64 = 1000;

/// What an agent's estimates are computed from, by fusion mode.
#[derive(Debug)]
enum Held {
    /// The replica's table, the model learned from it (κ, noise scale, robust weights) and
    /// GBP on that model.
    Replica(Box<Fusion>),
    /// The distributed-GBP state, and the statistics the robot holds besides it (its own
    /// entries and, at the nodes it owns, the entries it was sent; no R × N table).
    Gbp(Box<GbpMode>),
}

#[derive(Debug)]
pub struct Agent {
    params: AgentParams,
    ctx: Arc<PatrolContext>,
    strategy: Box<dyn PatrolStrategy>,
    rng: SimRng,
    held: Held,
    simple: Vec<Estimate>,
    weighted: Vec<Estimate>,
    gbp_estimates: Vec<Estimate>,
    /// Entries of other robots learned since this robot's last message: (robot, node), in
    /// arrival order without duplicates.
    relay_queue: Vec<(u16, u16)>,
    relay_queued: Vec<bool>,
    anti_entropy: AntiEntropy,
    seq: u64,
    counters: AgentCounters,
}

#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    #[error("agent id {id} is outside a team of {team}")]
    BadId { id: u16, team: usize },
    #[error("patrol: {0}")]
    Patrol(#[from] crate::patrol::PatrolError),
    #[error("model: {0}")]
    Model(#[from] crate::estimate::ModelError),
    #[error("statistics table: {0}")]
    Stats(#[from] crate::estimate::StatsError),
    #[error("graph has {0} nodes; the wire protocol addresses at most 65535")]
    TooManyNodes(usize),
    #[error(
        "anti-entropy digests of a team of {team} do not fit one message (at most {MAX_DIGEST_ROWS} robots)"
    )]
    TeamTooLargeForDigest { team: usize },
    #[error("{0}")]
    Distributed(#[from] DistributedError),
}

impl Agent {
    pub fn new(ctx: &Arc<PatrolContext>, params: AgentParams) -> Result<Agent, AgentError> {
        let graph = ctx.graph();
        let n = graph.node_count();
        if usize::from(params.id) >= params.team_size {
            return Err(AgentError::BadId {
                id: params.id,
                team: params.team_size,
            });
        }
        if n > usize::from(u16::MAX) {
            return Err(AgentError::TooManyNodes(n));
        }
        let me = usize::from(params.id);
        let held = match params.fusion {
            FusionMode::Replica => {
                let table = StatsTable::for_robot(params.team_size, n, me)?;
                Held::Replica(Box::new(Fusion::new(graph, table, params.gbp, params.fit)?))
            }
            FusionMode::Gbp => Held::Gbp(Box::new(GbpMode::new(
                graph,
                params.id,
                params.team_size,
                params.gbp,
                params.fit,
                SparseStats::for_robot(params.team_size, n, me)?,
            )?)),
        };
        let replica = matches!(held, Held::Replica(_));
        // Anti-entropy repairs the replica; in mode `gbp` the messages' refresh does that.
        let anti_entropy_every = if replica {
            params.anti_entropy_every
        } else {
            0
        };
        if anti_entropy_every > 0 && params.team_size > MAX_DIGEST_ROWS {
            return Err(AgentError::TeamTooLargeForDigest {
                team: params.team_size,
            });
        }
        let strategy = make_strategy(
            params.patrol,
            ctx,
            u32::from(params.id),
            &params.patrol_params,
        )?;
        let rng = rng_for(
            params.seed,
            Stream::Patrol {
                agent: u32::from(params.id),
            },
        );
        Ok(Agent {
            ctx: Arc::clone(ctx),
            strategy,
            rng,
            held,
            simple: vec![Estimate::Unknown; n],
            weighted: vec![Estimate::Unknown; n],
            gbp_estimates: vec![Estimate::Unknown; n],
            relay_queue: Vec::new(),
            // Relaying is the replica's; mode `gbp` never queues an entry.
            relay_queued: vec![false; if replica { params.team_size * n } else { 0 }],
            anti_entropy: AntiEntropy::new(
                anti_entropy_every,
                params.anti_entropy_cap,
                params.team_size,
            ),
            seq: 0,
            counters: AgentCounters::default(),
            params,
        })
    }

    pub fn id(&self) -> u16 {
        self.params.id
    }
    pub fn params(&self) -> &AgentParams {
        &self.params
    }
    /// The replica's statistics table (fusion mode `replica`; `None` in mode `gbp`, which
    /// holds [`Agent::held_stats`] instead).
    pub fn replica_table(&self) -> Option<&StatsTable> {
        match &self.held {
            Held::Replica(f) => Some(f.table()),
            Held::Gbp(_) => None,
        }
    }
    /// The replica's statistics table.
    ///
    /// # Panics
    /// In fusion mode `gbp`, which keeps no table: read [`Agent::counts`],
    /// [`Agent::row_sums`] or [`Agent::held_stats`] there.
    pub fn table(&self) -> &StatsTable {
        match &self.held {
            Held::Replica(f) => f.table(),
            Held::Gbp(_) => panic!("fusion mode gbp keeps no statistics table"),
        }
    }
    /// Fusion mode `gbp`: the statistics held besides the distributed state.
    pub fn held_stats(&self) -> Option<&SparseStats> {
        match &self.held {
            Held::Replica(_) => None,
            Held::Gbp(g) => Some(&g.stats),
        }
    }
    /// Nodes of the patrol graph.
    pub fn node_count(&self) -> usize {
        self.ctx.graph().node_count()
    }
    /// How many of each robot's measurements this agent holds, robot-major (`robot * nodes +
    /// node`): what the ledger checks, in either fusion mode.
    pub fn counts(&self) -> Vec<u32> {
        match &self.held {
            Held::Replica(f) => f.table().counts(),
            Held::Gbp(g) => g.stats.counts(),
        }
    }
    /// How many measurements of each robot this agent holds, by robot id.
    pub fn row_sums(&self) -> Vec<u64> {
        match &self.held {
            Held::Replica(f) => f.table().row_sums(),
            Held::Gbp(g) => g.stats.row_sums(),
        }
    }
    pub fn counters(&self) -> &AgentCounters {
        &self.counters
    }
    /// The model this agent's GBP currently solves (κ, noise scale, reliabilities).
    pub fn fit(&self) -> &ModelFit {
        match &self.held {
            Held::Replica(f) => f.fit(),
            Held::Gbp(g) => &g.fit,
        }
    }
    /// The unary factors of that model, one `(P, S)` per node: what the exact solve with
    /// `fit().params()` must be given to be GBP's oracle. In mode `gbp`, the sums of the
    /// entries this robot holds.
    pub fn model_unaries(&self) -> Vec<(f64, f64)> {
        let mut v = vec![(0.0, 0.0); self.node_count()];
        self.model_unaries_into(&mut v);
        v
    }
    /// [`Agent::model_unaries`] into `out` (one entry per node, no allocation).
    pub fn model_unaries_into(&self, out: &mut [(f64, f64)]) {
        match &self.held {
            Held::Replica(f) => f.model_unaries_into(out),
            Held::Gbp(g) => g.model_unaries_into(out),
        }
    }
    /// This robot's measurement σ under the current model (the configured one times the
    /// learned noise scale).
    pub fn sigma(&self) -> f64 {
        self.fit().sigma(self.params.measurement_precision)
    }
    /// The fusion mode this agent runs.
    pub fn fusion_mode(&self) -> FusionMode {
        self.params.fusion
    }

    /// The distributed-GBP state (fusion mode `gbp` only).
    pub fn distributed(&self) -> Option<&crate::estimate::distributed::DistributedGbp> {
        match &self.held {
            Held::Replica(_) => None,
            Held::Gbp(g) => Some(&g.state),
        }
    }

    /// Bytes of fusion state held now: in replica mode the statistics table and GBP's
    /// messages; in mode `gbp` the distributed state (own factors, patch, heard beliefs,
    /// outbox). The sparse statistics that mode `gbp` keeps for the ledger and the baselines
    /// are bookkeeping outside the fusion, reported apart ([`Agent::table_bytes`]).
    pub fn fusion_state_bytes(&self) -> usize {
        match &self.held {
            Held::Gbp(g) => g.state.state_bytes(),
            Held::Replica(f) => {
                f.table().heap_bytes()
                    + f.gbp().heap_bytes()
                    + self.relay_queued.capacity()
                    + self.relay_queue.capacity() * std::mem::size_of::<(u16, u16)>()
            }
        }
    }

    pub fn estimates(&self, kind: EstimatorKind) -> &[Estimate] {
        match kind {
            EstimatorKind::Simple => &self.simple,
            EstimatorKind::Weighted => &self.weighted,
            EstimatorKind::Gbp => &self.gbp_estimates,
        }
    }

    /// The robot stands on `node` at `step` and may already have measured there. Returns the
    /// first target and queues the announcement (and the measurement) in `out`.
    pub fn start(
        &mut self,
        step: u64,
        node: NodeId,
        value: Option<f64>,
        out: &mut Vec<Envelope>,
    ) -> NodeId {
        self.start_with(step, node, value.map(Reading::exact), out)
    }

    /// [`Agent::start`] with a reading that carries its pose variance.
    pub fn start_with(
        &mut self,
        step: u64,
        node: NodeId,
        reading: Option<Reading>,
        out: &mut Vec<Envelope>,
    ) -> NodeId {
        if let Some(r) = reading {
            self.record(node, r);
        }
        let next = self.strategy.first_target(node, step, &mut self.rng);
        self.announce(step, node, next, reading.is_some(), out);
        self.anti_entropy_messages(step, true, out);
        next
    }

    /// The robot reached its target `node` at `step` and measured `value` (knowing exactly
    /// where it stood). Returns the next target and queues the messages to broadcast in `out`.
    pub fn on_arrival(
        &mut self,
        step: u64,
        node: NodeId,
        value: f64,
        out: &mut Vec<Envelope>,
    ) -> NodeId {
        self.on_reading(step, node, Reading::exact(value), out)
    }

    /// The robot believes it reached its target `node` at `step` and took `reading` there.
    pub fn on_reading(
        &mut self,
        step: u64,
        node: NodeId,
        reading: Reading,
        out: &mut Vec<Envelope>,
    ) -> NodeId {
        self.record(node, reading);
        let next = self.strategy.on_arrival(node, step, &mut self.rng);
        self.announce(step, node, next, true, out);
        self.anti_entropy_messages(step, false, out);
        next
    }

    /// An exchange round without an arrival (the world core's rounds): in fusion mode `gbp`
    /// the GBP items that moved since last sent (an owner announces its beliefs and edge
    /// messages every round, not only at its robot's visits, see docs/fusion.md); nothing in
    /// the replica, which speaks only at visits.
    pub fn tick(&mut self, step: u64, out: &mut Vec<Envelope>) {
        self.send_gbp_due(step, out);
    }

    /// After the patrol (the settle phase): no arrival, only anti-entropy — a digest when due
    /// and the resends peers' digests asked for — so lost messages are made up before the
    /// tables are checked.
    pub fn settle(&mut self, step: u64, out: &mut Vec<Envelope>) {
        self.send_gbp(step, out);
        self.anti_entropy_messages(step, false, out);
    }

    /// Decodes a peer's bytes; a message that does not decode, or belongs to another run or
    /// protocol version, is dropped and counted — never an error for the caller.
    pub fn on_bytes(&mut self, step: u64, bytes: &[u8]) {
        match decode(bytes, self.params.run_id) {
            Ok(env) => self.on_message(step, &env),
            Err(e) => self.counters.dropped.count(&e),
        }
    }

    /// Handles a decoded peer message (own messages echoed back are ignored).
    pub fn on_message(&mut self, step: u64, env: &Envelope) {
        if env.header.run_id != self.params.run_id || env.header.version != PROTOCOL_VERSION {
            self.counters.dropped.count(&match env.header.version {
                PROTOCOL_VERSION => crate::wire::DecodeError::WrongRun {
                    found: env.header.run_id,
                    expected: self.params.run_id,
                },
                found => crate::wire::DecodeError::WrongVersion { found },
            });
            return;
        }
        let sender = env.header.sender;
        if sender == self.params.id {
            return;
        }
        self.counters.messages_received += 1;
        match &env.payload {
            Payload::Visit { node, next } => {
                let (node, next) = (usize::from(*node), usize::from(*next));
                let n = self.node_count();
                if node < n && next < n {
                    self.strategy
                        .on_peer_visit(u32::from(sender), node, next, step);
                } else {
                    self.counters.entries_refused += 1;
                }
            }
            Payload::Stats { entries } if self.is_replica() => self.merge_entries(entries),
            Payload::Digest { rows } if self.is_replica() => self.on_digest(rows),
            Payload::Gbp { hello, items } if !self.is_replica() => {
                self.on_gbp(step, &env.header, *hello, items);
            }
            // A message of the other fusion mode (a misconfigured peer): refused, counted.
            _ => self.counters.entries_refused += 1,
        }
    }

    /// Re-records one of this robot's own measurements taken before a restart (from its
    /// journal, in the order taken): into its row, baselines and GBP exactly as when it was
    /// taken, but without queuing any message — peers either have it or will be told by
    /// anti-entropy. Replaying a robot's journal into a fresh agent rebuilds its own row bit
    /// for bit. Returns whether the value was recorded (a node outside the graph or a
    /// non-finite value is not data, as in [`Agent::on_arrival`]).
    pub fn replay_own(&mut self, node: NodeId, value: f64) -> bool {
        self.replay_reading(node, Reading::exact(value))
    }

    /// [`Agent::replay_own`] of a reading with its pose variance (a journal record).
    pub fn replay_reading(&mut self, node: NodeId, reading: Reading) -> bool {
        let recorded = self.record_in_table(node, reading);
        if recorded {
            self.counters.measurements_replayed += 1;
        }
        recorded
    }

    fn record(&mut self, node: NodeId, reading: Reading) {
        if self.record_in_table(node, reading) {
            self.counters.measurements_taken += 1;
        }
    }

    fn record_in_table(&mut self, node: NodeId, reading: Reading) -> bool {
        let me = usize::from(self.params.id);
        let precision = self.params.measurement_precision;
        let recorded = match &mut self.held {
            Held::Replica(f) => f.record_reading(me, node, reading, precision).is_ok(),
            Held::Gbp(g) => {
                let ok = g
                    .stats
                    .record_reading(node, reading.value, precision, reading.pose_var)
                    .is_ok();
                if ok {
                    // The statistics took it, so it is data: node in range, value and
                    // precision finite.
                    let _ = g.state.record_own(node, reading.value, precision);
                }
                ok
            }
        };
        if !recorded {
            // Only a non-finite value or pose variance reaches here from a visit (node and
            // precision are checked at start): a broken sensor reading is not data.
            return false;
        }
        self.refresh_baselines(node);
        self.run_gbp(1);
        self.note_fusion_size();
        true
    }

    fn is_replica(&self) -> bool {
        matches!(self.held, Held::Replica(_))
    }

    /// Recomputes the baselines at `node` (GBP's factor there is the fusion's business).
    pub(super) fn refresh_baselines(&mut self, node: NodeId) {
        (self.simple[node], self.weighted[node]) = match &self.held {
            Held::Replica(f) => (
                means::simple_mean_at(f.table(), node),
                means::visit_weighted_mean_at(f.table(), node),
            ),
            Held::Gbp(g) => Self::gbp_baselines(g, node),
        };
    }

    fn run_gbp(&mut self, new_measurements: u64) {
        let fusion = match &mut self.held {
            Held::Replica(f) => f,
            Held::Gbp(g) => {
                let report = g.state.update(self.params.schedule);
                self.counters.gbp_iterations += u64::from(report.iterations);
                g.estimates_into(&mut self.gbp_estimates);
                return;
            }
        };
        let schedule = match self.params.schedule {
            Schedule::PerMeasurement(k) => {
                // A peer's entry can claim any count up to u32::MAX: without a cap one 40-byte
                // message would buy billions of iterations (minutes of work).
                let n = u64::from(k)
                    .saturating_mul(new_measurements.min(GBP_MEASUREMENTS_PER_UPDATE))
                    .min(u64::from(u32::MAX));
                Schedule::PerMeasurement(n as u32)
            }
            s @ Schedule::UntilConverged { .. } => s,
        };
        let report = fusion.update(self.ctx.graph(), schedule);
        self.counters.gbp_iterations += u64::from(report.iterations);
        fusion.gbp().estimates_into(&mut self.gbp_estimates);
    }

    /// Queues one message with the next header, counting it and its encoded bytes.
    pub(super) fn send(&mut self, step: u64, payload: Payload, out: &mut Vec<Envelope>) {
        let header = self.header(step);
        let env = Envelope { header, payload };
        self.counters.bytes_sent += encoded_len(&env).map_or(0, |n| n as u64);
        self.counters.messages_sent += 1;
        out.push(env);
    }

    fn header(&mut self, step: u64) -> Header {
        let h = Header {
            version: PROTOCOL_VERSION,
            run_id: self.params.run_id,
            sender: self.params.id,
            seq: self.seq,
            step,
        };
        self.seq += 1;
        h
    }
}
