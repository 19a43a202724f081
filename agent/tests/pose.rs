//! Pose-aware attribution (docs/model.md §15): without pose variance it is the naive model bit for
//! bit; with it, a row's precision shrinks by exactly `1 / (1 + |∇f|² v̄ p̄ / s²)` at the
//! model's gradient, means stay, GBP converges to the exact solve of the widened model, and a
//! journal replay rebuilds a row with pose variances bit for bit.

use std::sync::Arc;

use swarmrank_agent::estimate::{
    Attribution, Calibration, Estimate, FitSettings, Fusion, GbpParams, Reading, RobustKernel,
    Schedule, StatsTable,
};
use swarmrank_agent::machine::{Agent, AgentParams, EstimatorKind};
use swarmrank_agent::map::{PatrolGraph, embedded};
use swarmrank_agent::patrol::{PatrolContext, PatrolKind, PatrolParams};

const PRECISION: f64 = 400.0; // σ = 0.05

fn graph(name: &str) -> PatrolGraph {
    embedded::load(name).expect("embedded map").graph
}

fn settings(calibration: Calibration, attribution: Attribution) -> FitSettings {
    FitSettings {
        calibration,
        robust: RobustKernel::None,
        attribution,
    }
}

/// A field with a steep side: 0.05 per metre along x, plus a bump.
fn field(g: &PatrolGraph) -> Vec<f64> {
    let x0 = g.nodes().iter().map(|n| n.x).fold(f64::MAX, f64::min);
    g.nodes()
        .iter()
        .map(|n| 0.05 * (n.x - x0) + 0.2 * (n.y * 0.3).sin())
        .collect()
}

/// Deterministic "noise" in ±0.05 for reading k at node i.
fn wobble(i: usize, k: usize) -> f64 {
    let h = (i as u64 * 2_654_435_761 + k as u64 * 40_503) % 1000;
    (h as f64 / 1000.0 - 0.5) * 0.1
}

/// Two robots read every node three times, robot 1 with pose variance `pose_var`.
fn feed(g: &PatrolGraph, f: &mut Fusion, pose_var: f64) {
    let truth = field(g);
    for k in 0..3 {
        for (i, t) in truth.iter().enumerate() {
            for r in 0..2 {
                let reading = Reading {
                    value: t + wobble(i, 2 * k + r),
                    pose_var: if r == 1 { pose_var } else { 0.0 },
                };
                f.record_reading(r, i, reading, PRECISION).unwrap();
                f.update(g, Schedule::PerMeasurement(3));
            }
        }
    }
}

fn fusion(g: &PatrolGraph, fit: FitSettings) -> Fusion {
    let params = GbpParams {
        kappa: 5.0,
        ..GbpParams::default()
    };
    Fusion::new(g, StatsTable::new(2, g.node_count()), params, fit).unwrap()
}

#[test]
fn without_pose_variance_pose_aware_is_naive_bit_for_bit() {
    let g = graph("cumberland");
    for cal in [Calibration::Fixed, Calibration::Auto] {
        let mut a = fusion(&g, settings(cal, Attribution::Naive));
        let mut b = fusion(&g, settings(cal, Attribution::PoseAware));
        feed(&g, &mut a, 0.0);
        feed(&g, &mut b, 0.0);
        let bits = |u: Vec<(f64, f64)>| -> Vec<(u64, u64)> {
            u.iter().map(|(p, s)| (p.to_bits(), s.to_bits())).collect()
        };
        assert_eq!(bits(a.model_unaries()), bits(b.model_unaries()), "{cal:?}");
        assert_eq!(a.gbp().estimates(), b.gbp().estimates(), "{cal:?}");
        assert!(b.fit().gradient_sq().iter().all(|&g2| g2 == 0.0));
    }
}

