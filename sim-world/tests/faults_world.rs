//! World-side faults: inactive (killed) robots, sensor faults, the ledger counts.

use swarmrank_agent::map::{embedded, fixtures};
use swarmrank_agent::rng::{Stream, rng_for};
use swarmrank_sim_world::faults::{FaultAction, SensorFault};
use swarmrank_sim_world::field::BetaFieldParams;
use swarmrank_sim_world::grid::{Grid, GridWorld, MoveConfig};
use swarmrank_sim_world::world::{Measurement, World, WorldError, WorldParams};

const AGENTS: usize = 4;

fn world(seed: u64) -> World {
    let b = embedded::load("grid").unwrap();
    let mut w = World::new(
        &b,
        WorldParams {
            pose: Default::default(),
            cell_size_m: None,
            agents: AGENTS,
            seed,
            sigma: 0.1,
            field: BetaFieldParams::default(),
        },
    )
    .unwrap();
    assert!(w.grid().node_count() >= 8);
    w.place_agents(&[0, 2, 4, 6]).unwrap();
    w
}

/// A fixed patrol that ignores readings: the visit sequence depends on movement only.
fn next_node(w: &World, agent: usize, node: usize) -> usize {
    (node + 3 + 2 * agent) % w.grid().node_count()
}

/// One step: the arrivals get their next target. Returns the arrivals.
fn step(w: &mut World) -> Vec<Measurement> {
    let arrived = w.step().to_vec();
    for m in &arrived {
        let next = next_node(w, m.agent, m.node);
        w.set_target(m.agent, next).unwrap();
    }
    arrived
}

#[test]
fn an_inactive_robot_stays_put_and_measures_nothing_while_the_others_move() {
    let mut w = world(3);
    w.start_measurements();
    // Run until robot 1 is between nodes, then kill it there.
    let mut guard = 0;
    loop {
        step(&mut w);
        guard += 1;
        assert!(guard < 500, "robot 1 never left a node");
        if w.now() > 10 && w.grid().remaining_steps(1).unwrap() > 3 {
            break;
        }
    }
    assert!(w.apply(&FaultAction::Kill { agent: 1 }).unwrap());
    assert!(!w.is_active(1));
    let killed_at = w.now();
    let frozen = w.position_m(1);
    let others: Vec<[f64; 2]> = [0, 2, 3].iter().map(|&a| w.position_m(a)).collect();
    let mut moved = [false; 3];
    for _ in 0..300 {
        let arrived = step(&mut w);
        assert!(arrived.iter().all(|m| m.agent != 1), "a dead robot arrived");
        assert_eq!(w.position_m(1), frozen, "a dead robot moved at {}", w.now());
        for (k, &a) in [0, 2, 3].iter().enumerate() {
            moved[k] |= w.position_m(a) != others[k];
        }
    }
    assert_eq!(moved, [true; 3], "the live robots kept moving");
    assert!(
        w.ledger()
            .iter()
            .all(|m| m.agent != 1 || m.step <= killed_at),
        "a dead robot measured"
    );
    let live_after = w.ledger().iter().filter(|m| m.step > killed_at).count();
    assert!(live_after > 10, "the others measured {live_after} times");

    // Restarted mid-way, with a new target from wherever it stands.
    assert!(w.apply(&FaultAction::Restart { agent: 1 }).unwrap());
    let target = (w.target(1) + 1) % w.grid().node_count();
    w.set_target(1, target).unwrap();
    let restarted_at = w.now();
    let mut arrived_at = None;
    for _ in 0..300 {
        if step(&mut w)
            .iter()
            .any(|m| m.agent == 1 && m.node == target)
        {
            arrived_at = Some(w.now());
            break;
        }
    }
    assert!(
        arrived_at.is_some(),
        "the restarted robot never reached node {target}"
    );
    assert_ne!(w.position_m(1), frozen);
    assert!(
        w.ledger()
            .iter()
            .any(|m| m.agent == 1 && m.step > restarted_at)
    );
}

#[test]
fn an_inactive_robot_on_its_start_node_gives_no_start_measurement() {
    let mut w = world(3);
    w.set_active(2, false).unwrap();
    let ms = w.start_measurements();
    assert!(ms.iter().all(|m| m.agent != 2));
    assert!(ms.iter().any(|m| m.agent == 0), "{ms:?}");
}

/// The ledger of 400 steps with `fault` on one agent from the start.
fn ledger_with(fault: Option<(usize, SensorFault)>) -> (Vec<Measurement>, Vec<bool>, Vec<f64>) {
    let mut w = world(11);
    if let Some((agent, f)) = fault {
        w.set_sensor_fault(agent, Some(f)).unwrap();
    }
    w.start_measurements();
    for _ in 0..400 {
        step(&mut w);
    }
    (
        w.ledger().to_vec(),
        w.ledger_faulty().to_vec(),
        w.truth().to_vec(),
    )
}

