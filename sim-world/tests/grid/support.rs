//! Shared helpers of the grid tests: map loading, hand-made worlds, the per-step invariant
//! checker and the randomised patrol-like run.

use std::collections::HashSet;

use rand::{RngExt, SeedableRng, seq::SliceRandom};
use swarmrank_agent::map::{
    Edge, MapBundle, MapMeta, NodeId, OccupancyImage, PatrolGraph, embedded, fixtures,
};
use swarmrank_agent::rng::{SimRng, Stream, rng_for};
use swarmrank_sim_world::grid::{Cell, Dir, Grid, GridConfig, GridWorld, MoveConfig};

pub const MAPS: [&str; 9] = [
    "cumberland",
    "grid",
    "example",
    "1r5",
    "DIAG_labs",
    "DIAG_floor1",
    "broughton",
    "ctcv",
    "move_base_arena",
];

pub fn load(name: &str) -> MapBundle {
    embedded::load(name).unwrap_or_else(|e| panic!("{name}: {e}"))
}

pub fn build_default(b: &MapBundle) -> GridWorld {
    let image = b.image.as_ref().map(|img| (img, &b.meta));
    GridWorld::build(&b.graph, image, &GridConfig::default())
        .unwrap_or_else(|e| panic!("{}: {e}", b.name))
}

// ---------------------------------------------------------------------------------------------
// Hand-made worlds

/// A graph on the given points (metres), edges chaining them in order.
pub fn graph_at(points: &[(f64, f64)]) -> PatrolGraph {
    let pairs: Vec<(usize, usize)> = (1..points.len()).map(|i| (i - 1, i)).collect();
    fixtures::geometric("hand-made", points, &pairs)
}

/// A world on an ASCII drawing with 1 m cells; nodes at the centres of `cells`.
pub fn ascii_world(art: &str, cells: &[(u32, u32)]) -> GridWorld {
    let grid = Grid::from_ascii(art, 1.0, [0.0, 0.0]).unwrap();
    let pts: Vec<(f64, f64)> = cells
        .iter()
        .map(|&(c, r)| (f64::from(c) + 0.5, f64::from(r) + 0.5))
        .collect();
    GridWorld::new(grid, &graph_at(&pts), 1.0, MoveConfig::default()).unwrap()
}

pub fn meta(resolution: f64) -> MapMeta {
    MapMeta {
        image: "hand.pgm".into(),
        resolution,
        origin: [0.0, 0.0, 0.0],
        negate: false,
        occupied_thresh: 0.65,
        free_thresh: 0.19,
    }
}

/// An image `w × h` px, free except where `wall(col, row_from_top)`.
pub fn image(w: u32, h: u32, wall: impl Fn(u32, u32) -> bool) -> OccupancyImage {
    let mut pixels = Vec::with_capacity((w * h) as usize);
    for row in 0..h {
        for col in 0..w {
            pixels.push(if wall(col, row) { 0 } else { 254 });
        }
    }
    OccupancyImage {
        width: w,
        height: h,
        maxval: 255,
        pixels,
    }
}

// ---------------------------------------------------------------------------------------------
// Invariants

/// Asserts every movement invariant between the cells before (`prev`) and after a step.
pub fn check_step(world: &GridWorld, prev: &[Cell], step: usize) {
    let grid = world.grid();
    let now: Vec<Cell> = (0..world.agent_count()).map(|a| world.cell_of(a)).collect();
    let mut seen = HashSet::new();
    for (a, (&p, &c)) in prev.iter().zip(&now).enumerate() {
        assert!(
            grid.is_free(c),
            "step {step}: agent {a} on blocked cell {c}"
        );
        assert!(seen.insert(c), "step {step}: two agents on {c}");
        if p != c {
            let dir = Dir::between(p, c)
                .unwrap_or_else(|| panic!("step {step}: agent {a} jumped {p} -> {c}"));
            assert!(
                grid.can_move(p, dir),
                "step {step}: agent {a} illegal {p} -> {c}"
            );
            if let Some((x, y)) = dir.components() {
                for part in [x, y] {
                    let side = grid.neighbour(p, part).unwrap();
                    assert!(
                        grid.is_free(side),
                        "step {step}: agent {a} cut corner at {side}"
                    );
                }
            }
        }
    }
    for a in 0..now.len() {
        for b in a + 1..now.len() {
            let (pa, ca, pb, cb) = (prev[a], now[a], prev[b], now[b]);
            assert!(
                !(pa != ca && ca == pb && cb == pa),
                "step {step}: agents {a} and {b} swapped {pa} <-> {pb}"
            );
            let diag = |p: Cell, c: Cell| p.col != c.col && p.row != c.row;
            if diag(pa, ca) && diag(pb, cb) {
                let corner_h = Cell::new(ca.col, pa.row);
                let corner_v = Cell::new(pa.col, ca.row);
                let crossed =
                    (pb == corner_h && cb == corner_v) || (pb == corner_v && cb == corner_h);
                assert!(
                    !crossed,
                    "step {step}: agents {a} and {b} crossed diagonally"
                );
            }
        }
    }
}

