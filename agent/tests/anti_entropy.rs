//! Anti-entropy: a replica cut off from the swarm gets every row back within a few
//! announcements once it hears again (and stays behind without anti-entropy), digests of the
//! wrong length are refused, resend chunks fit the wire bound on a 500-node graph and carry
//! over past the cap in a fixed order, and the same inputs give the same bytes.

use std::sync::Arc;

use swarmrank_agent::estimate::{Entry, GbpParams, Schedule, StatsTable};
use swarmrank_agent::machine::{Agent, AgentParams, RESEND_ENTRIES_PER_MESSAGE};
use swarmrank_agent::map::{PatrolGraph, fixtures};
use swarmrank_agent::patrol::{PatrolContext, PatrolKind, PatrolParams};
use swarmrank_agent::wire::{
    Envelope, Header, MAX_MESSAGE_BYTES, PROTOCOL_VERSION, Payload, encode,
};

const RUN: u64 = 77;

/// A `w` × `h` grid graph, 1 m edges.
fn grid(w: usize, h: usize) -> PatrolGraph {
    fixtures::grid(w, h)
}

fn context(g: &PatrolGraph, team: usize) -> Arc<PatrolContext> {
    PatrolContext::new(g, &vec![1.0; g.edge_count()], team).expect("context")
}

fn params(id: u16, team: usize, every: u64, cap: usize) -> AgentParams {
    AgentParams {
        id,
        team_size: team,
        run_id: RUN,
        seed: 5,
        patrol: PatrolKind::Rand,
        patrol_params: PatrolParams::default(),
        measurement_precision: 16.0,
        gbp: GbpParams::default(),
        fit: Default::default(),
        schedule: Schedule::PerMeasurement(1),
        relay: true,
        relay_cap: 64,
        anti_entropy_every: every,
        anti_entropy_cap: cap,
        fusion: Default::default(),
    }
}

fn value(robot: usize, step: u64) -> f64 {
    ((robot as u64 * 7919 + step * 104_729) % 1000) as f64 / 250.0 - 2.0
}

const TEAM: usize = 3;
const LOST: usize = 2;
const CUT_FROM: u64 = 40;
const HEAL_AT: u64 = 140;
const END: u64 = 200;
const EVERY: u64 = 5;

/// What one lockstep run produced.
struct Outcome {
    /// Every envelope sent, encoded, in sending order.
    bytes: Vec<Vec<u8>>,
    /// The tables after the last messages were delivered.
    tables: Vec<StatsTable>,
    truth: StatsTable,
    /// First step (after the heal) from which every replica held everything measured before
    /// it, at every later step too.
    caught_up_at: Option<u64>,
    agents: Vec<Agent>,
}

/// Three robots patrol a 64-node grid; every robot arrives somewhere each step and
/// broadcasts; messages of step t are delivered before step t + 1's arrivals. Robot 2 hears
/// nothing and is heard by nobody in `CUT_FROM..HEAL_AT`.
fn run(every: u64, cap: usize) -> Outcome {
    let g = grid(8, 8);
    let ctx = context(&g, TEAM);
    let mut agents: Vec<Agent> = (0..TEAM as u16)
        .map(|id| Agent::new(&ctx, params(id, TEAM, every, cap)).expect("agent"))
        .collect();
    let mut truth = StatsTable::new(TEAM, g.node_count());
    let mut targets = [0usize, 27, 63];
    let mut inbox: Vec<Vec<Envelope>> = vec![Vec::new(); TEAM];
    let mut bytes = Vec::new();
    let mut caught_up_at = None;
    let cut =
        |a: usize, b: usize, t: u64| (a == LOST || b == LOST) && (CUT_FROM..HEAL_AT).contains(&t);
    for step in 0..=END {
        for (i, a) in agents.iter_mut().enumerate() {
            for env in std::mem::take(&mut inbox[i]) {
                a.on_message(step, &env);
            }
        }
        if step > HEAL_AT {
            let all = agents.iter().all(|a| a.table().counts() == truth.counts());
            match (all, caught_up_at) {
                (true, None) => caught_up_at = Some(step),
                (false, Some(_)) => caught_up_at = None,
                _ => {}
            }
        }
        if step == END {
            break;
        }
        let mut sent: Vec<(usize, Envelope)> = Vec::new();
        for (i, a) in agents.iter_mut().enumerate() {
            let v = value(i, step);
            let mut out = Vec::new();
            let node = targets[i];
            targets[i] = if step == 0 {
                a.start(step, node, Some(v), &mut out)
            } else {
                a.on_arrival(step, node, v, &mut out)
            };
            truth.record_own(i, node, v, 16.0).unwrap();
            for env in out {
                let b = encode(&env).expect("own message encodes");
                assert!(b.len() <= MAX_MESSAGE_BYTES);
                bytes.push(b);
                sent.push((i, env));
            }
        }
        for (from, env) in sent {
            for (to, q) in inbox.iter_mut().enumerate() {
                if to != from && !cut(from, to, step) {
                    q.push(env.clone());
                }
            }
        }
    }
    Outcome {
        bytes,
        tables: agents.iter().map(|a| a.table().clone()).collect(),
        truth,
        caught_up_at,
        agents,
    }
}

