//! Grid world on the real maps and on hand-made worlds: rasterising, snapping, reachability,
//! and the movement invariants checked on every step of randomised multi-agent runs.

// The crate root is this file, so the parts under `grid/` need explicit paths.
#[path = "grid/scenarios.rs"]
mod scenarios;
#[path = "grid/support.rs"]
mod support;
#[path = "grid/survey.rs"]
mod survey;

use swarmrank_agent::map::initial_poses;
use swarmrank_agent::rng::{Stream, rng_for};
use swarmrank_sim_world::grid::{GridConfig, GridWorld};

use support::*;

// Real maps

#[test]
fn every_map_builds_at_the_default_cell_size_with_all_nodes_reachable() {
    println!(
        "map              cell  grid     free   moved  max-snap(cells)  max-offset(m)  worst grid/edge"
    );
    for name in MAPS {
        let b = load(name);
        let world = build_default(&b);
        // move_base_arena's bottom-left room (vertex 9) has a ~0.5 m doorway that no 0.5 m cell
        // fits through without touching a wall pixel: the builder falls back to 0.4 m.
        let expected = if name == "move_base_arena" {
            0.4
        } else {
            GridConfig::DEFAULT_CELL_M
        };
        assert_eq!(world.cell_m(), expected, "{name}");
        let n = world.node_count();
        assert_eq!(n, b.graph.node_count());
        for a in 0..n {
            for c in 0..n {
                assert!(
                    world.path_len(a, c).is_some(),
                    "{name}: {a} -> {c} unreachable"
                );
            }
        }
        let costs = world.edge_cost_steps(&b.graph);
        assert_eq!(costs.len(), b.graph.edge_count());
        assert!(
            costs.iter().all(|c| c.is_finite() && *c >= 1.0),
            "{name}: {costs:?}"
        );
        let snaps = world.snaps();
        let max_snap = snaps.iter().map(|s| s.moved_cells).max().unwrap_or(0);
        assert!(max_snap <= 1, "{name}: a node moved {max_snap} cells");
        let worst = b
            .graph
            .edges()
            .iter()
            .zip(&costs)
            .map(|(e, &s)| s * world.cell_m() / reference_m(&b.graph, e))
            .fold(0.0f64, f64::max);
        // A closed doorway would force a long detour; short edges of 1–2 cells inflate the
        // ratio (worst measured: 1.43, a 0.7 m edge of DIAG_labs that became 2 steps).
        assert!(
            worst < 1.6,
            "{name}: an edge got {worst:.2}x longer on the grid"
        );
        let g = world.grid();
        println!(
            "{name:16} {:4}  {:3}x{:<3}  {:6} {:2}/{:<3}  {max_snap}  {:.3}  {worst:.2}",
            world.cell_m(),
            g.width(),
            g.height(),
            g.free_count(),
            snaps.iter().filter(|s| s.moved()).count(),
            n,
            snaps.iter().map(|s| s.offset_m).fold(0.0f64, f64::max),
        );
    }
}

#[test]
fn lobby_builds_with_and_without_its_image() {
    let b = load("lobby");
    let world = build_default(&b);
    assert_eq!(world.node_count(), b.graph.node_count());
    let open = GridWorld::build(&b.graph, None, &GridConfig::default()).unwrap();
    assert_eq!(
        open.grid().free_count(),
        (open.grid().width() * open.grid().height()) as usize
    );
    println!(
        "lobby: image {}x{} at {} m, open rectangle {}x{}",
        world.grid().width(),
        world.grid().height(),
        world.cell_m(),
        open.grid().width(),
        open.grid().height()
    );
}

#[test]
fn move_base_arena_separates_its_two_coincident_vertices() {
    let b = load("move_base_arena");
    let (p, q) = (b.graph.node(0), b.graph.node(2));
    assert_eq!(
        (p.x, p.y),
        (q.x, q.y),
        "upstream lists vertices 0 and 2 at one position"
    );
    let world = build_default(&b);
    assert_ne!(world.node_cell(0), world.node_cell(2));
    assert_eq!(world.snaps()[2].displaced_by, Some(0));
    assert_eq!(world.path_len(0, 2), Some(1));
}