#[test]
fn sensor_faults_give_the_stated_readings_and_leave_other_agents_alone() {
    let (base, base_faulty, truth) = ledger_with(None);
    assert!(base.len() > 40, "{} measurements", base.len());
    assert!(base_faulty.iter().all(|f| !f));
    let cases = [
        (1, SensorFault::Stuck(0.9)),
        (2, SensorFault::Bias(0.2)),
        (0, SensorFault::NoiseFactor(3.0)),
    ];
    for (agent, fault) in cases {
        let (got, faulty, _) = ledger_with(Some((agent, fault)));
        assert_eq!(got.len(), base.len(), "{fault:?} changed the visits");
        let mut seen = 0;
        for ((g, b), f) in got.iter().zip(&base).zip(&faulty) {
            assert_eq!((g.step, g.agent, g.node), (b.step, b.agent, b.node));
            assert_eq!(*f, g.agent == agent);
            if g.agent != agent {
                assert_eq!(
                    g.value, b.value,
                    "{fault:?} shifted agent {}'s noise",
                    g.agent
                );
                continue;
            }
            seen += 1;
            let t = truth[g.node];
            let want = match fault {
                SensorFault::Stuck(v) => v,
                SensorFault::Bias(o) => b.value + o,
                SensorFault::NoiseFactor(k) => t + k * (b.value - t),
                SensorFault::Outliers { .. } => unreachable!("not among the cases"),
            };
            assert!(
                (g.value - want).abs() < 1e-12,
                "{fault:?}: {} vs {want}",
                g.value
            );
            assert_ne!(g.value, b.value);
        }
        assert!(seen > 5, "agent {agent} measured {seen} times");
    }
}

#[test]
fn an_outlier_fault_puts_its_share_of_readings_off_by_exactly_k_sigma() {
    let (base, _, _) = ledger_with(None);
    let fault = SensorFault::Outliers {
        rate: 0.3,
        sigmas: 4.0,
    };
    let (got, faulty, _) = ledger_with(Some((1, fault)));
    assert_eq!(got.len(), base.len());
    let (mut own, mut off, mut up) = (0, 0, 0);
    for ((g, b), f) in got.iter().zip(&base).zip(&faulty) {
        assert_eq!((g.step, g.agent, g.node), (b.step, b.agent, b.node));
        if g.agent != 1 {
            assert_eq!(g.value, b.value, "other robots' readings are untouched");
            assert!(!f);
            continue;
        }
        own += 1;
        // σ = 0.1 in this world: an outlier is the healthy reading ± 0.4, nothing else.
        let d = g.value - b.value;
        assert_eq!(*f, d != 0.0, "flagged exactly when distorted");
        if d != 0.0 {
            assert!((d.abs() - 0.4).abs() < 1e-12, "offset {d}");
            off += 1;
            up += usize::from(d > 0.0);
        }
    }
    assert!(own >= 10, "agent 1 measured {own} times");
    assert!(
        off > 0 && off < own,
        "{off} of {own} readings were outliers"
    );
    assert!(up > 0 || off < 3, "both signs occur");
}

#[test]
fn a_sensor_fault_window_applied_by_actions_covers_exactly_its_steps() {
    let (base, _, _) = ledger_with(None);
    let mut w = world(11);
    w.start_measurements();
    for _ in 0..400 {
        match w.now() + 1 {
            100 => {
                let a = FaultAction::SensorFault {
                    agent: 3,
                    fault: SensorFault::Stuck(-1.0),
                };
                assert!(w.apply(&a).unwrap());
            }
            250 => assert!(w.apply(&FaultAction::SensorClear { agent: 3 }).unwrap()),
            _ => {}
        }
        step(&mut w);
    }
    let inside = |m: &Measurement| m.agent == 3 && (100..250).contains(&m.step);
    assert!(w.ledger().iter().filter(|m| inside(m)).count() > 2);
    for ((m, b), f) in w.ledger().iter().zip(&base).zip(w.ledger_faulty()) {
        assert_eq!(*f, inside(m));
        if inside(m) {
            assert_eq!(m.value, -1.0);
        } else {
            assert_eq!(m.value, b.value);
        }
    }
}

