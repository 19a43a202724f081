//! Behaviour of the patrol strategies and metrics: CGG walk invariants and quality, SEBS's
//! intention rule and tie-breaking, CR/HCR/RAND choices, and the monitor's idleness figures.

use std::sync::Arc;

use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use swarmrank_agent::map::{NodeId, PatrolGraph, embedded, fixtures};
use swarmrank_agent::patrol::sebs::{gain_posterior, intention_factor};
use swarmrank_agent::patrol::{
    CggStart, CggStrategy, CggWalk, Conscientious, G2Rule, IdlenessMonitor, PatrolContext,
    PatrolError, PatrolKind, PatrolParams, PatrolStrategy, SebsParams, SebsStrategy, make_strategy,
};
use swarmrank_agent::rng::{SimRng, Stream, rng_for};

// ---------------------------------------------------------------------------------------------
// Graph builders (parser-free).

/// A graph on points (metres) with Euclidean edge lengths.
fn geometric(name: &str, pts: &[(f64, f64)], edges: &[(usize, usize)]) -> PatrolGraph {
    fixtures::geometric(name, pts, edges)
}

/// A graph with explicit edge lengths (positions irrelevant).
fn weighted(n: usize, edges: &[(usize, usize, f64)]) -> PatrolGraph {
    fixtures::graph("weighted", &fixtures::on_a_line(n), edges)
}

/// The real Cumberland graph (40 nodes, 44 edges) from the maps shipped in the crate.
fn cumberland() -> PatrolGraph {
    embedded::load("cumberland")
        .expect("embedded cumberland")
        .graph
}

/// patrolling_sim's `cumberland_8` start vertices (30, 0, 12, 22, 33, 4, 26, 6).
fn cumberland_8_starts(g: &PatrolGraph) -> Vec<NodeId> {
    let starts = embedded::initial_poses()
        .expect("embedded initial poses")
        .start_vertices("cumberland", 8, g)
        .expect("cumberland_8 entry");
    assert_eq!(starts, vec![30, 0, 12, 22, 33, 4, 26, 6]);
    starts
}

/// Step costs like the world's: `ceil(length / cell)`, at least 1.
fn step_costs(g: &PatrolGraph, cell_m: f64) -> Vec<f64> {
    g.edges()
        .iter()
        .map(|e| (e.length_m / cell_m).ceil().max(1.0))
        .collect()
}

fn ctx(g: &PatrolGraph, team: usize) -> Arc<PatrolContext> {
    PatrolContext::new(g, &step_costs(g, 0.5), team).expect("valid context")
}

fn rng(agent: u32) -> SimRng {
    rng_for(7, Stream::Patrol { agent })
}

fn is_neighbour(g: &PatrolGraph, a: NodeId, b: NodeId) -> bool {
    g.neighbours(a).iter().any(|nb| nb.node == b)
}

/// Minimum spanning tree weight (Prim), a lower bound on any covering closed walk.
fn mst_length(g: &PatrolGraph) -> f64 {
    let n = g.node_count();
    let mut in_tree = vec![false; n];
    let mut best = vec![f64::INFINITY; n];
    best[0] = 0.0;
    let mut total = 0.0;
    for _ in 0..n {
        let v = (0..n)
            .filter(|&v| !in_tree[v])
            .min_by(|&a, &b| best[a].total_cmp(&best[b]))
            .unwrap();
        in_tree[v] = true;
        total += best[v];
        for nb in g.neighbours(v) {
            best[nb.node] = best[nb.node].min(g.edge(nb.edge).length_m);
        }
    }
    total
}

/// Random connected graph: a random spanning tree plus `extra` random edges.
fn random_connected(seed: u64, n: usize, extra: usize) -> PatrolGraph {
    let mut r = SimRng::seed_from_u64(seed);
    let pts: Vec<(f64, f64)> = (0..n)
        .map(|_| (r.random_range(0.0..50.0), r.random_range(0.0..40.0)))
        .collect();
    let mut edges = Vec::new();
    for v in 1..n {
        edges.push((r.random_range(0..v), v));
    }
    for _ in 0..extra {
        let (a, b) = (r.random_range(0..n), r.random_range(0..n));
        if a != b {
            edges.push((a, b));
        }
    }
    geometric("random", &pts, &edges)
}

// ---------------------------------------------------------------------------------------------
// A minimal discrete-event patrol loop (what the world does, without a grid).

