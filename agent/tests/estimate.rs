//! GBP against the exact solve, and the estimators' invariants (docs/model.md §12).

use rand::RngExt;
use rand::seq::SliceRandom;
use rand_distr::StandardNormal;
use swarmrank_agent::estimate::{
    EdgePrecision, Estimate, GbpParams, GbpState, Schedule, StatsTable, StopReason, exact_solve,
    variogram_kappa,
};
use swarmrank_agent::map::{PatrolGraph, fixtures};
use swarmrank_agent::rng::{SimRng, Stream, rng_for};

/// A graph from `(a, b, length_m)` triples; nodes on a line (positions are irrelevant).
fn graph(n: usize, edges: &[(usize, usize, f64)]) -> PatrolGraph {
    fixtures::graph("test", &fixtures::on_a_line(n), edges)
}

/// Random spanning tree (node i joins a random earlier node) plus `extra` random edges
/// (parallel edges allowed), lengths uniform in [1, 30] m.
fn random_graph(rng: &mut SimRng, n: usize, extra: usize) -> PatrolGraph {
    let mut e = Vec::new();
    for i in 1..n {
        e.push((rng.random_range(0..i), i, rng.random_range(1.0..30.0)));
    }
    while e.len() < n - 1 + extra {
        let (a, b) = (rng.random_range(0..n), rng.random_range(0..n));
        if a != b {
            e.push((a, b, rng.random_range(1.0..30.0)));
        }
    }
    graph(n, &e)
}

/// Random unary factors: about `unmeasured` nodes left at (0, 0), others from 1–10
/// measurements with σ ~ U(0.05, 0.3) around a value in [0, 1].
fn random_unaries(rng: &mut SimRng, n: usize, unmeasured: usize) -> Vec<(f64, f64)> {
    let mut idx: Vec<usize> = (0..n).collect();
    idx.shuffle(rng);
    let skip = &idx[..unmeasured.min(n - 1)];
    (0..n)
        .map(|i| {
            if skip.contains(&i) {
                return (0.0, 0.0);
            }
            let (mut p, mut s) = (0.0, 0.0);
            for _ in 0..rng.random_range(1..=10) {
                let sigma: f64 = rng.random_range(0.05..0.3);
                let z: f64 = rng.random();
                p += 1.0 / (sigma * sigma);
                s += z / (sigma * sigma);
            }
            (p, s)
        })
        .collect()
}

fn params(kappa: f64, damping: f64) -> GbpParams {
    GbpParams {
        kappa,
        damping,
        edge_precision: EdgePrecision::InverseDistance,
    }
}

fn known(e: &Estimate) -> (f64, f64) {
    match *e {
        Estimate::Known { mean, var } => (mean, var),
        Estimate::Unknown => panic!("expected a known estimate"),
    }
}

fn max_mean_error(a: &[Estimate], b: &[Estimate]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (known(x).0 - known(y).0).abs())
        .fold(0.0, f64::max)
}

fn max_rel_var_error(a: &[Estimate], b: &[Estimate]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| ((known(x).1 - known(y).1) / known(y).1).abs())
        .fold(0.0, f64::max)
}

fn converged(g: &PatrolGraph, p: GbpParams, u: &[(f64, f64)]) -> Vec<Estimate> {
    let mut s = GbpState::new(g, p).unwrap();
    s.set_unaries(u).unwrap();
    let r = s.run_until_converged(1e-11, 20_000);
    assert!(r.converged(), "{r:?}");
    s.estimates()
}

/// Hop eccentricity maximum (the tree's hop diameter).
fn hop_diameter(g: &PatrolGraph) -> u32 {
    let n = g.node_count();
    let mut best = 0;
    for s in 0..n {
        let mut dist = vec![u32::MAX; n];
        dist[s] = 0;
        let mut queue = std::collections::VecDeque::from([s]);
        while let Some(v) = queue.pop_front() {
            for nb in g.neighbours(v) {
                if dist[nb.node] == u32::MAX {
                    dist[nb.node] = dist[v] + 1;
                    queue.push_back(nb.node);
                }
            }
        }
        best = best.max(
            dist.into_iter()
                .filter(|&d| d != u32::MAX)
                .max()
                .unwrap_or(0),
        );
    }
    best
}