#[test]
fn pose_variance_widens_each_row_by_the_gradient_and_keeps_its_mean() {
    let g = graph("cumberland");
    let mut naive = fusion(&g, settings(Calibration::Fixed, Attribution::Naive));
    let mut aware = fusion(&g, settings(Calibration::Fixed, Attribution::PoseAware));
    feed(&g, &mut naive, 0.25);
    feed(&g, &mut aware, 0.25);
    // Same data, same κ: the tables are equal; only the pose-aware model widens rows.
    assert_eq!(naive.table(), aware.table());
    let grad = aware.fit().gradient_sq();
    assert!(
        aware.fit().refits() > 0,
        "pose variance alone makes the model refit"
    );
    let mut widened = 0;
    for (i, g2) in grad.iter().enumerate() {
        let (e0, e1) = (aware.table().entry(0, i), aware.table().entry(1, i));
        let c = f64::from(e1.count);
        let factor = 1.0 / (1.0 + g2 * (e1.pose_var_sum / c) * (e1.prec_sum / c));
        let want_p = e0.prec_sum + factor * e1.prec_sum;
        let want_s = e0.weighted_sum + factor * e1.weighted_sum;
        let (p, s) = aware.unary(i);
        assert!(
            (p - want_p).abs() <= 1e-12 * want_p,
            "node {i}: {p} vs {want_p}"
        );
        assert!(
            (s - want_s).abs() <= 1e-12 * want_s.abs().max(1.0),
            "node {i}"
        );
        // The robot with the exact pose keeps its full weight, each row its own mean.
        assert_eq!(naive.unary(i).0, e0.prec_sum + e1.prec_sum);
        if factor < 0.9 {
            widened += 1;
        }
    }
    assert!(
        widened > g.node_count() / 4,
        "the steep field widens many rows ({widened} of {})",
        g.node_count()
    );
}

#[test]
fn gbp_converges_to_the_exact_solve_of_the_pose_aware_model() {
    for map in ["cumberland", "broughton"] {
        let g = graph(map);
        let mut f = fusion(&g, settings(Calibration::Auto, Attribution::PoseAware));
        feed(&g, &mut f, 1.0);
        assert!(f.fit().gradient_sq().iter().any(|&g2| g2 > 0.0));
        f.update(
            &g,
            Schedule::UntilConverged {
                tol: 1e-13,
                max_iters: 100_000,
            },
        );
        let exact = f.exact(&g).unwrap();
        for (i, (a, b)) in f.gbp().estimates().iter().zip(&exact).enumerate() {
            let (Estimate::Known { mean: ma, .. }, Estimate::Known { mean: mb, .. }) = (a, b)
            else {
                panic!("{map} node {i}: {a:?} vs {b:?}");
            };
            assert!((ma - mb).abs() < 1e-6, "{map} node {i}: {ma} vs {mb}");
        }
    }
}

fn agent_params(id: u16) -> AgentParams {
    AgentParams {
        id,
        team_size: 2,
        run_id: 17,
        seed: 3,
        patrol: PatrolKind::Rand,
        patrol_params: PatrolParams::default(),
        measurement_precision: PRECISION,
        gbp: GbpParams::default(),
        fit: settings(Calibration::Auto, Attribution::PoseAware),
        schedule: Schedule::PerMeasurement(3),
        relay: true,
        relay_cap: 64,
        anti_entropy_every: 0,
        anti_entropy_cap: 0,
        fusion: Default::default(),
    }
}

#[test]
fn a_journal_replay_rebuilds_readings_with_pose_variance_bit_for_bit() {
    let g = graph("cumberland");
    let ctx = PatrolContext::new(&g, &vec![1.0; g.edge_count()], 2).unwrap();
    let mut a = Agent::new(&Arc::clone(&ctx), agent_params(1)).unwrap();
    let truth = field(&g);
    let mut taken = Vec::new();
    let mut out = Vec::new();
    let mut node = 0;
    for step in 1..=60u64 {
        let reading = Reading {
            value: truth[node] + wobble(node, step as usize),
            pose_var: 0.01 * (step % 7) as f64,
        };
        taken.push((node, reading));
        out.clear();
        node = a.on_reading(step, node, reading, &mut out);
    }
    let mut b = Agent::new(&ctx, agent_params(1)).unwrap();
    for &(n, r) in &taken {
        assert!(b.replay_reading(n, r));
    }
    assert_eq!(a.table().row(1), b.table().row(1));
    assert!(a.table().row(1).iter().any(|e| e.pose_var_sum > 0.0));
    assert_eq!(
        a.estimates(EstimatorKind::Gbp),
        b.estimates(EstimatorKind::Gbp)
    );
    // A negative or non-finite pose variance is not data.
    let bad = Reading {
        value: 0.5,
        pose_var: -1.0,
    };
    assert!(!b.replay_reading(0, bad));
}