/// Runs `n` robots of `kind` for `steps` steps; travel time of an edge = its step cost.
/// Returns the monitor and every (robot, from, to) move.
fn simulate(
    g: &PatrolGraph,
    kind: PatrolKind,
    starts: &[NodeId],
    steps: u64,
    params: &PatrolParams,
) -> (IdlenessMonitor, Vec<(u32, NodeId, NodeId)>) {
    let costs = step_costs(g, 0.5);
    let ctx = PatrolContext::new(g, &costs, starts.len()).unwrap();
    let mut bots: Vec<Box<dyn PatrolStrategy>> = (0..starts.len() as u32)
        .map(|a| make_strategy(kind, &ctx, a, params).unwrap())
        .collect();
    let mut rngs: Vec<SimRng> = (0..starts.len() as u32).map(rng).collect();
    let mut mon = IdlenessMonitor::new(g.node_count());
    let mut moves = Vec::new();
    // (current node, target, arrival step)
    let mut state: Vec<(NodeId, NodeId, u64)> = Vec::new();
    let travel = |a: NodeId, b: NodeId| {
        g.neighbours(a)
            .iter()
            .filter(|nb| nb.node == b)
            .map(|nb| costs[nb.edge] as u64)
            .min()
            .unwrap_or(0)
    };
    for (r, &s) in starts.iter().enumerate() {
        let t = bots[r].first_target(s, 0, &mut rngs[r]);
        mon.record_visit(s, 0, r as u32).unwrap();
        moves.push((r as u32, s, t));
        state.push((s, t, travel(s, t)));
        for (p, bot) in bots.iter_mut().enumerate() {
            if p != r {
                bot.on_peer_visit(r as u32, s, t, 0);
            }
        }
    }
    for step in 1..=steps {
        for r in 0..starts.len() {
            let (_, target, at) = state[r];
            if at != step {
                continue;
            }
            mon.record_visit(target, step, r as u32).unwrap();
            let next = bots[r].on_arrival(target, step, &mut rngs[r]);
            assert!(is_neighbour(g, target, next), "{kind}: {target}->{next}");
            moves.push((r as u32, target, next));
            state[r] = (target, next, step + travel(target, next).max(1));
            for (p, bot) in bots.iter_mut().enumerate() {
                if p != r {
                    bot.on_peer_visit(r as u32, target, next, step);
                }
            }
        }
    }
    (mon, moves)
}

// ---------------------------------------------------------------------------------------------
// CGG

fn assert_valid_walk(g: &PatrolGraph, w: &CggWalk) {
    let nodes = w.nodes();
    assert_eq!(nodes.first(), nodes.last(), "closed");
    assert!(w.covers_all());
    let mut seen = vec![false; g.node_count()];
    for &v in nodes {
        seen[v] = true;
    }
    assert!(seen.iter().all(|&s| s), "every node occurs");
    if g.node_count() > 1 {
        for p in nodes.windows(2) {
            assert!(
                is_neighbour(g, p[0], p[1]),
                "{} -> {} not adjacent",
                p[0],
                p[1]
            );
        }
        let len: f64 = w.edges().iter().map(|&e| g.edge(e).length_m).sum();
        assert!((len - w.length_m()).abs() < 1e-9);
    }
    assert_eq!(w.cycle().len(), w.period());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn cgg_walk_closed_covering_adjacent_on_random_graphs(
        seed in any::<u64>(), n in 1usize..28, extra in 0usize..12,
    ) {
        let g = random_connected(seed, n, extra);
        let w = CggWalk::build(&g).unwrap();
        assert_valid_walk(&g, &w);
        // Bounds: at least the MST, at most a depth-first tour of it (2 x MST).
        let mst = mst_length(&g);
        prop_assert!(w.length_m() >= mst - 1e-9);
        prop_assert!(w.length_m() <= 2.0 * mst + 1e-9);
    }

    #[test]
    fn cgg_even_starts_are_distinct_and_spread(
        seed in any::<u64>(), n in 4usize..24, extra in 0usize..8, team in 1usize..6,
    ) {
        let g = random_connected(seed, n, extra);
        let w = CggWalk::build(&g).unwrap();
        let team = team.min(n);
        let starts = w.start_positions(team);
        prop_assert_eq!(starts.len(), team);
        let mut nodes: Vec<_> = starts.iter().map(|s| s.0).collect();
        nodes.sort_unstable();
        nodes.dedup();
        prop_assert_eq!(nodes.len(), team, "distinct start nodes");
        for &(v, i) in &starts {
            prop_assert_eq!(w.cycle()[i], v);
        }
        // Robot 0 takes position 0 (arc 0 is its target); every robot takes the position
        // nearest (round the walk) to k * L / N among those on nodes no earlier robot took.
        prop_assert_eq!(starts[0].1, 0);
        let off = |i: usize, k: usize| {
            let d = (w.arc_at(i) - w.cost() * k as f64 / team as f64).abs();
            d.min(w.cost() - d)
        };
        for (k, &(_, pick)) in starts.iter().enumerate() {
            for i in 0..w.period() {
                if starts[..k].iter().all(|s| s.0 != w.cycle()[i]) {
                    prop_assert!(off(pick, k) <= off(i, k) + 1e-9, "robot {} not nearest", k);
                }
            }
        }
    }
}

#[test]
fn cgg_even_starts_on_a_ring_are_exact() {
    // 12 unit edges round a ring: 4 robots at arc 0, 3, 6, 9.
    let ring: Vec<_> = (0..12).map(|i| (i, (i + 1) % 12, 1.0)).collect();
    let w = CggWalk::build(&weighted(12, &ring)).unwrap();
    let arcs: Vec<f64> = w
        .start_positions(4)
        .iter()
        .map(|&(_, i)| w.arc_at(i))
        .collect();
    assert_eq!(arcs, vec![0.0, 3.0, 6.0, 9.0]);
    // More robots than nodes: every node is used before any is shared.
    let many = w.start_positions(14);
    let mut nodes: Vec<_> = many.iter().take(12).map(|s| s.0).collect();
    nodes.sort_unstable();
    nodes.dedup();
    assert_eq!(nodes.len(), 12);
}