/// The grid with agents (`0-9a-z`, by id) and node cells (`o`), for failure messages.
pub fn render(world: &GridWorld) -> String {
    let g = world.grid();
    let mut art: Vec<Vec<char>> = g.to_ascii().lines().map(|l| l.chars().collect()).collect();
    let h = g.height() as usize;
    let mut put = |c: Cell, ch: char| art[h - 1 - c.row as usize][c.col as usize] = ch;
    for n in 0..world.node_count() {
        put(world.node_cell(n), 'o');
    }
    for a in 0..world.agent_count() {
        put(
            world.cell_of(a),
            char::from_digit((a % 36) as u32, 36).unwrap_or('?'),
        );
    }
    art.into_iter()
        .map(|l| l.into_iter().collect::<String>() + "\n")
        .collect()
}

pub fn cells(world: &GridWorld) -> Vec<Cell> {
    (0..world.agent_count()).map(|a| world.cell_of(a)).collect()
}

/// Steps allowed for a trip of `d` steps on an empty grid before we call it a deadlock.
pub fn trip_bound(d: u32, slack: u64) -> u64 {
    4 * u64::from(d) + slack
}

/// Slack for ordinary runs (targets spread over all nodes): the worst measured excess is 19.
pub const SLACK: u64 = 150;
/// Slack for hot-spot runs (10+ agents converging on one cell): worst measured excess 445 steps
/// over 12 seeds (move_base_arena, 16 agents on 3 targets), so this is a deadlock check only.
pub const CROWD_SLACK: u64 = 1500;

#[derive(Debug, Default)]
pub struct RunStats {
    pub trips: u64,
    /// Worst (steps taken − empty-grid steps) over all trips.
    pub worst_excess: u64,
    /// Total steps taken / total empty-grid steps.
    pub total_taken: u64,
    pub total_ideal: u64,
}

/// Agents walk to random nodes; on arrival they dwell 0..=`dwell_max` steps (parked on the node
/// cell, blocking others) and get a new random target. Invariants are checked every step and
/// every trip must finish within `trip_bound`.
pub fn random_run(
    world: &mut GridWorld,
    agents: usize,
    steps: usize,
    seed: u64,
    dwell_max: u64,
) -> RunStats {
    let all: Vec<NodeId> = (0..world.node_count()).collect();
    run_with_targets(world, agents, steps, seed, dwell_max, &all, SLACK)
}

/// [`random_run`] with new targets drawn from `targets` only (hot spots crowd agents).
pub fn run_with_targets(
    world: &mut GridWorld,
    agents: usize,
    steps: usize,
    seed: u64,
    dwell_max: u64,
    targets: &[NodeId],
    slack: u64,
) -> RunStats {
    let nodes = world.node_count();
    let mut test_rng = SimRng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9));
    let mut order: Vec<NodeId> = (0..nodes).collect();
    order.shuffle(&mut test_rng);
    let starts: Vec<NodeId> = (0..agents).map(|k| order[k % nodes]).collect();
    world.place_agents(&starts).unwrap();
    let mut move_rng = rng_for(seed, Stream::Movement);
    let mut stats = RunStats::default();
    // Per agent: step the trip began, empty-grid length, release step while dwelling.
    let mut began = vec![0u64; agents];
    let mut ideal: Vec<u32> = (0..agents)
        .map(|a| world.remaining_steps(a).unwrap())
        .collect();
    let mut release: Vec<Option<u64>> = vec![None; agents];
    let mut prev = cells(world);
    for step in 1..=steps as u64 {
        for a in 0..agents {
            if release[a].is_some_and(|r| r <= step) {
                release[a] = None;
                let mut k = test_rng.random_range(0..targets.len());
                if targets[k] == world.target(a) {
                    k = (k + 1) % targets.len();
                }
                let t = targets[k];
                world.set_target(a, t).unwrap();
                // This step's move is the trip's first.
                began[a] = step - 1;
                ideal[a] = world.remaining_steps(a).unwrap();
            }
        }
        let arrived = world.step(&mut move_rng).to_vec();
        check_step(world, &prev, step as usize);
        for &a in &arrived {
            assert_eq!(
                world.cell_of(a),
                world.node_cell(world.target(a)),
                "arrival off target"
            );
            assert!(release[a].is_none(), "agent {a} arrived twice");
            let taken = step - began[a];
            stats.trips += 1;
            stats.total_taken += taken;
            stats.total_ideal += u64::from(ideal[a]);
            stats.worst_excess = stats
                .worst_excess
                .max(taken.saturating_sub(u64::from(ideal[a])));
            release[a] = Some(step + test_rng.random_range(0..=dwell_max));
        }
        for a in 0..agents {
            if release[a].is_none() {
                assert!(
                    step - began[a] <= trip_bound(ideal[a], slack),
                    "step {step}: agent {a} stuck for {} steps on a {}-step trip (cell {}, target {} at {})\n{}targets {:?}",
                    step - began[a],
                    ideal[a],
                    world.cell_of(a),
                    world.target(a),
                    world.node_cell(world.target(a)),
                    render(world),
                    (0..agents).map(|a| world.target(a)).collect::<Vec<_>>()
                );
            }
        }
        prev = cells(world);
    }
    stats
}

/// Length an edge should have at least: its drawn cost or, where upstream lists a cost below
/// the straight-line distance (move_base_arena 8–13: 0.8 m for 1.8 m), the distance.
pub fn reference_m(graph: &PatrolGraph, e: &Edge) -> f64 {
    e.length_m.max(graph.distance_m(e.a, e.b)).max(1e-9)
}