#[test]
fn a_cut_off_replica_catches_up_with_anti_entropy_and_not_without() {
    let on = run(EVERY, 200);
    let caught = on.caught_up_at.expect("replicas never caught up");
    eprintln!("caught up at step {caught} (healed at {HEAL_AT})");
    assert!(
        caught <= HEAL_AT + 3 * EVERY,
        "caught up only at step {caught}"
    );
    for (i, t) in on.tables.iter().enumerate() {
        assert_eq!(t.counts(), on.truth.counts(), "agent {i}");
        for r in 0..TEAM {
            assert_eq!(t.row(r), on.truth.row(r), "agent {i} row {r}");
        }
        assert_eq!(t.row_sums(), on.truth.row_sums());
    }
    let c = on.agents[LOST].counters();
    assert!(c.digests_sent >= (END / EVERY) - 1);
    assert!(c.entries_resent > 0);
    assert!(on.agents[0].counters().entries_resent > 0);
    assert!(on.agents[0].counters().digests_received > 0);

    // Without anti-entropy the cut-off replica stays behind (and the others on its row):
    // re-measured nodes heal, the rest never does.
    let off = run(0, 0);
    assert_ne!(off.tables[LOST].counts(), off.truth.counts());
    assert_ne!(off.tables[0].row(LOST), off.truth.row(LOST));
    // The others, who heard each other all along, agree on their own two rows.
    for r in 0..2 {
        assert_eq!(off.tables[0].row(r), off.truth.row(r));
    }
    for a in &off.agents {
        let c = a.counters();
        assert_eq!(
            (c.digests_sent, c.digests_received, c.entries_resent),
            (0, 0, 0)
        );
    }
    // Off means only visits and stats on the wire, two per arrival.
    assert_eq!(off.bytes.len(), 2 * TEAM * END as usize);
}

#[test]
fn same_inputs_give_the_same_envelopes() {
    let (a, b) = (run(EVERY, 50), run(EVERY, 50));
    assert_eq!(a.bytes, b.bytes);
    assert!(a.bytes.len() > 2 * TEAM * END as usize);
}

fn digest(sender: u16, rows: Vec<u64>) -> Envelope {
    Envelope {
        header: Header {
            version: PROTOCOL_VERSION,
            run_id: RUN,
            sender,
            seq: 0,
            step: 3,
        },
        payload: Payload::Digest { rows },
    }
}