#[test]
fn two_node_case_exact_after_one_undamped_iteration() {
    // a measured (z = 0.8, p = 100), b unmeasured, w = κ / d = 1 / 10.
    let g = graph(2, &[(0, 1, 10.0)]);
    let mut s = GbpState::new(&g, params(1.0, 0.0)).unwrap();
    s.set_unary(0, 100.0, 80.0).unwrap();
    assert_eq!(s.estimate(1), Estimate::Unknown);
    s.iterate(1);
    let (mb, vb) = known(&s.estimate(1));
    assert!((mb - 0.8).abs() < 1e-12);
    assert!((vb - 10.01).abs() < 1e-9);
    let (ma, va) = known(&s.estimate(0));
    assert!((ma - 0.8).abs() < 1e-12 && (va - 0.01).abs() < 1e-15);
    let ex = exact_solve(&g, &params(1.0, 0.0), &[(100.0, 80.0), (0.0, 0.0)]).unwrap();
    assert!(max_mean_error(&s.estimates(), &ex) < 1e-12);
    assert!(max_rel_var_error(&s.estimates(), &ex) < 1e-12);
}

#[test]
fn trees_are_exact_after_hop_diameter_undamped_iterations() {
    let mut rng = rng_for(11, Stream::Calibration);
    for case in 0..6 {
        let n = 8 + 4 * case;
        // Case 0 is a chain, the others random trees.
        let g = if case == 0 {
            let e: Vec<_> = (1..n)
                .map(|i| (i - 1, i, rng.random_range(1.0..30.0)))
                .collect();
            graph(n, &e)
        } else {
            random_graph(&mut rng, n, 0)
        };
        let kappa = [1.0, 100.0, 1000.0][case % 3];
        let u = random_unaries(&mut rng, n, n / 3);
        let mut s = GbpState::new(&g, params(kappa, 0.0)).unwrap();
        s.set_unaries(&u).unwrap();
        s.iterate(hop_diameter(&g));
        let ex = exact_solve(&g, &params(kappa, 0.0), &u).unwrap();
        let got = s.estimates();
        assert!(max_mean_error(&got, &ex) < 1e-10, "case {case}");
        assert!(max_rel_var_error(&got, &ex) < 1e-10, "case {case}");
        // One more iteration changes nothing: it is the fixed point.
        assert!(s.iterate(1) < 1e-9);
    }
}

#[test]
fn random_graphs_converge_to_exact_means_with_overconfident_variances() {
    let mut rng = rng_for(12, Stream::Calibration);
    for case in 0..12 {
        let g = random_graph(&mut rng, 40, 36);
        let kappa = [1.0, 100.0, 450.0, 5000.0][case % 4];
        let u = random_unaries(&mut rng, 40, 5);
        let p = params(kappa, 0.25);
        let got = converged(&g, p, &u);
        let ex = exact_solve(&g, &p, &u).unwrap();
        assert!(max_mean_error(&got, &ex) < 1e-9, "case {case}");
        for (a, b) in got.iter().zip(&ex) {
            assert!(known(a).1 <= known(b).1 * (1.0 + 1e-12), "case {case}");
        }
    }
}