#[test]
fn a_cgg_walk_rebuilt_from_its_cycle_is_the_same_walk() {
    let g = cumberland();
    let costs = step_costs(&g, 0.5);
    let built = CggWalk::build_with_costs(&g, &costs).unwrap();
    let given = CggWalk::from_cycle(&g, &costs, built.cycle()).unwrap();
    assert_eq!(given, built);
    // A context given the walk uses it, and keeps it.
    let c = ctx(&g, 8);
    assert!(c.cgg_walk_if_built().is_none());
    assert!(c.give_cgg_walk(given.clone()));
    assert!(!c.give_cgg_walk(given));
    assert_eq!(**c.cgg_walk(), built);
    for tiny in [weighted(1, &[]), weighted(2, &[(0, 1, 3.0)])] {
        let w = CggWalk::build(&tiny).unwrap();
        let costs: Vec<f64> = tiny.edges().iter().map(|e| e.length_m).collect();
        assert_eq!(CggWalk::from_cycle(&tiny, &costs, w.cycle()).unwrap(), w);
    }
    // A cycle from a broken file is refused, not followed.
    assert!(CggWalk::from_cycle(&g, &costs, &[]).is_err());
    assert!(CggWalk::from_cycle(&g, &costs, &[0, 10_000]).is_err());
    let path = weighted(3, &[(0, 1, 1.0), (1, 2, 1.0)]);
    assert!(CggWalk::from_cycle(&path, &[1.0, 1.0], &[0, 2]).is_err());
    assert!(CggWalk::from_cycle(&path, &[1.0], &[0, 1, 2, 1]).is_err());
}

#[test]
fn cgg_walk_is_deterministic_and_handles_tiny_graphs() {
    let g = random_connected(3, 20, 6);
    assert_eq!(CggWalk::build(&g).unwrap(), CggWalk::build(&g).unwrap());
    let one = weighted(1, &[]);
    let w = CggWalk::build(&one).unwrap();
    assert_eq!(w.cycle(), &[0]);
    assert_eq!(w.length_m(), 0.0);
    let two = weighted(2, &[(0, 1, 3.0)]);
    let w = CggWalk::build(&two).unwrap();
    assert_eq!(w.nodes(), &[0, 1, 0]);
    assert_eq!(w.length_m(), 6.0);
    let split = weighted(3, &[(0, 1, 1.0)]);
    assert_eq!(CggWalk::build(&split), Err(PatrolError::Disconnected));
}

#[test]
fn cgg_walk_is_optimal_on_known_shapes() {
    // A cycle of 6 unit edges: walk once round (6), not out-and-back.
    let ring: Vec<_> = (0..6).map(|i| (i, (i + 1) % 6, 1.0)).collect();
    assert_eq!(CggWalk::build(&weighted(6, &ring)).unwrap().length_m(), 6.0);
    // A star with three arms of 1, 2, 3: every arm twice = 12.
    let star = weighted(4, &[(0, 1, 1.0), (0, 2, 2.0), (0, 3, 3.0)]);
    assert_eq!(CggWalk::build(&star).unwrap().length_m(), 12.0);
    // Ring of 4 with a pendant of length 5 on node 2: 4 + 10.
    let lollipop = weighted(
        5,
        &[
            (0, 1, 1.0),
            (1, 2, 1.0),
            (2, 3, 1.0),
            (3, 0, 1.0),
            (2, 4, 5.0),
        ],
    );
    assert_eq!(CggWalk::build(&lollipop).unwrap().length_m(), 14.0);
}

#[test]
fn cgg_walk_on_cumberland_beats_mst_dfs() {
    let g = cumberland();
    assert_eq!((g.node_count(), g.edge_count()), (40, 44));
    let w = CggWalk::build(&g).unwrap();
    assert_valid_walk(&g, &w);
    let mst = mst_length(&g);
    println!(
        "cumberland CGG walk: {:.2} m, {} edges (MST {:.2} m, MST-DFS {:.2} m, sum of edges {:.2} m)",
        w.length_m(),
        w.period(),
        mst,
        2.0 * mst,
        g.total_length_m()
    );
    assert!((2.0 * mst - 412.5).abs() < 0.5, "MST-DFS reference figure");
    assert!(
        w.length_m() < 412.5 - 1.0,
        "shorter than the MST depth-first tour"
    );
    assert!(w.length_m() < 807.0);
    // patrolling_sim's cumberland_8 starts, placed along our walk by first occurrence.
    let starts = cumberland_8_starts(&g);
    let mut arcs: Vec<f64> = starts
        .iter()
        .map(|&v| w.arc_at(w.first_index_of(v).unwrap()))
        .collect();
    arcs.sort_by(f64::total_cmp);
    let gaps: Vec<f64> = (0..8)
        .map(|i| {
            let next = if i == 7 {
                arcs[0] + w.cost()
            } else {
                arcs[i + 1]
            };
            next - arcs[i]
        })
        .collect();
    println!("cumberland_8 starts on the walk, arc gaps (m): {gaps:.1?}");
    // Evenly spaced starts for 8: each gap within two longest edges of L/8.
    let even = w.start_positions(8);
    let longest = g.edges().iter().map(|e| e.length_m).fold(0.0, f64::max);
    let mut arcs: Vec<f64> = even.iter().map(|&(_, i)| w.arc_at(i)).collect();
    for (k, a) in arcs.iter().enumerate() {
        let target = w.cost() * k as f64 / 8.0;
        let d = (a - target).abs();
        assert!(
            d.min(w.cost() - d) <= 2.0 * longest,
            "robot {k} at {a} for {target}"
        );
    }
    arcs.sort_by(f64::total_cmp);
    arcs.dedup();
    assert_eq!(arcs.len(), 8);
}

