//! Hand-made worlds: refusal of disconnected maps, snapping, open rectangles, and movement
//! scenarios (corridor meetings, parked robots, queues, crossings, preferences).

use swarmrank_agent::rng::{Stream, rng_for};
use swarmrank_sim_world::grid::{
    Cell, CellRule, Grid, GridConfig, GridError, GridWorld, MoveConfig,
};

use super::support::*;

#[test]
fn nodes_split_by_a_wall_are_refused_with_their_names() {
    // 40 × 20 px at 0.1 m: a full-height wall at columns 19..=20 splits it in two.
    let img = image(40, 20, |c, _| c == 19 || c == 20);
    let g = graph_at(&[(0.5, 1.0), (3.5, 1.0), (1.5, 0.5), (3.0, 1.5)]);
    let grid = Grid::rasterise(&img, &meta(0.1), 0.5, &CellRule::DEFAULT).unwrap();
    assert_eq!(
        GridWorld::new(grid, &g, 1.0, MoveConfig::default()).unwrap_err(),
        GridError::Unreachable {
            from: 0,
            unreachable: vec![1, 3]
        }
    );
    // The builder tries every fallback size, then reports the last failure.
    match GridWorld::build(&g, Some((&img, &meta(0.1))), &GridConfig::default()) {
        Err(GridError::NoWorkingCellSize { tried, last }) => {
            assert_eq!(tried, vec![0.5, 0.4, 0.3, 0.25]);
            assert!(matches!(*last, GridError::Unreachable { .. }));
        }
        other => panic!("expected refusal, got {other:?}"),
    }
}

#[test]
fn a_node_on_a_wall_pixel_is_snapped_and_reported() {
    // 30 × 30 px at 0.1 m with a 2 px wall at image rows 14..=15 (y 1.4 .. 1.6 m) that leaves a
    // gap at the right.
    let img = image(30, 30, |c, r| (r == 14 || r == 15) && c < 20);
    // Node 1 sits on the wall (y = 1.55 m); node 2 keeps the upper half reachable.
    let g = graph_at(&[(0.25, 0.25), (1.25, 1.55), (2.75, 0.25)]);
    let world = GridWorld::build(&g, Some((&img, &meta(0.1))), &GridConfig::default()).unwrap();
    let s = &world.snaps()[1];
    assert!(s.moved(), "{s:?}");
    assert!(world.grid().is_free(world.node_cell(1)));
    assert_eq!(s.moved_cells, 1);
    assert!(!world.snaps()[0].moved() && !world.snaps()[2].moved());
}

#[test]
fn a_graph_without_image_gets_an_open_rectangle() {
    let g = graph_at(&[(0.0, 0.0), (10.0, 0.0), (10.0, 6.0), (3.0, 6.0)]);
    let world = GridWorld::build(&g, None, &GridConfig::default()).unwrap();
    let grid = world.grid();
    assert_eq!(grid.free_count(), (grid.width() * grid.height()) as usize);
    assert_eq!(
        (grid.width(), grid.height()),
        (29, 21),
        "10 m + 2 × 2 m margin at 0.5 m"
    );
    assert!(
        world.snaps().iter().all(|s| !s.moved()),
        "{:?}",
        world.snaps()
    );
    // Chebyshev distance on an open grid: 20 columns apart -> 20 steps.
    assert_eq!(world.path_len(0, 1), Some(20));
    assert_eq!(world.edge_cost_steps(&g), vec![20.0, 12.0, 14.0]);
}

// ---------------------------------------------------------------------------------------------
// Hand-made movement scenarios

/// Two 5 × 3 rooms joined by a 1-cell corridor 12 cells long (row 1, columns 5..=16).
const TWO_ROOMS: &str = "
    .....############.....
    ......................
    .....############.....
";

/// Steps `world` until `done` or `limit` steps, checking invariants; returns the steps taken.
fn run_until(
    world: &mut GridWorld,
    seed: u64,
    limit: usize,
    mut done: impl FnMut(&GridWorld, &[usize]) -> bool,
) -> usize {
    let mut rng = rng_for(seed, Stream::Movement);
    let mut prev = cells(world);
    for step in 1..=limit {
        let arrived = world.step(&mut rng).to_vec();
        check_step(world, &prev, step);
        if done(world, &arrived) {
            return step;
        }
        prev = cells(world);
    }
    panic!("not done after {limit} steps: {:?}", cells(world));
}

#[test]
fn head_on_meeting_in_a_one_cell_corridor_resolves() {
    for seed in 1..=5 {
        let mut w = ascii_world(TWO_ROOMS, &[(0, 1), (21, 1), (4, 1), (17, 1)]);
        // Agents start at the corridor mouths and cross to the far rooms.
        w.place_agents(&[2, 3]).unwrap();
        w.set_target(0, 1).unwrap();
        w.set_target(1, 0).unwrap();
        let mut arrived = [false; 2];
        let steps = run_until(&mut w, seed, 200, |_, a| {
            for &i in a {
                arrived[i] = true;
            }
            arrived == [true, true]
        });
        // One agent backs out of the corridor (≤ 12 steps) before both cross (21 steps each).
        assert!(steps <= 60, "seed {seed}: {steps} steps");
    }
}

