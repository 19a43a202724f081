//! Patrol decision cost: one SEBS, GBS, CR and CGG decision on cumberland (8 robots, 0.5 m
//! cells), a peer message into SEBS, one idleness-monitor visit, and building the CGG walk on
//! cumberland (40 nodes) and broughton (163 nodes).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use swarmrank_agent::map::{PatrolGraph, embedded};
use swarmrank_agent::patrol::{
    CggWalk, IdlenessMonitor, PatrolContext, PatrolKind, PatrolParams, make_strategy,
};
use swarmrank_agent::rng::{Stream, rng_for};

fn step_costs(g: &PatrolGraph) -> Vec<f64> {
    g.edges()
        .iter()
        .map(|e| (e.length_m / 0.5).ceil().max(1.0))
        .collect()
}

fn decisions(c: &mut Criterion) {
    let g = embedded::load("cumberland")
        .expect("embedded cumberland")
        .graph;
    let ctx = PatrolContext::new(&g, &step_costs(&g), 8).expect("context");
    ctx.cgg_walk(); // build outside the timed loop
    let params = PatrolParams::default();
    // The highest-degree node: a real choice among several neighbours.
    let at = (0..g.node_count())
        .max_by_key(|&v| g.degree(v))
        .unwrap_or(0);
    for kind in [
        PatrolKind::Sebs,
        PatrolKind::Gbs,
        PatrolKind::Cr,
        PatrolKind::Cgg,
    ] {
        let mut s = make_strategy(kind, &ctx, 0, &params).expect("strategy");
        let mut rng = rng_for(1, Stream::Patrol { agent: 0 });
        for peer in 1..8 {
            s.on_peer_visit(peer, peer as usize, at, 5);
        }
        let mut step = 10u64;
        let mut node = s.first_target(at, 0, &mut rng);
        c.bench_function(&format!("patrol/{kind}_decision_cumberland"), |b| {
            b.iter(|| {
                step += 1;
                // Alternate between the hub and wherever we were sent.
                let here = if kind == PatrolKind::Cgg { node } else { at };
                node = s.on_arrival(black_box(here), step, &mut rng);
                black_box(node)
            })
        });
    }
    let mut s = make_strategy(PatrolKind::Sebs, &ctx, 0, &params).expect("strategy");
    let mut step = 0u64;
    c.bench_function("patrol/sebs_peer_message", |b| {
        b.iter(|| {
            step += 1;
            s.on_peer_visit(3, black_box((step % 40) as usize), 7, step);
        })
    });
    let mut mon = IdlenessMonitor::new(g.node_count());
    let mut step = 0u64;
    c.bench_function("patrol/monitor_record_visit", |b| {
        b.iter(|| {
            step += 1;
            black_box(mon.record_visit((step % 40) as usize, step, 0).ok())
        })
    });
}

fn walks(c: &mut Criterion) {
    for name in ["cumberland", "broughton"] {
        let g = embedded::load(name).expect("embedded map").graph;
        c.bench_function(&format!("patrol/cgg_walk_build_{name}"), |b| {
            b.iter(|| black_box(CggWalk::build(black_box(&g)).map(|w| w.length_m())))
        });
    }
}

criterion_group!(benches, decisions, walks);
criterion_main!(benches);
