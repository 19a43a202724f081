//! Generators for the wire target: envelopes (plausible and hostile), their encodings with
//! bytes flipped/truncated/extended, and raw bytes; and agents built like the in-process swarm
//! builds them (`resolve` on the lobby map, then `Agent::new` per agent).

use std::sync::Arc;

use proptest::prelude::*;
use swarmrank_agent::estimate::stats_table::MAX_PEER_SUM;
use swarmrank_agent::estimate::{Entry, Estimate};
use swarmrank_agent::machine::{Agent, AgentParams, EstimatorKind};
use swarmrank_agent::patrol::PatrolContext;
use swarmrank_agent::wire::{Envelope, Header, PROTOCOL_VERSION, Payload, WireEntry};
use swarmrank_coordinator::config::RunConfig;
use swarmrank_coordinator::run::resolve;

use super::mutate::{ByteEdit, apply_byte_edits, byte_edit};

pub const TEAM: usize = 4;
/// Nodes of the lobby map (checked when the fixtures are built).
pub const LOBBY_NODES: u16 = 14;
/// In a generated header, run id 0 stands for "the receiver's run id" (real ids are FNV hashes
/// of the config, never 0), so most messages get past the run check.
pub const RECEIVER_RUN: u64 = 0;

/// One resolved lobby run: what `Swarm::new` needs to build its agents.
pub struct Fixture {
    pub label: &'static str,
    pub ctx: Arc<PatrolContext>,
    pub params: Vec<AgentParams>,
    pub starts: Vec<usize>,
    pub nodes: usize,
}

/// A run per patrol strategy, with the other estimator switches varied along.
pub fn fixtures() -> Vec<Fixture> {
    const CONFIGS: [(&str, &str); 6] = [
        ("sebs", ""),
        ("gbs", "[estimators]\nrelay = false\n"),
        (
            "cgg",
            "[estimators]\ngbp_iterations = \"until-converged\"\ngbp_max_iterations = 200\n",
        ),
        // One GBP sweep per message (0 is refused: GBP would never run).
        ("rand", "[estimators]\ngbp_iterations = 1\n"),
        ("cr", "[noise]\nmisorder = 0.0\n"),
        ("hcr", "[estimators]\nmeasurement_precision = 1.0\n"),
    ];
    CONFIGS
        .iter()
        .map(|&(patrol, extra)| {
            let mut cfg = RunConfig::from_toml_str(extra).expect("fixture config");
            cfg.map = "lobby".into();
            cfg.agents = TEAM;
            cfg.patrol = patrol.into();
            let run = resolve(&cfg).expect("resolving the lobby fixture");
            assert_eq!(run.bundle.graph.node_count(), usize::from(LOBBY_NODES));
            Fixture {
                label: patrol,
                ctx: run.ctx.clone(),
                params: run.agent_params.clone(),
                starts: run.start_nodes.clone(),
                nodes: run.bundle.graph.node_count(),
            }
        })
        .collect()
}

/// Floats that break sums: NaN, ±inf, ±0, subnormals, ±MAX, negatives, anything.
pub fn hostile_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => 0.0..50.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(-0.0),
        1 => Just(5e-324),
        1 => prop_oneof![Just(f64::MAX), Just(-f64::MAX), Just(1e300), Just(-1e300), Just(1e-300)],
        1 => -1e6..0.0f64,
        1 => any::<f64>(),
    ]
}

fn robot() -> impl Strategy<Value = u16> {
    prop_oneof![6 => 0..TEAM as u16, 1 => TEAM as u16..8, 1 => any::<u16>()]
}

fn node() -> impl Strategy<Value = u16> {
    prop_oneof![
        6 => 0..LOBBY_NODES,
        1 => LOBBY_NODES..LOBBY_NODES + 4,
        1 => Just(u16::MAX),
        1 => any::<u16>(),
    ]
}

fn count() -> impl Strategy<Value = u32> {
    prop_oneof![
        5 => 1..20u32,
        1 => Just(0),
        1 => Just(u32::MAX),
        1 => any::<u32>(),
    ]
}

fn stamp() -> impl Strategy<Value = u64> {
    prop_oneof![5 => 0..200u64, 1 => Just(u64::MAX), 1 => any::<u64>()]
}

/// An entry that passes the table's consistency checks (finite sums, stamp ≥ count).
fn plausible_entry() -> impl Strategy<Value = WireEntry> {
    (
        robot(),
        node(),
        1..40u32,
        0.1..400.0f64,
        -2.0..3.0f64,
        0..100u64,
    )
        .prop_map(|(robot, node, count, p, mean, extra)| {
            let prec_sum = f64::from(count) * p;
            WireEntry {
                pose_var_sum: 0.0,
                robot,
                node,
                count,
                prec_sum,
                weighted_sum: prec_sum * mean,
                sq_sum: prec_sum * mean * mean + 0.01,
                stamp: u64::from(count) + extra,
            }
        })
}

/// Every field independently hostile.
fn hostile_entry() -> impl Strategy<Value = WireEntry> {
    (
        robot(),
        node(),
        count(),
        hostile_f64(),
        hostile_f64(),
        hostile_f64(),
        stamp(),
    )
        .prop_map(
            |(robot, node, count, prec_sum, weighted_sum, sq_sum, stamp)| WireEntry {
                pose_var_sum: 0.0,
                robot,
                node,
                count,
                prec_sum,
                weighted_sum,
                sq_sum,
                stamp,
            },
        )
}