#[test]
fn cumberland_start_poses_place_eight_agents_on_their_vertices() {
    let b = load("cumberland");
    let mut world = build_default(&b);
    let starts = initial_poses::start_vertices("cumberland", 8, &b.graph).unwrap();
    assert_eq!(starts, vec![30, 0, 12, 22, 33, 4, 26, 6]);
    let placed = world.place_agents(&starts).unwrap();
    for (a, &node) in starts.iter().enumerate() {
        assert_eq!(placed[a], world.node_cell(node));
        assert_eq!(world.cell_of(a), placed[a]);
        let [x, y] = world.position_m(a);
        let n = b.graph.node(node);
        assert!((x - n.x).hypot(y - n.y) <= 0.5 * 2f64.sqrt() * world.cell_m() + 0.5);
    }
    // Everyone starts on their target, so the first step reports all arrivals, once.
    let mut rng = rng_for(1, Stream::Movement);
    assert_eq!(world.step(&mut rng), &[0, 1, 2, 3, 4, 5, 6, 7]);
    assert!(world.step(&mut rng).is_empty());
}

#[test]
fn randomised_runs_keep_every_invariant_and_finish_every_trip() {
    // (map, agents, steps, dwell_max); seeds 1..=3 each.
    let runs = [
        ("cumberland", 8, 3000, 0),
        ("cumberland", 16, 3000, 4),
        ("DIAG_labs", 12, 3000, 3),
        ("DIAG_floor1", 16, 2000, 2),
        ("ctcv", 10, 3000, 3),
        ("1r5", 8, 2000, 4),
        ("move_base_arena", 8, 2000, 2),
        ("grid", 16, 2000, 0),
        ("example", 12, 2000, 3),
        ("broughton", 16, 1500, 2),
        ("lobby", 8, 2000, 2),
    ];
    for (name, agents, steps, dwell) in runs {
        let b = load(name);
        let base = build_default(&b);
        for seed in 1..=3u64 {
            let mut world = base.clone();
            let s = random_run(&mut world, agents, steps, seed, dwell);
            assert!(s.trips > agents as u64, "{name}: only {} trips", s.trips);
            println!(
                "{name:16} agents {agents:2} seed {seed}: {:5} trips, taken/ideal {:.3}, worst excess {} steps",
                s.trips,
                s.total_taken as f64 / s.total_ideal.max(1) as f64,
                s.worst_excess
            );
        }
    }
}

#[test]
fn crowded_runs_with_hot_spot_targets_finish_every_trip() {
    // (map, agents, hot-spot nodes, dwell_max): many agents sharing few targets in small maps.
    let runs = [
        ("1r5", 24, vec![0, 5, 11], 3),
        ("move_base_arena", 16, vec![9, 4, 7], 3),
        ("DIAG_labs", 20, vec![1, 4, 26, 13], 2),
        ("ctcv", 16, vec![0, 17, 9], 2),
        ("cumberland", 24, vec![0, 25, 38], 2),
    ];
    for (name, agents, hot, dwell) in runs {
        let b = load(name);
        let base = build_default(&b);
        for seed in 1..=3u64 {
            let mut world = base.clone();
            let s = run_with_targets(&mut world, agents, 3000, seed, dwell, &hot, CROWD_SLACK);
            println!(
                "{name:16} agents {agents:2} hot {hot:?} seed {seed}: {:5} trips, taken/ideal {:.3}, worst excess {}",
                s.trips,
                s.total_taken as f64 / s.total_ideal.max(1) as f64,
                s.worst_excess
            );
            assert!(
                s.trips > 2 * agents as u64,
                "{name}: only {} trips",
                s.trips
            );
        }
    }
}

#[test]
fn runs_are_deterministic_for_a_seed() {
    let b = load("cumberland");
    let base = build_default(&b);
    let trace = |seed: u64| {
        let mut w = base.clone();
        random_run(&mut w, 12, 400, seed, 2);
        cells(&w)
    };
    assert_eq!(trace(7), trace(7));
}
