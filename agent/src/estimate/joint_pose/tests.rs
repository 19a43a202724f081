//! The joint model against an independent dense solve of the same linear system, and against
//! the plain model without pose error.

use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};

use super::chain::coefficient;
use crate::estimate::model::GbpParams;
use crate::estimate::{
    Attribution, Calibration, Estimate, FitSettings, Fusion, Reading, RobustKernel, Schedule,
    StatsTable,
};
use crate::map::PatrolGraph;
use crate::map::fixtures::grid;

struct Rec {
    robot: usize,
    node: usize,
    value: f64,
    pose_var: f64,
    t: f64,
}

/// Readings of `robots` robots walking `graph` at random, one reading per time unit each.
fn readings(graph: &PatrolGraph, robots: usize, per_robot: usize, pose_var: f64) -> Vec<Rec> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let mut out = Vec::new();
    let mut at: Vec<usize> = (0..robots).collect();
    for step in 0..per_robot {
        for (r, node) in at.iter_mut().enumerate() {
            let nb = graph.neighbours(*node);
            *node = nb[rng.random_range(0..nb.len())].node;
            out.push(Rec {
                robot: r,
                node: *node,
                value: -60.0 + 10.0 * rng.random::<f64>() + graph.node(*node).x,
                pose_var,
                t: step as f64 + 0.1 * r as f64,
            });
        }
    }
    out
}

fn settings(calibration: Calibration, attribution: Attribution) -> FitSettings {
    FitSettings {
        calibration,
        robust: RobustKernel::None,
        attribution,
    }
}

const PRECISION: f64 = 4.0;
const TAU: f64 = 3.0;

/// The joint system's means by a dense Cholesky solve: unknowns the node levels, then two
/// unit offset variables per reading in robot and visit order (docs/model.md §18).
fn dense_joint(
    graph: &PatrolGraph,
    params: &GbpParams,
    recs: &[Rec],
    robots: usize,
    grad: &[[f64; 2]],
) -> (Vec<f64>, Vec<Vec<[f64; 2]>>) {
    let n = graph.node_count();
    let mut order: Vec<Vec<&Rec>> = vec![Vec::new(); robots];
    for r in recs {
        order[r.robot].push(r);
    }
    let m: usize = recs.len();
    let dim = n + 2 * m;
    let mut a = DMatrix::<f64>::zeros(dim, dim);
    let mut b = DVector::<f64>::zeros(dim);
    for (e, w) in graph
        .edges()
        .iter()
        .zip(params.edge_weights(graph).unwrap())
    {
        a[(e.a, e.a)] += w;
        a[(e.b, e.b)] += w;
        a[(e.a, e.b)] -= w;
        a[(e.b, e.a)] -= w;
    }
    let mut base = n;
    for visits in &order {
        for (k, v) in visits.iter().enumerate() {
            let u = base + 2 * k;
            let s = v.pose_var.sqrt();
            // Row of the reading: x_n − s g · u.
            let coef = [
                (v.node, 1.0),
                (u, -s * grad[v.node][0]),
                (u + 1, -s * grad[v.node][1]),
            ];
            for &(i, ci) in &coef {
                b[i] += PRECISION * v.value * ci;
                for &(j, cj) in &coef {
                    a[(i, j)] += PRECISION * ci * cj;
                }
            }
            if k == 0 {
                a[(u, u)] += 1.0;
                a[(u + 1, u + 1)] += 1.0;
            } else {
                let c = coefficient(Some(v.t - visits[k - 1].t), TAU);
                let q = 1.0 / (1.0 - c * c);
                let prev = u - 2;
                for d in 0..2 {
                    a[(prev + d, prev + d)] += q * c * c;
                    a[(u + d, u + d)] += q;
                    a[(prev + d, u + d)] -= q * c;
                    a[(u + d, prev + d)] -= q * c;
                }
            }
        }
        base += 2 * visits.len();
    }
    let y = a
        .cholesky()
        .expect("the joint system is positive definite")
        .solve(&b);
    let mut offsets = Vec::new();
    let mut base = n;
    for visits in &order {
        offsets.push(
            visits
                .iter()
                .enumerate()
                .map(|(k, v)| {
                    let s = v.pose_var.sqrt();
                    [s * y[base + 2 * k], s * y[base + 2 * k + 1]]
                })
                .collect(),
        );
        base += 2 * visits.len();
    }
    ((0..n).map(|i| y[i]).collect(), offsets)
}

fn means(e: &[Estimate]) -> Vec<f64> {
    e.iter()
        .map(|e| match e {
            Estimate::Known { mean, .. } => *mean,
            Estimate::Unknown => f64::NAN,
        })
        .collect()
}