fn entry() -> impl Strategy<Value = WireEntry> {
    prop_oneof![1 => plausible_entry(), 1 => hostile_entry()]
}

pub fn envelope() -> impl Strategy<Value = Envelope> {
    let header = (
        prop_oneof![9 => Just(PROTOCOL_VERSION), 1 => any::<u16>()],
        prop_oneof![9 => Just(RECEIVER_RUN), 1 => any::<u64>()],
        prop_oneof![8 => 0..TEAM as u16 + 1, 1 => any::<u16>()],
        any::<u64>(),
        prop_oneof![3 => 0..10_000u64, 1 => any::<u64>()],
    )
        .prop_map(|(version, run_id, sender, seq, step)| Header {
            version,
            run_id,
            sender,
            seq,
            step,
        });
    let entries = prop_oneof![
        8 => prop::collection::vec(entry(), 0..8),
        1 => prop::collection::vec(entry(), 60..130),
    ];
    let payload = prop_oneof![
        1 => (node(), node()).prop_map(|(node, next)| Payload::Visit { node, next }),
        3 => entries.prop_map(|entries| Payload::Stats { entries }),
        // Anti-entropy digests: mostly one row sum per team member, sometimes a wrong length.
        1 => prop_oneof![
            4 => prop::collection::vec(any::<u64>(), TEAM..=TEAM),
            1 => prop::collection::vec(any::<u64>(), 0..600),
        ]
        .prop_map(|rows| Payload::Digest { rows }),
    ];
    (header, payload).prop_map(|(header, payload)| Envelope { header, payload })
}

/// How a hostile message reaches the agent.
#[derive(Debug, Clone)]
pub enum Delivery {
    /// Straight to `on_message` (a transport that decodes elsewhere).
    Decoded(Envelope),
    /// Encoded, then damaged, then `on_bytes`.
    Encoded(Envelope, Vec<ByteEdit>),
    /// Random bytes to `on_bytes`.
    Raw(Vec<u8>),
}

pub fn delivery() -> impl Strategy<Value = Delivery> {
    prop_oneof![
        3 => envelope().prop_map(Delivery::Decoded),
        2 => envelope().prop_map(|e| Delivery::Encoded(e, Vec::new())),
        3 => (envelope(), prop::collection::vec(byte_edit(), 1..6))
            .prop_map(|(e, b)| Delivery::Encoded(e, b)),
        1 => prop::collection::vec(any::<u8>(), 0..300).prop_map(Delivery::Raw),
        1 => prop::collection::vec(any::<u8>(), 4000..4200).prop_map(Delivery::Raw),
    ]
}

/// The template with the receiver's run id filled in.
pub fn for_run(env: &Envelope, run_id: u64) -> Envelope {
    let mut e = env.clone();
    if e.header.run_id == RECEIVER_RUN {
        e.header.run_id = run_id;
    }
    e
}

/// The bytes a delivery puts on the wire (`None`: a decoded delivery, or an envelope too big
/// to encode, which is then handed over decoded).
pub fn wire_bytes(d: &Delivery, run_id: u64) -> Option<Vec<u8>> {
    match d {
        Delivery::Decoded(_) => None,
        Delivery::Encoded(env, edits) => swarmrank_agent::wire::encode(&for_run(env, run_id))
            .ok()
            .map(|b| apply_byte_edits(&b, edits)),
        Delivery::Raw(b) => Some(b.clone()),
    }
}

pub fn deliver(agent: &mut Agent, step: u64, d: &Delivery, run_id: u64) {
    match (d, wire_bytes(d, run_id)) {
        (_, Some(bytes)) => agent.on_bytes(step, &bytes),
        (Delivery::Decoded(env) | Delivery::Encoded(env, _), None) => {
            agent.on_message(step, &for_run(env, run_id))
        }
        (Delivery::Raw(_), None) => unreachable!(),
    }
}

/// The table's own consistency rule for an entry received from a peer (what `merge_one`
/// accepts).
pub fn entry_is_consistent(e: &Entry) -> bool {
    if e.count == 0 {
        return e.prec_sum == 0.0 && e.weighted_sum == 0.0 && e.sq_sum == 0.0 && e.stamp == 0;
    }
    e.prec_sum > 0.0
        && e.prec_sum <= MAX_PEER_SUM
        && e.weighted_sum.abs() <= MAX_PEER_SUM
        && e.sq_sum >= 0.0
        && e.sq_sum <= MAX_PEER_SUM
        && e.stamp >= u64::from(e.count)
}

/// No estimator reports NaN or a non-finite mean/variance.
pub fn estimates_are_finite(agent: &Agent) -> Result<(), String> {
    for kind in EstimatorKind::ALL {
        for (i, e) in agent.estimates(kind).iter().enumerate() {
            if let Estimate::Known { mean, var } = *e
                && !(mean.is_finite() && var.is_finite() && var >= 0.0)
            {
                return Err(format!(
                    "{} estimate at node {i} is {mean} ± {var}",
                    kind.as_str()
                ));
            }
        }
    }
    Ok(())
}
