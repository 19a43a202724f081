//! `swarmrank estimate` on hand-made files with answers computed by hand.

use swarmrank_agent::estimate::Estimate;
use swarmrank_coordinator::commands::estimate::{EstimateArgs, estimate, ranks};
use swarmrank_coordinator::config::GbpIterations;
use swarmrank_coordinator::config::KappaSetting;

/// A chain 0 — 1 — 2, edges of 10 px at 0.1 m/px = 1 m.
const CHAIN: &str = "3\n100 100 0.1 0 0\n\
0\n10\n10\n1\n1\nE\n10\n\
1\n20\n10\n2\n0\nW\n10\n2\nE\n10\n\
2\n30\n10\n1\n1\nW\n10\n";

fn args(dir: &std::path::Path, csv: &str, iters: GbpIterations) -> EstimateArgs {
    std::fs::write(dir.join("chain.graph"), CHAIN).unwrap();
    std::fs::write(dir.join("m.csv"), csv).unwrap();
    EstimateArgs {
        map: dir.join("chain.graph").display().to_string(),
        measurements: dir.join("m.csv"),
        smoothness_kappa: KappaSetting::Fixed(1.0),
        measurement_sigma: Some(0.1),
        gbp_iterations: iters,
        damping: 0.25,
    }
}

#[test]
fn hand_computed_means_and_exact_leaf() {
    let dir = tempfile::tempdir().unwrap();
    // Robot 0 at node 0: 0.2, 0.4 (own mean 0.3); robot 1 at node 0: 0.9; robot 1 at node 1: 0.8.
    let csv = "robot,node,value,step\n0,0,0.2,1\n0,0,0.4,5\n1,0,0.9,2\n1,1,0.8,3\n";
    let t = estimate(&args(dir.path(), csv, "until-converged".parse().unwrap())).unwrap();
    let [simple, weighted, gbp, exact] = &t.columns;
    assert!((simple[0].mean().unwrap() - 0.6).abs() < 1e-12); // (0.3 + 0.9) / 2
    assert!((weighted[0].mean().unwrap() - 0.5).abs() < 1e-12); // (2·0.3 + 0.9) / 3
    assert!((simple[1].mean().unwrap() - 0.8).abs() < 1e-12);
    assert_eq!(simple[2], Estimate::Unknown);
    assert_eq!(weighted[2], Estimate::Unknown);
    // Exact: node 2 is an unmeasured leaf, so it equals its only neighbour.
    let (x0, x1, x2) = (
        exact[0].mean().unwrap(),
        exact[1].mean().unwrap(),
        exact[2].mean().unwrap(),
    );
    assert!((x2 - x1).abs() < 1e-12);
    // 2×2 system for nodes 0, 1 (p = 100 per reading, w = 1): (300 + 1) x0 − x1 = 150,
    // −x0 + (100 + 1) x1 = 80 (node 2 carries no unary and adds nothing to node 1's row).
    let det = 301.0 * 101.0 - 1.0;
    assert!((x0 - (150.0 * 101.0 + 80.0) / det).abs() < 1e-9, "{x0}");
    assert!((x1 - (301.0 * 80.0 + 150.0) / det).abs() < 1e-9, "{x1}");
    for i in 0..3 {
        assert!((gbp[i].mean().unwrap() - exact[i].mean().unwrap()).abs() < 1e-9);
    }
    // Node 2 ties node 1 up to rounding (exact leaf), so only node 0's rank is fixed.
    assert_eq!(ranks(exact)[0], Some(3));
    assert_eq!(ranks(simple), vec![Some(2), Some(1), None]);
}

#[test]
fn pooled_sigma_is_the_default() {
    let dir = tempfile::tempdir().unwrap();
    let mut a = args(
        dir.path(),
        "robot,node,value\n0,0,1\n0,0,3\n0,1,2\n",
        GbpIterations::Fixed(3),
    );
    a.measurement_sigma = None;
    let t = estimate(&a).unwrap();
    assert!((t.sigma - 2f64.sqrt()).abs() < 1e-12); // (1, 3): ss = 2, one degree of freedom
}

#[test]
fn malformed_measurements_name_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let e = estimate(&args(
        dir.path(),
        "robot,node,value\n0,0,0.5\n0,9,0.1\n",
        GbpIterations::Fixed(3),
    ))
    .err()
    .unwrap();
    let msg = format!("{e:#}");
    assert!(msg.contains("m.csv line 3, field `node`"), "{msg}");
}