/// Exact shortest covering closed walk of a graph whose 2-core is small: every edge outside
/// the 2-core is a bridge (crossed at least twice by any covering closed walk, exactly twice by
/// a depth-first excursion), plus the Held–Karp optimum tour of the core's metric closure.
fn exact_covering_walk_length(g: &PatrolGraph) -> Option<f64> {
    let n = g.node_count();
    let mut alive = vec![true; n];
    loop {
        let strip: Vec<usize> = (0..n)
            .filter(|&v| {
                alive[v] && g.neighbours(v).iter().filter(|nb| alive[nb.node]).count() <= 1
            })
            .collect();
        if strip.is_empty() {
            break;
        }
        for v in strip {
            alive[v] = false;
        }
    }
    let hanging: f64 = g
        .edges()
        .iter()
        .filter(|e| !(alive[e.a] && alive[e.b]))
        .map(|e| e.length_m)
        .sum();
    let core: Vec<usize> = (0..n).filter(|&v| alive[v]).collect();
    let m = core.len();
    if m == 0 {
        return Some(2.0 * hanging);
    }
    if m > 14 {
        return None; // too big for Held-Karp in a debug test
    }
    let mut d = vec![vec![f64::INFINITY; m]; m];
    for (i, row) in d.iter_mut().enumerate() {
        row[i] = 0.0;
    }
    for e in g.edges() {
        if let (Some(i), Some(j)) = (
            core.iter().position(|&v| v == e.a),
            core.iter().position(|&v| v == e.b),
        ) {
            d[i][j] = d[i][j].min(e.length_m);
            d[j][i] = d[i][j];
        }
    }
    for k in 0..m {
        for i in 0..m {
            for j in 0..m {
                d[i][j] = d[i][j].min(d[i][k] + d[k][j]);
            }
        }
    }
    let last = m - 1;
    let full = 1usize << last;
    let mut dp = vec![f64::INFINITY; full * last];
    for j in 0..last {
        dp[(1 << j) * last + j] = d[last][j];
    }
    for mask in 1..full {
        for j in (0..last).filter(|&j| mask & (1 << j) != 0) {
            let cur = dp[mask * last + j];
            if cur.is_finite() {
                for k in (0..last).filter(|&k| mask & (1 << k) == 0) {
                    let slot = &mut dp[(mask | (1 << k)) * last + k];
                    *slot = slot.min(cur + d[j][k]);
                }
            }
        }
    }
    let core_tour = (0..last)
        .map(|j| dp[(full - 1) * last + j] + d[j][last])
        .fold(f64::INFINITY, f64::min);
    Some(2.0 * hanging + if m == 1 { 0.0 } else { core_tour })
}

#[test]
fn cgg_walk_on_cumberland_is_the_shortest_covering_walk() {
    let g = cumberland();
    let exact = exact_covering_walk_length(&g).unwrap();
    let w = CggWalk::build(&g).unwrap();
    assert!(
        (w.length_m() - exact).abs() < 1e-6,
        "{} vs {exact}",
        w.length_m()
    );
    assert!((exact - 387.075).abs() < 1e-6);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// On random graphs whose 2-core is small enough for Held–Karp, the walk is optimal.
    #[test]
    fn cgg_walk_is_optimal_on_random_small_core_graphs(
        seed in any::<u64>(), n in 3usize..30, extra in 1usize..5,
    ) {
        let g = random_connected(seed, n, extra);
        let w = CggWalk::build(&g).unwrap();
        let exact = exact_covering_walk_length(&g);
        prop_assume!(exact.is_some());
        let exact = exact.unwrap();
        prop_assert!((w.length_m() - exact).abs() < 1e-6, "{} vs {}", w.length_m(), exact);
    }
}

