//! The pose-error model in the world: a robot that believes it reached a node reads the
//! field where it really stands (the node minus its error), and the rest of the world (visit
//! sequence, sensor noise) is what it was without the error.

use swarmrank_agent::map::embedded;
use swarmrank_sim_world::field::BetaFieldParams;
use swarmrank_sim_world::pose_error::PoseErrorParams;
use swarmrank_sim_world::world::{Measurement, World, WorldParams};

fn world(sigma_noise: f64, pose_sigma_m: f64) -> World {
    let b = embedded::load("cumberland").unwrap();
    let mut w = World::new(
        &b,
        WorldParams {
            cell_size_m: None,
            agents: 4,
            seed: 9,
            sigma: sigma_noise,
            field: BetaFieldParams::default(),
            pose: PoseErrorParams {
                sigma_m: pose_sigma_m,
                tau_steps: 15.0,
            },
        },
    )
    .unwrap();
    w.place_agents(&[0, 5, 10, 15]).unwrap();
    w
}

/// Steps to `steps` with a fixed patrol; returns every arrival with the robot's pose error
/// at that step.
fn run(w: &mut World, steps: u64) -> Vec<(Measurement, [f64; 2])> {
    let n = w.grid().node_count();
    let mut out = Vec::new();
    for a in 0..4 {
        w.set_target(a, (5 * a + 7) % n).unwrap();
    }
    for _ in 0..steps {
        let arrived = w.step().to_vec();
        for m in arrived {
            out.push((m, w.pose_error(m.agent)));
            w.set_target(m.agent, (m.node + 3 + m.agent) % n).unwrap();
        }
    }
    out
}

#[test]
fn a_reading_is_of_the_field_where_the_robot_really_stands() {
    let b = embedded::load("cumberland").unwrap();
    let mut w = world(0.0, 1.0);
    assert_eq!(w.pose_variance(), 1.0);
    let arrivals = run(&mut w, 400);
    assert!(arrivals.len() > 20);
    let mut off = 0;
    for (m, [ex, ey]) in &arrivals {
        let node = b.graph.node(m.node);
        let want = w.field().value_at(node.x - ex, node.y - ey);
        assert_eq!(m.value, want, "step {} agent {}", m.step, m.agent);
        if m.value != w.truth()[m.node] {
            off += 1;
        }
    }
    assert!(
        off * 2 > arrivals.len(),
        "most readings are off the node's value"
    );
}

#[test]
fn the_pose_error_changes_readings_and_nothing_else() {
    let mut exact = world(0.05, 0.0);
    let mut posed = world(0.05, 0.5);
    assert_eq!(exact.pose_variance(), 0.0);
    let a = run(&mut exact, 400);
    let b = run(&mut posed, 400);
    assert_eq!(a.len(), b.len());
    let truth = exact.truth().to_vec();
    let mut differ = 0;
    for ((ma, ea), (mb, _)) in a.iter().zip(&b) {
        // Same robot, node and step: the patrol and movement do not see the pose error.
        assert_eq!((ma.step, ma.agent, ma.node), (mb.step, mb.agent, mb.node));
        assert_eq!(*ea, [0.0, 0.0]);
        // Same noise draw: the exact world's reading minus its truth is the noise, and the
        // posed world's reading is that noise on the field where its robot stood.
        let noise = ma.value - truth[ma.node];
        let field_b = mb.value - noise;
        assert!((field_b - truth[mb.node]).abs() < 0.2);
        if mb.value != ma.value {
            differ += 1;
        }
    }
    assert!(differ * 2 > a.len());
}