#[test]
fn a_digest_of_the_wrong_length_is_refused_and_counted() {
    let g = grid(4, 4);
    let ctx = context(&g, TEAM);
    // Answers digests but sends none of its own: the resends are the only extra messages.
    let mut a = Agent::new(&ctx, params(0, TEAM, 0, 100)).unwrap();
    let mut out = Vec::new();
    let mut node = a.start(0, 5, Some(0.5), &mut out);
    assert_eq!(out.len(), 2);
    for bad in [vec![0; TEAM - 1], vec![0; TEAM + 1], vec![]] {
        a.on_message(1, &digest(1, bad));
    }
    assert_eq!(a.counters().entries_refused, 3);
    assert_eq!(a.counters().digests_received, 0);
    out.clear();
    node = a.on_arrival(1, node, 0.25, &mut out);
    assert_eq!(out.len(), 2, "a refused digest made the agent resend");

    a.on_message(2, &digest(1, vec![0; TEAM]));
    assert_eq!(a.counters().digests_received, 1);
    out.clear();
    a.on_arrival(2, node, 0.75, &mut out);
    assert_eq!(out.len(), 3);
    let Payload::Stats { entries } = &out[2].payload else {
        panic!("third message is not a resend: {:?}", out[2].payload);
    };
    let nonempty: Vec<u16> = (0..g.node_count())
        .filter(|&n| !a.table().entry(0, n).is_empty())
        .map(|n| n as u16)
        .collect();
    assert_eq!(entries.iter().map(|e| e.node).collect::<Vec<_>>(), nonempty);
    assert_eq!(a.counters().entries_resent, nonempty.len() as u64);
    // A digest showing the peer as far along is owed nothing.
    a.on_message(3, &digest(1, a.table().row_sums()));
    out.clear();
    a.on_arrival(3, 0, 0.1, &mut out);
    assert_eq!(out.len(), 2);
}

fn entry_bits(e: &Entry) -> (u32, u64, u64, u64, u64) {
    (
        e.count,
        e.prec_sum.to_bits(),
        e.weighted_sum.to_bits(),
        e.sq_sum.to_bits(),
        e.stamp,
    )
}

/// Resent entries of one announcement: everything after visit, stats and (if any) digest.
fn resent(out: &[Envelope]) -> Vec<swarmrank_agent::wire::WireEntry> {
    out.iter()
        .skip(2)
        .filter_map(|env| match &env.payload {
            Payload::Stats { entries } => Some(entries.clone()),
            _ => None,
        })
        .flatten()
        .collect()
}

#[test]
fn resends_fit_the_bound_and_carry_over_past_the_cap_on_500_nodes() {
    let g = grid(25, 20);
    assert_eq!(g.node_count(), 500);
    let ctx = context(&g, 2);
    for cap in [1000usize, 200] {
        let mut a = Agent::new(&ctx, params(0, 2, 1, cap)).unwrap();
        for n in 0..500 {
            for k in 0..(n % 3 + 1) {
                assert!(a.replay_own(n, value(n, k as u64)));
            }
        }
        let mut out = Vec::new();
        let mut node = a.start(0, 0, None, &mut out);
        a.on_message(0, &digest(1, vec![0, 0]));
        let mut all = Vec::new();
        let mut announcements = 0;
        for step in 1..20u64 {
            out.clear();
            node = a.on_arrival(step, node, 0.5, &mut out);
            let msgs = out.len();
            for env in &out {
                let b = encode(env).expect("resend encodes");
                assert!(b.len() <= MAX_MESSAGE_BYTES, "{} bytes", b.len());
            }
            let r = resent(&out);
            if r.is_empty() {
                break;
            }
            assert!(r.len() <= cap);
            // Built after this arrival's measurement: the table's current content.
            for e in &r {
                let wire = Entry {
                    pose_var_sum: 0.0,
                    count: e.count,
                    prec_sum: e.prec_sum,
                    weighted_sum: e.weighted_sum,
                    sq_sum: e.sq_sum,
                    stamp: e.stamp,
                };
                assert_eq!(
                    entry_bits(&wire),
                    entry_bits(a.table().entry(0, usize::from(e.node)))
                );
            }
            assert_eq!(msgs, 3 + r.len().div_ceil(RESEND_ENTRIES_PER_MESSAGE));
            announcements += 1;
            all.extend(r);
        }
        assert_eq!(announcements, 500usize.div_ceil(cap), "cap {cap}");
        // Every node of the row once, in ascending order, with the table's content.
        let nodes: Vec<usize> = all.iter().map(|e| usize::from(e.node)).collect();
        assert_eq!(nodes, (0..500).collect::<Vec<_>>(), "cap {cap}");
        assert!(all.iter().all(|e| e.robot == 0));
        assert_eq!(a.counters().entries_resent, 500);
    }
}
