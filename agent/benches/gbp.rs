//! GBP iteration cost: one synchronous iteration on the paper's cumberland graph (40 nodes,
//! 44 edges), on broughton (163 nodes, 186 edges) and on a 100 × 100 grid (10 000 nodes,
//! 19 800 edges); plus the paper-mode step (new unary + 3 iterations), the exact solve on
//! cumberland and a full 8 × 40 statistics-table merge for scale.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use rand::RngExt;
use swarmrank_agent::estimate::{GbpParams, GbpState, Schedule, StatsTable, exact_solve};
use swarmrank_agent::map::{Edge, MapFrame, Node, PatrolGraph, embedded};
use swarmrank_agent::rng::{SimRng, Stream, rng_for};

fn frame() -> MapFrame {
    MapFrame {
        image_width_px: 1,
        image_height_px: 1,
        resolution: 1.0,
        offset_x: 0.0,
        offset_y: 0.0,
    }
}

/// A random connected graph with `n` nodes and `m` edges (spanning tree + extra edges), used
/// only if the embedded map cannot be loaded.
fn random_graph(rng: &mut SimRng, n: usize, m: usize) -> PatrolGraph {
    let nodes = (0..n)
        .map(|i| Node {
            id: i,
            x: i as f64,
            y: 0.0,
        })
        .collect();
    let mut edges = Vec::new();
    for i in 1..n {
        let j = rng.random_range(0..i);
        edges.push((j, i));
    }
    while edges.len() < m {
        let (a, b) = (rng.random_range(0..n), rng.random_range(0..n));
        if a != b {
            edges.push((a.min(b), a.max(b)));
        }
    }
    let edges = edges
        .into_iter()
        .map(|(a, b)| {
            let d = rng.random_range(1.0..30.0);
            Edge {
                a,
                b,
                cost_px: d,
                length_m: d,
            }
        })
        .collect();
    PatrolGraph::new("random", frame(), nodes, edges)
}

fn map_or_random(name: &str, n: usize, m: usize, rng: &mut SimRng) -> PatrolGraph {
    match embedded::load(name) {
        Ok(b) => b.graph,
        Err(e) => {
            eprintln!("{name}: {e}; using a random {n}-node/{m}-edge graph");
            random_graph(rng, n, m)
        }
    }
}

/// A `side × side` 4-neighbour grid with 1 m edges.
fn grid(side: usize) -> PatrolGraph {
    let id = |r: usize, c: usize| r * side + c;
    let nodes = (0..side * side)
        .map(|i| Node {
            id: i,
            x: (i % side) as f64,
            y: (i / side) as f64,
        })
        .collect();
    let mut edges = Vec::new();
    for r in 0..side {
        for c in 0..side {
            let e = |b| Edge {
                a: id(r, c),
                b,
                cost_px: 1.0,
                length_m: 1.0,
            };
            if c + 1 < side {
                edges.push(e(id(r, c + 1)));
            }
            if r + 1 < side {
                edges.push(e(id(r + 1, c)));
            }
        }
    }
    PatrolGraph::new("grid", frame(), nodes, edges)
}

/// Random unaries on about 7/8 of the nodes (p = 1/σ², σ in 0.05–0.3).
fn unaries(rng: &mut SimRng, n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|_| {
            if rng.random_bool(0.125) {
                (0.0, 0.0)
            } else {
                let s: f64 = rng.random_range(0.05..0.3);
                let z: f64 = rng.random();
                (1.0 / (s * s), z / (s * s))
            }
        })
        .collect()
}

fn warmed_state(g: &PatrolGraph, u: &[(f64, f64)]) -> GbpState {
    let mut s = GbpState::new(g, GbpParams::default()).expect("valid graph");
    s.set_unaries(u).expect("valid unaries");
    s.iterate(5);
    s
}

fn bench(c: &mut Criterion) {
    let mut rng = rng_for(1, Stream::Calibration);
    let cumberland = map_or_random("cumberland", 40, 44, &mut rng);
    let broughton = map_or_random("broughton", 163, 186, &mut rng);
    let grid = grid(100);
    for (label, g) in [
        ("cumberland", &cumberland),
        ("broughton", &broughton),
        ("grid100x100", &grid),
    ] {
        eprintln!(
            "{label}: {} nodes, {} edges",
            g.node_count(),
            g.edge_count()
        );
        let u = unaries(&mut rng, g.node_count());
        let mut s = warmed_state(g, &u);
        c.bench_function(&format!("sync_iteration/{label}"), |b| {
            b.iter(|| black_box(s.iterate(1)))
        });
    }

    let u = unaries(&mut rng, cumberland.node_count());
    let mut s = warmed_state(&cumberland, &u);
    let mut k = 0usize;
    c.bench_function("paper_step/cumberland (set_unary + 3 iterations)", |b| {
        b.iter(|| {
            k = (k + 7) % u.len();
            let (p, sum) = u[k];
            s.set_unary(k, p + 100.0, sum + 50.0).expect("valid unary");
            black_box(s.run(Schedule::PerMeasurement(3)))
        })
    });
    c.bench_function("exact_solve/cumberland", |b| {
        b.iter(|| black_box(exact_solve(&cumberland, &GbpParams::default(), &u)))
    });

    let mut tables: Vec<StatsTable> = (0..8)
        .map(|r| StatsTable::for_robot(8, 40, r).expect("robot in range"))
        .collect();
    for (r, t) in tables.iter_mut().enumerate() {
        for _ in 0..40 {
            let node = rng.random_range(0..40);
            t.record_own(r, node, rng.random(), 100.0).expect("valid");
        }
    }
    let mut full = StatsTable::new(8, 40);
    for t in &tables {
        full.merge(t).expect("same shape");
    }
    c.bench_function("stats_table/merge 8x40 into empty", |b| {
        b.iter(|| {
            let mut t = StatsTable::for_robot(8, 40, 0).expect("robot in range");
            black_box(t.merge(&full).expect("same shape"))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
