//! World-side faults: inactive (killed) robots, sensor faults, the ledger counts.

use swarmrank_agent::map::embedded;
use swarmrank_sim_world::faults::{FaultAction, SensorFault};
use swarmrank_sim_world::field::BetaFieldParams;
use swarmrank_sim_world::world::{Measurement, World, WorldError, WorldParams};

const AGENTS: usize = 4;

fn world(seed: u64) -> World {
    let b = embedded::load("grid").unwrap();
    let mut w = World::new(
        &b,
        WorldParams {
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