#[test]
fn cgg_strategy_steps_along_the_walk_from_its_start() {
    let g = cumberland();
    let c = ctx(&g, 3);
    let walk = Arc::clone(c.cgg_walk());
    assert_valid_walk(&g, &walk);
    let mut r = rng(0);
    // First occurrence (initial_poses-style start).
    let start = 22;
    let mut s = CggStrategy::new(Arc::clone(&walk), None);
    let p0 = walk.first_index_of(start).unwrap();
    let mut target = s.first_target(start, 0, &mut r);
    let cyc = walk.cycle();
    for k in 1..=2 * walk.period() {
        assert_eq!(target, cyc[(p0 + k) % walk.period()]);
        target = s.on_arrival(target, k as u64, &mut r);
    }
    // Even spacing via the factory: robot 2 starts on its assigned node and position.
    let params = PatrolParams::default();
    let (node, pos) = walk.start_positions(3)[2];
    let mut b = make_strategy(PatrolKind::Cgg, &c, 2, &params).unwrap();
    assert_eq!(b.name(), "cgg");
    assert_eq!(
        b.first_target(node, 0, &mut r),
        cyc[(pos + 1) % walk.period()]
    );
    // Off-walk arrival: rejoin at that node's next occurrence.
    let mut s = CggStrategy::new(Arc::clone(&walk), Some(0));
    s.first_target(cyc[0], 0, &mut r);
    let off = cyc[walk.period() / 2];
    let next = s.on_arrival(off, 1, &mut r);
    assert!(is_neighbour(&g, off, next));
    assert_eq!(cyc[s.position()], off);
    // FirstOccurrence start ignores the even-spacing assignment.
    let fo = PatrolParams {
        cgg_start: CggStart::FirstOccurrence,
        ..PatrolParams::default()
    };
    let mut b = make_strategy(PatrolKind::Cgg, &c, 2, &fo).unwrap();
    let first = walk.first_index_of(node).unwrap();
    assert_eq!(
        b.first_target(node, 0, &mut r),
        cyc[(first + 1) % walk.period()]
    );
}

#[test]
fn cgg_single_robot_revisits_each_node_within_one_lap() {
    let g = cumberland();
    let c = ctx(&g, 1);
    let walk = Arc::clone(c.cgg_walk());
    let lap = walk.cost() as u64;
    let (mon, _) = simulate(&g, PatrolKind::Cgg, &[0], 5 * lap, &PatrolParams::default());
    let m = mon.metrics();
    assert_eq!(m.nodes_never_visited, 0);
    assert!(m.complete_cycles >= 4);
    assert_eq!(
        m.global_max_idleness,
        Some(lap),
        "a node seen once per lap waits a lap"
    );
    for n in &m.per_node {
        assert!(n.max.unwrap() <= lap);
    }
}

// ---------------------------------------------------------------------------------------------
// SEBS / GBS

/// Star: centre 0 with `k` leaves at different distances (step costs 2, 4, 6, ...).
fn star(k: usize) -> PatrolGraph {
    let edges: Vec<_> = (1..=k).map(|i| (0, i, i as f64)).collect();
    weighted(k + 1, &edges)
}

fn sebs(c: &Arc<PatrolContext>, agent: u32, g2: f64, intentions: bool) -> SebsStrategy {
    let p = SebsParams {
        g2: G2Rule::Fixed(g2),
        ..SebsParams::default()
    };
    SebsStrategy::new(Arc::clone(c), agent, &p, intentions).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// An announced neighbour is never chosen over an unannounced one of equal or higher gain.
    #[test]
    fn sebs_never_picks_announced_over_unannounced_with_equal_or_higher_gain(
        k in 2usize..7,
        team in 2usize..9,
        last in proptest::collection::vec(0u64..400, 7),
        intents in proptest::collection::vec(proptest::option::of(0usize..8), 8),
        g2 in prop_oneof![Just(0.5), Just(5.0), Just(100.0)],
        equal_idle in any::<bool>(),
        seed in any::<u64>(),
    ) {
        let g = star(k);
        let c = ctx(&g, team);
        let mut s = sebs(&c, 0, g2, true);
        let now = 500;
        for v in 1..=k {
            let lv = if equal_idle { 100.0 } else { last[v - 1] as f64 };
            s.idleness_mut().set_last_visit(v, lv);
        }
        for (r, i) in intents.iter().enumerate().take(team).skip(1) {
            s.set_intention(r as u32, i.map(|v| v % (k + 1)));
        }
        let mut r = SimRng::seed_from_u64(seed);
        let pick = s.decide(0, now, &mut r);
        let gain = |v: NodeId| {
            let cost = c.neighbours(0).iter().find(|nb| nb.node == v).unwrap().cost_steps;
            s.idleness().idleness(v, now) / cost.max(1.0)
        };
        let announced = |v: NodeId| s.intentions().iter().skip(1).any(|i| *i == Some(v));
        if announced(pick) {
            for v in 1..=k {
                prop_assert!(
                    announced(v) || gain(v) < gain(pick),
                    "picked announced {} (gain {}) over unannounced {} (gain {})",
                    pick, gain(pick), v, gain(v)
                );
            }
        }
    }

    /// CR always picks a neighbour of maximal own idleness.
    #[test]
    fn cr_picks_max_idleness(
        k in 2usize..7, last in proptest::collection::vec(0u64..50, 7), seed in any::<u64>(),
    ) {
        let g = star(k);
        let c = ctx(&g, 1);
        let mut s = Conscientious::new(Arc::clone(&c), false);
        for v in 1..=k {
            s.idleness_mut().set_last_visit(v, last[v - 1] as f64);
        }
        let mut r = SimRng::seed_from_u64(seed);
        let pick = s.decide(0, 60, &mut r);
        let best = (1..=k).map(|v| s.idleness().idleness(v, 60)).fold(f64::MIN, f64::max);
        prop_assert_eq!(s.idleness().idleness(pick, 60), best);
    }

    /// RAND only returns neighbours.
    #[test]
    fn rand_only_returns_neighbours(seed in any::<u64>(), n in 2usize..20, at in 0usize..20) {
        let g = random_connected(seed, n, 4);
        let c = ctx(&g, 1);
        let mut s = make_strategy(PatrolKind::Rand, &c, 0, &PatrolParams::default()).unwrap();
        let mut r = SimRng::seed_from_u64(seed ^ 1);
        let at = at % n;
        for step in 0..20 {
            let v = s.on_arrival(at, step, &mut r);
            prop_assert!(is_neighbour(&g, at, v));
        }
    }
}