#[test]
fn at_a_fixed_linearisation_gbp_is_the_dense_joint_solve() {
    let g = grid(4, 3);
    let params = GbpParams::default();
    let robots = 3;
    let recs = readings(&g, robots, 12, 0.5);
    // Gradients of all sizes and directions, steep enough that the offsets matter.
    let grad: Vec<[f64; 2]> = (0..g.node_count())
        .map(|i| [0.8 * (i as f64 - 5.0).sin(), 1.5 * (i as f64 * 0.7).cos()])
        .collect();
    let table = StatsTable::new(robots, g.node_count());
    let mut f = Fusion::new(
        &g,
        table,
        params,
        settings(Calibration::Fixed, Attribution::Joint),
    )
    .unwrap();
    f.set_pose_tau(TAU);
    f.freeze_joint_gradients(grad.clone());
    let schedule = Schedule::UntilConverged {
        tol: 1e-13,
        max_iters: 100_000,
    };
    for r in &recs {
        let reading = Reading {
            value: r.value,
            pose_var: r.pose_var,
        };
        f.record_reading_at(r.robot, r.node, reading, PRECISION, Some(r.t))
            .unwrap();
        f.update(&g, Schedule::PerMeasurement(3));
    }
    let passes = f.settle_joint(&g, schedule, 1e-12, 20_000);
    assert!(passes < 20_000, "the joint passes did not settle");
    let (x, offsets) = dense_joint(&g, &params, &recs, robots, &grad);
    for (i, (a, b)) in means(&f.gbp().estimates()).iter().zip(&x).enumerate() {
        assert!((a - b).abs() < 1e-6, "node {i}: GBP {a}, dense {b}");
    }
    let joint = f.joint().unwrap();
    for (r, want) in offsets.iter().enumerate() {
        for (k, (a, b)) in joint.offsets(r).iter().zip(want).enumerate() {
            for d in 0..2 {
                assert!(
                    (a[d] - b[d]).abs() < 1e-6,
                    "robot {r} visit {k} axis {d}: GBP {}, dense {}",
                    a[d],
                    b[d]
                );
            }
        }
    }
}

#[test]
fn without_pose_error_joint_is_the_plain_model_bit_for_bit() {
    let g = grid(4, 3);
    let recs = readings(&g, 3, 15, 0.0);
    for calibration in [Calibration::Fixed, Calibration::Auto] {
        let run = |attribution| {
            let table = StatsTable::new(3, g.node_count());
            let mut f = Fusion::new(
                &g,
                table,
                GbpParams::default(),
                settings(calibration, attribution),
            )
            .unwrap();
            f.set_pose_tau(TAU);
            for r in &recs {
                f.record_reading_at(
                    r.robot,
                    r.node,
                    Reading::exact(r.value),
                    PRECISION,
                    Some(r.t),
                )
                .unwrap();
                f.update(&g, Schedule::PerMeasurement(3));
            }
            f.settle_joint(&g, Schedule::PerMeasurement(3), 0.0, 10);
            (
                f.gbp().estimates(),
                f.model_unaries(),
                f.fit().params().kappa,
            )
        };
        let plain = run(Attribution::Naive);
        let joint = run(Attribution::Joint);
        assert_eq!(
            format!("{plain:?}"),
            format!("{joint:?}"),
            "{calibration:?}"
        );
        assert!(plain.0.iter().all(|e| matches!(e, Estimate::Known { .. })));
    }
}

#[test]
fn a_reading_informs_only_the_offset_along_the_gradient() {
    // One robot, a field of slope 2 per metre along x at every node, a reading 1 dB below
    // the node's level: the offset's x component moves (toward +0.5 m), its y component
    // stays at the prior's 0, and the joint model reads the node as the other robots do.
    let g = grid(3, 1);
    let table = StatsTable::new(2, g.node_count());
    let mut f = Fusion::new(
        &g,
        table,
        GbpParams::default(),
        settings(Calibration::Fixed, Attribution::Joint),
    )
    .unwrap();
    f.freeze_joint_gradients(vec![[2.0, 0.0]; 3]);
    for _ in 0..20 {
        for node in 0..3 {
            f.record_reading_at(1, node, Reading::exact(2.0 * node as f64), 100.0, None)
                .unwrap();
        }
    }
    let pose = Reading {
        value: 2.0 - 1.0,
        pose_var: 1.0,
    };
    f.record_reading_at(0, 1, pose, 100.0, Some(0.0)).unwrap();
    f.settle_joint(&g, Schedule::PerMeasurement(50), 1e-12, 1000);
    let e = f.joint().unwrap().offsets(0)[0];
    assert!(e[0] > 0.45 && e[0] < 0.5, "{e:?}");
    assert_eq!(e[1], 0.0);
}