#[test]
fn actions_outside_the_world_are_declined_and_bad_agents_refused() {
    let mut w = world(1);
    for a in [
        FaultAction::Pause { agent: 1 },
        FaultAction::Resume { agent: 1 },
        FaultAction::SetLoss { loss: 0.5 },
        FaultAction::SetRange { range_m: None },
        FaultAction::PartitionHeal { id: 0 },
    ] {
        assert!(!w.apply(&a).unwrap(), "{a:?}");
    }
    assert!(w.is_active(1), "a pause leaves the robot driving");
    assert!(matches!(
        w.apply(&FaultAction::Kill { agent: 9 }),
        Err(WorldError::UnknownAgent {
            agent: 9,
            agents: 4
        })
    ));
    assert!(w.set_sensor_fault(4, None).is_err());
}

#[test]
fn ledger_counts_are_robot_major() {
    let mut w = world(5);
    w.start_measurements();
    for _ in 0..200 {
        step(&mut w);
    }
    let nodes = w.grid().node_count();
    let counts = w.ledger_counts(AGENTS, nodes);
    assert_eq!(counts.len(), AGENTS * nodes);
    assert_eq!(
        counts.iter().map(|&c| c as usize).sum::<usize>(),
        w.ledger().len()
    );
    for a in 0..AGENTS {
        for n in 0..nodes {
            let c = w
                .ledger()
                .iter()
                .filter(|m| m.agent == a && m.node == n)
                .count();
            assert_eq!(counts[a * nodes + n] as usize, c);
        }
    }
}

/// A 1 m grid from an ASCII drawing, nodes at the centres of `cells` (column, row from the
/// bottom), chained by edges.
fn ascii_world(art: &str, cells: &[(u32, u32)]) -> GridWorld {
    let grid = Grid::from_ascii(art, 1.0, [0.0, 0.0]).unwrap();
    let points: Vec<(f64, f64)> = cells
        .iter()
        .map(|&(c, r)| (f64::from(c) + 0.5, f64::from(r) + 0.5))
        .collect();
    let edges = fixtures::chain_edges(cells.len(), 1.0);
    let graph = fixtures::graph("hand-made", &points, &edges);
    GridWorld::new(grid, &graph, 1.0, MoveConfig::default()).unwrap()
}

const CORRIDOR: &str = "
    .......
";

const OPEN: &str = "
    .......
    .......
    .......
";

#[test]
fn a_parked_live_robot_is_nudged_aside_but_a_dead_one_is_not() {
    for dead in [false, true] {
        // Robot 1 parks on node 1 in the open; robot 0 wants node 1 too.
        let mut w = ascii_world(OPEN, &[(0, 1), (4, 1)]);
        w.place_agents(&[0, 1]).unwrap();
        w.set_target(0, 1).unwrap();
        w.set_active(1, !dead).unwrap();
        let parked = w.cell_of(1);
        let mut rng = rng_for(1, Stream::Movement);
        let mut arrived = false;
        for _ in 0..60 {
            let a = w.step(&mut rng).to_vec();
            arrived |= a.contains(&0);
            assert!(
                !(dead && a.contains(&1)),
                "a dead robot was reported as arrived"
            );
        }
        assert_eq!(arrived, !dead, "dead = {dead}");
        assert_eq!(w.cell_of(1) == parked, dead, "dead = {dead}");
    }
}

#[test]
fn live_robots_route_around_a_dead_one_and_a_corridor_stays_blocked() {
    // Open ground: robot 0 goes round the dead robot 1 standing between it and its target.
    let mut w = ascii_world(OPEN, &[(0, 1), (3, 1), (6, 1)]);
    w.place_agents(&[0, 1]).unwrap();
    w.set_target(0, 2).unwrap();
    w.set_target(1, 0).unwrap();
    w.set_active(1, false).unwrap();
    let mut rng = rng_for(2, Stream::Movement);
    let stays = w.cell_of(1);
    let arrived = (0..60).any(|_| w.step(&mut rng).contains(&0));
    assert!(arrived && w.cell_of(1) == stays);

    // A 1-cell corridor: the dead robot is a wall; it never yields, so robot 0 never passes.
    let mut w = ascii_world(CORRIDOR, &[(0, 0), (3, 0), (6, 0)]);
    w.place_agents(&[0, 1]).unwrap();
    w.set_target(0, 2).unwrap();
    w.set_target(1, 0).unwrap();
    w.set_active(1, false).unwrap();
    let mut rng = rng_for(2, Stream::Movement);
    let frozen = w.cell_of(1);
    for _ in 0..60 {
        assert!(!w.step(&mut rng).contains(&0));
        assert_eq!(w.cell_of(1), frozen);
    }
    // Back to life with a new target from where it stands, it drives there.
    w.set_active(1, true).unwrap();
    w.set_target(1, 2).unwrap();
    let arrived = (0..100).any(|_| w.step(&mut rng).contains(&1));
    assert!(arrived, "the restarted robot never reached node 2");
    assert_ne!(w.cell_of(1), frozen);
}