#[test]
fn sebs_follows_hand_computed_posteriors() {
    // Star: leaf 1 at cost 2 steps, leaf 2 at cost 4 steps (0.5 m cells, lengths 1 m and 2 m).
    let g = star(2);
    let c = ctx(&g, 3);
    let mut s = sebs(&c, 0, 10.0, true);
    s.idleness_mut().set_last_visit(1, 90.0); // idle 10 -> gain 5
    s.idleness_mut().set_last_visit(2, 76.0); // idle 24 -> gain 6
    let mut r = rng(0);
    assert_eq!(s.decide(0, 100, &mut r), 2, "higher gain wins");
    // Robot 1 announces leaf 2: P2 = P(6) * 4/7 < P(5).
    s.on_peer_visit(1, 0, 2, 100);
    let p1 = gain_posterior(5.0, 0.1, 10.0);
    let p2 = gain_posterior(6.0, 0.1, 10.0) * intention_factor(1, 3);
    assert!(p2 < p1);
    assert!((s.score(1, 2.0, 100) - p1).abs() < 1e-12);
    assert!((s.score(2, 4.0, 100) - p2).abs() < 1e-12);
    assert_eq!(s.decide(0, 100, &mut r), 1);
    // GBS ignores the announcement.
    let mut gbs = sebs(&c, 0, 10.0, false);
    gbs.idleness_mut().set_last_visit(1, 90.0);
    gbs.idleness_mut().set_last_visit(2, 76.0);
    gbs.on_peer_visit(1, 0, 2, 99);
    assert_eq!(gbs.decide(0, 100, &mut r), 2);
    assert_eq!(gbs.name(), "gbs");
}

#[test]
fn sebs_ignores_own_messages_and_learns_from_peers() {
    let g = star(3);
    let c = ctx(&g, 2);
    let mut s = sebs(&c, 0, 10.0, true);
    s.on_peer_visit(0, 1, 2, 50); // own echo: ignored
    assert_eq!(s.idleness().idleness(1, 50), 50.0);
    assert_eq!(s.intentions()[0], None);
    s.on_peer_visit(1, 1, 0, 50);
    assert_eq!(s.idleness().idleness(1, 60), 10.0);
    assert_eq!(s.intentions()[1], Some(0));
    s.on_peer_visit(9, 2, 0, 55); // outside the team
    assert_eq!(s.idleness().idleness(2, 60), 60.0);
}

#[test]
fn sebs_tie_breaking_is_seeded() {
    // Five equal leaves, all idle the same: every decision is a five-way tie.
    let g = weighted(
        6,
        &[
            (0, 1, 1.0),
            (0, 2, 1.0),
            (0, 3, 1.0),
            (0, 4, 1.0),
            (0, 5, 1.0),
        ],
    );
    let c = ctx(&g, 1);
    let s = sebs(&c, 0, 10.0, true);
    let picks = |seed: u64| {
        let mut r = rng_for(seed, Stream::Patrol { agent: 0 });
        (0..24).map(|_| s.decide(0, 10, &mut r)).collect::<Vec<_>>()
    };
    assert_eq!(picks(1), picks(1), "same seed, same choices");
    assert_ne!(picks(1), picks(2), "another seed, other choices");
    let all = picks(3);
    assert!((1..=5).all(|v| all.contains(&v)));
}

#[test]
fn sebs_single_neighbour_is_returned_without_a_draw() {
    let g = star(3);
    let c = ctx(&g, 2);
    let mut s = sebs(&c, 0, 10.0, true);
    let mut a = rng(0);
    let b = a.clone();
    s.on_peer_visit(1, 2, 0, 5); // announced, but it is the only way out
    assert_eq!(s.on_arrival(1, 10, &mut a), 0);
    assert_eq!(a, b);
}

#[test]
fn start_vertex_counts_as_just_visited() {
    // Triangle 0-1-2 with unit edges. Starting at 0 the robot goes to 1 or 2; there, 0 and the
    // other corner are equally idle except that 0 counts as visited 0.1 step after the start,
    // so the robot goes on to the other corner instead of heading back.
    let g = weighted(3, &[(0, 1, 1.0), (1, 2, 1.0), (0, 2, 1.0)]);
    let c = ctx(&g, 1);
    for kind in [
        PatrolKind::Sebs,
        PatrolKind::Gbs,
        PatrolKind::Cr,
        PatrolKind::Hcr,
    ] {
        for seed in 0..8 {
            let mut r = rng_for(seed, Stream::Patrol { agent: 0 });
            let mut s = make_strategy(kind, &c, 0, &PatrolParams::default()).unwrap();
            let first = s.first_target(0, 0, &mut r);
            assert_ne!(first, 0);
            let second = s.on_arrival(first, 2, &mut r);
            assert_ne!(second, 0, "{kind}: went back to its start vertex");
        }
    }
}