#[test]
fn unmeasured_component_stays_unknown_and_nothing_is_nan() {
    // Component {0..5} with measurements, component {5, 6, 7} without.
    let g = graph(
        8,
        &[
            (0, 1, 3.0),
            (1, 2, 4.0),
            (2, 3, 5.0),
            (3, 0, 2.0),
            (3, 4, 1.0),
            (5, 6, 1.0),
            (6, 7, 1.0),
            (7, 5, 1.0),
        ],
    );
    let mut u = vec![(0.0, 0.0); 8];
    u[0] = (100.0, 30.0);
    u[2] = (400.0, 360.0);
    let p = params(1.0, 0.25);
    let mut s = GbpState::new(&g, p).unwrap();
    s.set_unaries(&u).unwrap();
    s.run_until_converged(1e-12, 1000);
    s.iterate(500);
    let got = s.estimates();
    let ex = exact_solve(&g, &p, &u).unwrap();
    for i in 5..8 {
        assert_eq!(got[i], Estimate::Unknown);
        assert_eq!(ex[i], Estimate::Unknown);
        assert_eq!(s.belief(i), (0.0, 0.0));
    }
    for i in 0..5 {
        let (m, v) = known(&got[i]);
        assert!(m.is_finite() && v.is_finite() && v > 0.0);
        assert!((m - known(&ex[i]).0).abs() < 1e-9);
    }
    // Node 4 is an unmeasured leaf: harmonic interpolation puts it at its neighbour's mean.
    assert!((known(&ex[4]).0 - known(&ex[3]).0).abs() < 1e-12);
    // A graph with no data at all.
    let mut empty = GbpState::new(&g, p).unwrap();
    let r = empty.run_until_converged(1e-12, 10);
    assert_eq!((r.iterations, r.stopped_by), (1, StopReason::Tolerance));
    assert!(empty.estimates().iter().all(|e| *e == Estimate::Unknown));
    assert!(
        exact_solve(&g, &p, &[(0.0, 0.0); 8])
            .unwrap()
            .iter()
            .all(|e| *e == Estimate::Unknown)
    );
}

#[test]
fn damping_schedule_and_message_loss_share_the_fixed_point() {
    let mut rng = rng_for(13, Stream::Calibration);
    for case in 0..4 {
        let g = random_graph(&mut rng, 40, 36);
        let kappa = [1.0, 450.0][case % 2];
        let u = random_unaries(&mut rng, 40, 5);
        let ex = exact_solve(&g, &params(kappa, 0.0), &u).unwrap();
        let reference = converged(&g, params(kappa, 0.0), &u);
        let mut results = Vec::new();
        for alpha in [0.25, 0.5] {
            results.push(converged(&g, params(kappa, alpha), &u));
        }
        // Random sequential sweeps.
        let mut s = GbpState::new(&g, params(kappa, 0.25)).unwrap();
        s.set_unaries(&u).unwrap();
        let mut order: Vec<usize> = (0..s.directed_count()).collect();
        let mut sweeps = 0;
        loop {
            order.shuffle(&mut rng);
            sweeps += 1;
            if s.iterate_sequential(&order) < 1e-12 || sweeps > 5000 {
                break;
            }
        }
        assert!(sweeps <= 5000);
        results.push(s.estimates());
        // Synchronous with 50 % of the messages lost at every iteration.
        let mut s = GbpState::new(&g, params(kappa, 0.25)).unwrap();
        s.set_unaries(&u).unwrap();
        let mut its = 0;
        while s.iterate_lossy(|_| rng.random_bool(0.5)) >= 1e-12 && its < 20_000 {
            its += 1;
        }
        assert!(its < 20_000);
        results.push(s.estimates());
        for r in &results {
            assert!(max_mean_error(r, &ex) < 1e-9, "case {case}");
            assert!(max_mean_error(r, &reference) < 1e-9, "case {case}");
            assert!(max_rel_var_error(r, &reference) < 1e-9, "case {case}");
        }
    }
}

#[test]
fn unit_change_with_matching_kappa_changes_nothing() {
    let mut rng = rng_for(14, Stream::Calibration);
    let g = random_graph(&mut rng, 30, 20);
    let u = random_unaries(&mut rng, 30, 4);
    let c = 100.0; // metres → centimetres
    let scaled: Vec<_> = g
        .edges()
        .iter()
        .map(|e| (e.a, e.b, e.length_m * c))
        .collect();
    let gc = graph(30, &scaled);
    let a = converged(&g, params(3.0, 0.25), &u);
    let b = converged(&gc, params(3.0 * c, 0.25), &u);
    assert!(max_mean_error(&a, &b) < 1e-9);
    assert!(max_rel_var_error(&a, &b) < 1e-9);
    // Without the matching κ the answer does change (the model is not unit-invariant).
    let wrong = converged(&gc, params(3.0, 0.25), &u);
    assert!(max_rel_var_error(&a, &wrong) > 1e-3);
}

