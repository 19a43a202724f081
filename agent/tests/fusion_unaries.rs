//! `Fusion` answers a node's factor from what GBP holds instead of recomputing it from the
//! table: that is only right if every change to the table or the model reaches GBP. Here two
//! replicas are fed own readings and merged peer entries, with refits (learned κ and σ, robust
//! kernels, pose-aware attribution), and after every step the factors they answer are
//! compared bit for bit with the model recomputed from the table.

use swarmrank_agent::estimate::{
    Attribution, Calibration, FitSettings, Fusion, GbpParams, Reading, RobustKernel, Schedule,
    StatsTable,
};
use swarmrank_agent::map::{PatrolGraph, embedded};

const ROBOTS: usize = 4;

fn settings(
    calibration: Calibration,
    robust: RobustKernel,
    attribution: Attribution,
) -> FitSettings {
    FitSettings {
        calibration,
        robust,
        attribution,
    }
}

/// Deterministic values in [0, 1) for (robot, node, k).
fn value(r: usize, i: usize, k: usize) -> f64 {
    let h = (r as u64 * 97 + i as u64 * 2_654_435_761 + k as u64 * 40_503) % 1000;
    h as f64 / 1000.0
}

fn check(g: &PatrolGraph, f: &Fusion, what: &str) {
    let recomputed = f.fit().unaries(f.table());
    assert_eq!(f.model_unaries(), recomputed, "{what}");
    for (i, u) in recomputed.iter().enumerate() {
        assert_eq!(f.unary(i), *u, "{what}: node {i}");
    }
    let mut out = vec![(0.0, 0.0); g.node_count()];
    f.model_unaries_into(&mut out);
    assert_eq!(out, recomputed, "{what}");
}

fn run(map: &str, fit: FitSettings) {
    let g = embedded::load(map).expect("embedded map").graph;
    let params = GbpParams {
        kappa: 5.0,
        ..GbpParams::default()
    };
    let table = || StatsTable::new(ROBOTS, g.node_count());
    let mut mine = Fusion::new(&g, table(), params, fit).unwrap();
    let mut peer = Fusion::new(&g, table(), params, fit).unwrap();
    let n = g.node_count();
    for k in 0..120 {
        let i = (k * 7) % n;
        // Robot 0 is `mine`'s own; robot 1 is the peer's, merged in; robot 3 reads far off.
        let pose_var = if k % 3 == 0 { 0.2 } else { 0.0 };
        let reading = |v: f64| Reading { value: v, pose_var };
        mine.record_reading(0, i, reading(value(0, i, k)), 400.0)
            .unwrap();
        peer.record_reading(1, (i + 3) % n, reading(value(1, i, k)), 400.0)
            .unwrap();
        peer.record_reading(3, (i + 5) % n, reading(3.0 + value(3, i, k)), 400.0)
            .unwrap();
        for r in [1, 3] {
            for node in 0..n {
                let e = *peer.table().entry(r, node);
                mine.merge_one(r, node, &e).unwrap();
            }
        }
        check(&g, &mine, &format!("{map} step {k} after merges"));
        mine.update(&g, Schedule::PerMeasurement(2));
        peer.update(&g, Schedule::PerMeasurement(2));
        check(&g, &mine, &format!("{map} step {k} after update"));
        check(&g, &peer, &format!("{map} step {k} peer"));
    }
    assert!(mine.fit().refits() > 0 || fit == FitSettings::default());
}

#[test]
fn a_plain_model_answers_the_table_totals() {
    run("cumberland", FitSettings::default());
}

#[test]
fn learned_robust_and_pose_aware_models_answer_the_recomputed_factors() {
    for map in ["cumberland", "broughton"] {
        run(
            map,
            settings(
                Calibration::Auto,
                RobustKernel::None,
                Attribution::default(),
            ),
        );
        run(
            map,
            settings(
                Calibration::Auto,
                RobustKernel::Huber { k: 2.0 },
                Attribution::default(),
            ),
        );
        run(
            map,
            settings(
                Calibration::Fixed,
                RobustKernel::Dcs { k: 2.0 },
                Attribution::PoseAware,
            ),
        );
    }
}