#[test]
fn hcr_trades_closeness_against_idleness() {
    // Leaf 1 at cost 2, leaf 2 at cost 8 (step costs of 1 m and 4 m at 0.5 m).
    let g = weighted(3, &[(0, 1, 1.0), (0, 2, 4.0)]);
    let c = ctx(&g, 1);
    let mut h = Conscientious::new(Arc::clone(&c), true);
    let mut r = rng(0);
    // idl1 = 10, idl2 = 16: scores (8-2)/8 + 10/16 = 1.375 vs 0 + 1 = 1 -> near leaf.
    h.idleness_mut().set_last_visit(1, 90.0);
    h.idleness_mut().set_last_visit(2, 84.0);
    assert_eq!(h.decide(0, 100, &mut r), 1);
    // idl1 = 2, idl2 = 16: 0.75 + 0.125 = 0.875 < 1 -> far, idle leaf.
    h.idleness_mut().set_last_visit(1, 98.0);
    assert_eq!(h.decide(0, 100, &mut r), 2);
    // CR on the same state takes the most idle.
    let mut cr = Conscientious::new(Arc::clone(&c), false);
    cr.idleness_mut().set_last_visit(1, 90.0);
    cr.idleness_mut().set_last_visit(2, 84.0);
    assert_eq!(cr.decide(0, 100, &mut r), 2);
}

#[test]
fn auto_g2_is_the_gain_of_one_ideal_period() {
    let g = cumberland();
    let costs = step_costs(&g, 0.5);
    let c = PatrolContext::new(&g, &costs, 8).unwrap();
    let g2 = c.resolve_g2(&SebsParams::default());
    let mean = costs.iter().sum::<f64>() / costs.len() as f64;
    let expect = c.cgg_walk().cost() / 8.0 / mean;
    assert!((g2 - expect).abs() < 1e-9);
    println!("cumberland, 0.5 m cells, N = 8: auto G2 = {g2:.3}");
    let fixed = SebsParams {
        g2: G2Rule::Fixed(63.5),
        ..SebsParams::default()
    };
    assert_eq!(c.resolve_g2(&fixed), 63.5);
    assert_eq!("auto".parse::<G2Rule>(), Ok(G2Rule::Auto));
    assert_eq!("12.5".parse::<G2Rule>(), Ok(G2Rule::Fixed(12.5)));
    assert!("-1".parse::<G2Rule>().is_err());
}

#[test]
fn every_strategy_patrols_cumberland_and_visits_every_node() {
    let g = cumberland();
    let starts = cumberland_8_starts(&g);
    for kind in PatrolKind::ALL {
        let params = PatrolParams {
            cgg_start: CggStart::FirstOccurrence,
            ..PatrolParams::default()
        };
        let (mon, moves) = simulate(&g, kind, &starts, 6000, &params);
        let m = mon.metrics();
        assert_eq!(m.nodes_never_visited, 0, "{kind}");
        assert!(moves.iter().all(|&(_, a, b)| is_neighbour(&g, a, b)));
        println!(
            "{kind:>4}: graph avg {:.1}  worst avg {:.1}  global avg {:.1}  max {:?}  cycles {}",
            m.graph_avg_idleness.unwrap(),
            m.graph_worst_avg_idleness.unwrap(),
            m.global_avg_idleness.unwrap(),
            m.global_max_idleness,
            m.complete_cycles
        );
    }
}

#[test]
fn sebs_beats_random_walk_on_cumberland() {
    let g = cumberland();
    let starts = cumberland_8_starts(&g);
    let p = PatrolParams::default();
    let worst = |k| {
        let (m, _) = simulate(&g, k, &starts, 8000, &p);
        m.metrics().graph_worst_avg_idleness.unwrap()
    };
    assert!(worst(PatrolKind::Sebs) < worst(PatrolKind::Rand));
}

#[test]
fn kind_names_round_trip() {
    for k in PatrolKind::ALL {
        assert_eq!(k.to_string().parse::<PatrolKind>(), Ok(k));
        assert_eq!(k.to_string().to_uppercase().parse::<PatrolKind>(), Ok(k));
    }
    assert_eq!("random".parse::<PatrolKind>(), Ok(PatrolKind::Rand));
    assert!(matches!(
        "msp".parse::<PatrolKind>(),
        Err(PatrolError::UnknownKind(_))
    ));
}

#[test]
fn context_rejects_bad_input() {
    let g = star(2);
    assert!(matches!(
        PatrolContext::new(&g, &[1.0], 1),
        Err(PatrolError::CostTableLength { .. })
    ));
    assert!(matches!(
        PatrolContext::new(&g, &[1.0, f64::NAN], 1),
        Err(PatrolError::BadCost { edge: 1, .. })
    ));
    assert_eq!(
        PatrolContext::new(&g, &[1.0, 1.0], 0).err(),
        Some(PatrolError::EmptyTeam)
    );
    let c = ctx(&g, 2);
    assert!(matches!(
        make_strategy(PatrolKind::Sebs, &c, 2, &PatrolParams::default()),
        Err(PatrolError::AgentOutOfTeam { .. })
    ));
    let bad = PatrolParams {
        sebs: SebsParams {
            g1: 1.5,
            ..SebsParams::default()
        },
        ..PatrolParams::default()
    };
    assert!(make_strategy(PatrolKind::Sebs, &c, 0, &bad).is_err());
}