#[test]
fn convoys_meeting_in_a_corridor_resolve() {
    for seed in 1..=5 {
        let nodes = [(0, 1), (21, 1), (4, 1), (17, 1), (3, 1), (18, 1)];
        let mut w = ascii_world(TWO_ROOMS, &nodes);
        // Two agents from each side.
        w.place_agents(&[2, 4, 3, 5]).unwrap();
        for a in 0..2 {
            w.set_target(a, 1).unwrap();
            w.set_target(a + 2, 0).unwrap();
        }
        let mut arrived = [false; 4];
        run_until(&mut w, seed, 600, |_, a| {
            for &i in a {
                arrived[i] = true;
            }
            arrived.iter().all(|&x| x)
        });
    }
}

#[test]
fn a_robot_parked_on_a_corridor_node_lets_another_pass() {
    for seed in 1..=5 {
        // Node 2 is in the middle of the corridor; agent 1 parks on it for good.
        let mut w = ascii_world(TWO_ROOMS, &[(0, 1), (21, 1), (10, 1)]);
        w.place_agents(&[0, 2]).unwrap();
        w.set_target(0, 1).unwrap();
        let mut parked_arrivals = 0;
        run_until(&mut w, seed, 300, |_, a| {
            parked_arrivals += a.iter().filter(|&&i| i == 1).count();
            a.contains(&0)
        });
        assert_eq!(
            parked_arrivals, 1,
            "the parked robot's arrival is reported once"
        );
        // Afterwards the parked robot returns to its node, without a second arrival.
        run_until(&mut w, seed, 100, |w, a| {
            assert!(!a.contains(&1));
            w.cell_of(1) == w.node_cell(2)
        });
    }
}

#[test]
fn two_agents_with_one_target_both_get_there_in_turn() {
    let open = ".......\n.......\n.......\n.......";
    let mut w = ascii_world(open, &[(3, 1), (0, 0), (6, 3)]);
    w.place_agents(&[1, 2]).unwrap();
    w.set_target(0, 0).unwrap();
    w.set_target(1, 0).unwrap();
    let mut rng = rng_for(3, Stream::Movement);
    let mut order = Vec::new();
    let mut prev = cells(&w);
    for step in 1..=100 {
        let arrived = w.step(&mut rng).to_vec();
        check_step(&w, &prev, step);
        prev = cells(&w);
        for a in arrived {
            order.push(a);
            if order.len() == 1 {
                // The first to arrive moves on, as a patrol layer would send it elsewhere.
                w.set_target(a, if a == 0 { 1 } else { 2 }).unwrap();
            }
        }
        if order.len() == 3 {
            break;
        }
    }
    // First arrival, then the other agent reaches the node, then the first its new node.
    assert_eq!(order.len(), 3, "{order:?}");
    assert_ne!(order[0], order[1]);
}

#[test]
fn agents_never_cross_diagonally_through_each_other() {
    // Agent 0 goes (0,0) -> (1,1), agent 1 goes (1,0) -> (0,1): both only have the diagonal.
    let mut w = ascii_world("..\n..", &[(0, 0), (1, 0), (1, 1), (0, 1)]);
    w.place_agents(&[0, 1]).unwrap();
    w.set_target(0, 2).unwrap();
    w.set_target(1, 3).unwrap();
    let mut rng = rng_for(1, Stream::Movement);
    let first = w.step(&mut rng).to_vec();
    assert_eq!(first, vec![0]);
    assert_eq!(
        w.cell_of(1),
        Cell::new(1, 0),
        "agent 1 waits instead of crossing"
    );
    assert_eq!(w.step(&mut rng), &[1]);
}

#[test]
fn retry_passes_let_a_queue_advance_in_one_step() {
    // A row of four agents heading east, the front one having the HIGHEST id: in a single pass
    // agent 0 would be blocked by agent 1 and so on.
    let corridor = "............";
    let mut w = ascii_world(corridor, &[(11, 0), (0, 0), (1, 0), (2, 0), (3, 0)]);
    w.place_agents(&[1, 2, 3, 4]).unwrap();
    for a in 0..4 {
        w.set_target(a, 0).unwrap();
    }
    let before = cells(&w);
    let mut rng = rng_for(1, Stream::Movement);
    w.step(&mut rng);
    for (a, &b) in before.iter().enumerate() {
        assert_eq!(
            w.cell_of(a),
            Cell::new(b.col + 1, 0),
            "agent {a} did not advance"
        );
    }
}

#[test]
fn straight_moves_are_preferred_and_arrival_is_reported_once() {
    let open = ".......\n.......\n.......";
    let mut w = ascii_world(open, &[(0, 0), (5, 2)]);
    w.place_agents(&[0]).unwrap();
    w.set_target(0, 1).unwrap();
    let mut rng = rng_for(1, Stream::Movement);
    let mut path = vec![w.cell_of(0)];
    let mut arrivals = 0;
    for _ in 0..10 {
        arrivals += w.step(&mut rng).len();
        path.push(w.cell_of(0));
    }
    // 5 steps (Chebyshev), straight E first while a straight move still gains.
    assert_eq!(
        &path[..6],
        &[
            Cell::new(0, 0),
            Cell::new(1, 0),
            Cell::new(2, 0),
            Cell::new(3, 0),
            Cell::new(4, 1),
            Cell::new(5, 2)
        ]
    );
    assert_eq!(arrivals, 1);
    // Re-targeting the node it stands on reports it again on the next step.
    w.set_target(0, 1).unwrap();
    assert_eq!(w.step(&mut rng), &[0]);
    assert_eq!(
        w.set_target(3, 0),
        Err(GridError::UnknownAgent { agent: 3, count: 1 })
    );
    assert_eq!(
        w.set_target(0, 9),
        Err(GridError::UnknownNode { node: 9, count: 2 })
    );
}