#[test]
fn incremental_paper_schedule_equals_batch() {
    let mut rng = rng_for(15, Stream::Calibration);
    let n = 40;
    let g = random_graph(&mut rng, n, 36);
    let p = params(1.0, 0.25);
    let mut table = StatsTable::new(3, n);
    let mut s = GbpState::new(&g, p).unwrap();
    for k in 0..200 {
        let (robot, node) = (rng.random_range(0..3), rng.random_range(0..n));
        let sigma: f64 = rng.random_range(0.05..0.3);
        let z: f64 = rng.random();
        table
            .record_own(robot, node, z, 1.0 / (sigma * sigma))
            .unwrap();
        let t = table.node_totals(node);
        s.set_unary(node, t.prec_sum, t.weighted_sum).unwrap();
        let r = s.run(Schedule::PerMeasurement(3));
        assert_eq!((r.iterations, r.stopped_by), (3, StopReason::Budget));
        if k == 0 {
            // Information moves one hop per iteration: exactly the nodes within 3 hops know.
            let mut dist = vec![u32::MAX; n];
            dist[node] = 0;
            let mut queue = std::collections::VecDeque::from([node]);
            while let Some(v) = queue.pop_front() {
                for nb in g.neighbours(v) {
                    if dist[nb.node] == u32::MAX {
                        dist[nb.node] = dist[v] + 1;
                        queue.push_back(nb.node);
                    }
                }
            }
            for (i, e) in s.estimates().iter().enumerate() {
                assert_eq!(e.is_known(), dist[i] <= 3, "node {i}");
            }
        }
        assert!(
            s.estimates()
                .iter()
                .all(|e| e.mean().is_none_or(f64::is_finite))
        );
    }
    let r = s.run(Schedule::UntilConverged {
        tol: 1e-11,
        max_iters: 10_000,
    });
    assert!(r.converged());
    let mut batch = GbpState::new(&g, p).unwrap();
    batch.set_unaries_from_table(&table).unwrap();
    batch.run_until_converged(1e-11, 10_000);
    let ex = exact_solve(&g, &p, &table.unaries()).unwrap();
    let (inc, bat) = (s.estimates(), batch.estimates());
    assert!(max_mean_error(&inc, &bat) < 1e-9);
    assert!(max_rel_var_error(&inc, &bat) < 1e-9);
    // Unvisited nodes are Known through smoothing once converged, and match the exact solve.
    assert!(max_mean_error(&inc, &ex) < 1e-9);
}

#[test]
fn same_state_same_budget_gives_bit_identical_estimates() {
    let mut rng = rng_for(16, Stream::Calibration);
    let g = random_graph(&mut rng, 40, 36);
    let u = random_unaries(&mut rng, 40, 5);
    let run = || {
        let mut s = GbpState::new(&g, GbpParams::default()).unwrap();
        s.set_unaries(&u).unwrap();
        s.iterate(7);
        s.estimates()
    };
    let (a, b) = (run(), run());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(known(x).0.to_bits(), known(y).0.to_bits());
        assert_eq!(known(x).1.to_bits(), known(y).1.to_bits());
    }
}