// ---------------------------------------------------------------------------------------------
// Idleness metrics

#[test]
fn idleness_metrics_match_a_hand_computed_sequence() {
    // 3 nodes. Node 0 visited at 10, 20, 40 -> intervals 10, 20 (time before 10 ignored).
    // Node 1 visited at 5, 35 -> interval 30. Node 2 visited once at 50 -> no interval.
    let mut m = IdlenessMonitor::new(3);
    let visits = [
        (1, 5, 0),
        (0, 10, 1),
        (0, 20, 0),
        (1, 35, 1),
        (0, 40, 1),
        (2, 50, 0),
    ];
    let mut returned = Vec::new();
    for (node, step, robot) in visits {
        returned.push(m.record_visit(node, step, robot).unwrap());
    }
    assert_eq!(
        returned,
        vec![None, None, Some(10), Some(30), Some(20), None]
    );
    let r = m.metrics();
    assert_eq!(r.unit, "steps");
    assert_eq!(r.total_visits, 6);
    assert_eq!(r.visits_per_robot, vec![3, 3]);
    assert_eq!(r.intervals, 3);
    assert_eq!(r.per_node[0].avg, Some(15.0));
    assert_eq!(r.per_node[0].std, Some(5.0));
    assert_eq!(r.per_node[0].max, Some(20));
    assert_eq!(r.per_node[1].avg, Some(30.0));
    assert_eq!(r.per_node[2].avg, None);
    assert_eq!(r.nodes_without_interval, 1);
    assert_eq!(r.nodes_never_visited, 0);
    assert_eq!(r.first_coverage_step, Some(50));
    // Graph level over nodes 0 and 1 only: mean(15, 30) = 22.5, worst 30, median 22.5, std 7.5.
    assert_eq!(r.graph_avg_idleness, Some(22.5));
    assert_eq!(r.graph_worst_avg_idleness, Some(30.0));
    assert_eq!(r.graph_median_idleness, Some(22.5));
    assert_eq!(r.graph_std_idleness, Some(7.5));
    assert_eq!(r.graph_avg_std_idleness, Some(2.5));
    // Global pooled over intervals 10, 20, 30: avg 20 (not 22.5), min 10, max 30.
    assert_eq!(r.global_avg_idleness, Some(20.0));
    assert_ne!(r.global_avg_idleness, r.graph_avg_idleness);
    assert_eq!(r.global_min_idleness, Some(10));
    assert_eq!(r.global_max_idleness, Some(30));
    let sd = r.global_std_idleness.unwrap();
    assert!((sd - (200.0f64 / 3.0).sqrt()).abs() < 1e-12);
    // Node 2 has no interval yet: complete cycles 0; one more visit makes it 1.
    assert_eq!(r.complete_cycles, 0);
    m.record_visit(2, 60, 0).unwrap();
    assert_eq!(m.metrics().complete_cycles, 1);
    assert!(m.record_visit(3, 61, 0).is_err());
}

#[test]
fn graph_and_global_averages_differ_when_visits_are_uneven() {
    // Node 0 visited every 2 steps, node 1 every 10 steps, over 100 steps.
    let mut m = IdlenessMonitor::new(2);
    for s in (0..=100).step_by(2) {
        m.record_visit(0, s, 0).unwrap();
    }
    for s in (0..=100).step_by(10) {
        m.record_visit(1, s, 1).unwrap();
    }
    let r = m.metrics();
    assert_eq!(r.graph_avg_idleness, Some(6.0)); // (2 + 10) / 2
    // Pooled: 50 intervals of 2 and 10 of 10 -> 200 / 60.
    assert!((r.global_avg_idleness.unwrap() - 200.0 / 60.0).abs() < 1e-12);
    assert_eq!(r.complete_cycles, 10);
    assert_eq!(r.global_max_idleness, Some(10));
    // The serde derive round-trips (postcard is the crate's wire codec).
    let bytes = postcard::to_allocvec(&r).unwrap();
    let back: swarmrank_agent::patrol::PatrolMetrics = postcard::from_bytes(&bytes).unwrap();
    assert_eq!(back, r);
}

#[test]
fn empty_monitor_reports_nothing() {
    let r = IdlenessMonitor::new(4).metrics();
    assert_eq!(r.graph_avg_idleness, None);
    assert_eq!(r.global_avg_idleness, None);
    assert_eq!(r.nodes_never_visited, 4);
    assert_eq!(r.complete_cycles, 0);
}

#[test]
fn cgg_walk_is_valid_on_every_shipped_map() {
    for name in embedded::names() {
        let g = embedded::load(name).expect("embedded map").graph;
        let w = CggWalk::build(&g).unwrap();
        assert_valid_walk(&g, &w);
        let mst = mst_length(&g);
        assert!(
            w.length_m() <= 2.0 * mst + 1e-9,
            "{name}: no worse than MST-DFS"
        );
        println!(
            "{name:>16}: {:3} nodes, walk {:8.2} m ({} edges), MST-DFS {:8.2} m",
            g.node_count(),
            w.length_m(),
            w.period(),
            2.0 * mst
        );
    }
}