#[test]
fn exact_solve_matches_resistor_network_by_hand() {
    // a —1Ω— b —1Ω— c, a tied to 1 V and c to 0 V through 1 Ω each (P = 1, w = 1):
    // current 1/4 A, voltages 0.75, 0.5, 0.25. Variances = resistance to ground:
    // a: 1 ‖ 3 = 0.75, b: 2 ‖ 2 = 1, c: 0.75.
    let g = graph(3, &[(0, 1, 1.0), (1, 2, 1.0)]);
    let u = [(1.0, 1.0), (0.0, 0.0), (1.0, 0.0)];
    let ex = exact_solve(&g, &params(1.0, 0.0), &u).unwrap();
    let want = [(0.75, 0.75), (0.5, 1.0), (0.25, 0.75)];
    for (e, w) in ex.iter().zip(want) {
        let (m, v) = known(e);
        assert!((m - w.0).abs() < 1e-14 && (v - w.1).abs() < 1e-14);
    }
    // Two parallel 2 Ω corridors are one 1 Ω corridor: parallel edges are separate factors.
    let gp = graph(3, &[(0, 1, 2.0), (0, 1, 2.0), (1, 2, 1.0)]);
    let exp = exact_solve(&gp, &params(1.0, 0.0), &u).unwrap();
    let gbp = converged(&gp, params(1.0, 0.25), &u);
    assert!(max_mean_error(&exp, &ex) < 1e-14);
    assert!(max_mean_error(&gbp, &ex) < 1e-9);
    // A constant edge model ignores lengths: w = κ for both graphs' edges.
    let c = GbpParams {
        edge_precision: EdgePrecision::Constant,
        ..params(1.0, 0.0)
    };
    let g10 = graph(3, &[(0, 1, 10.0), (1, 2, 10.0)]);
    assert_eq!(exact_solve(&g10, &c, &u).unwrap(), ex);
}

#[test]
fn invalid_inputs_are_typed_errors() {
    let g = graph(2, &[(0, 1, 0.0)]);
    assert!(GbpState::new(&g, GbpParams::default()).is_err());
    let g = graph(2, &[(0, 1, 1.0)]);
    assert!(GbpState::new(&g, params(0.0, 0.25)).is_err());
    assert!(GbpState::new(&g, params(1.0, 1.0)).is_err());
    let mut s = GbpState::new(&g, GbpParams::default()).unwrap();
    assert!(s.set_unary(0, -1.0, 0.0).is_err());
    assert!(s.set_unary(0, 0.0, 1.0).is_err());
    assert!(s.set_unary(0, f64::NAN, 0.0).is_err());
    assert!(s.set_unary(2, 1.0, 0.0).is_err());
    assert!(s.set_unaries(&[(1.0, 0.0)]).is_err());
    assert!(exact_solve(&g, &GbpParams::default(), &[(1.0, 0.0)]).is_err());
}

#[test]
fn variogram_recovers_kappa_on_a_brownian_tree() {
    let mut rng = rng_for(17, Stream::Calibration);
    let n = 3000;
    let kappa_true = 50.0;
    let g = random_graph(&mut rng, n, 0);
    // Brownian field along the tree: x_child = x_parent + N(0, d / κ); edges are listed
    // child-by-child with the parent first in node order, so the parent is already set.
    let mut x = vec![0.0f64; n];
    for e in g.edges() {
        let step: f64 = rng.sample(StandardNormal);
        x[e.b] = x[e.a] + step * (e.length_m / kappa_true).sqrt();
    }
    let u: Vec<(f64, f64)> = x
        .iter()
        .map(|&xi| {
            let p: f64 = rng.random_range(50.0..500.0);
            let noise: f64 = rng.sample(StandardNormal);
            (p, p * (xi + noise / p.sqrt()))
        })
        .collect();
    let k = variogram_kappa(&g, &u).unwrap();
    assert_eq!(k.edges_used, n - 1);
    assert!((k.kappa / kappa_true - 1.0).abs() < 0.1, "{k:?}");
    // Not estimable: no edge with both ends visited, or data flatter than the noise.
    let mut sparse = vec![(0.0, 0.0); n];
    sparse[0] = (1.0, 0.5);
    assert!(variogram_kappa(&g, &sparse).is_none());
    let flat = vec![(100.0, 50.0); n];
    assert!(variogram_kappa(&g, &flat).is_none());
}
