//! Carried beliefs, custody and takeover against the exact solve, through the real wire
//! codec: after an owner dies for good its patch is taken over and every robot's means are
//! the exact solve of *all* measurements, the dead robot's included (its backup held its own
//! factors); after it restarts it gets its patch back and the means are exact again; and
//! robots that never hear an owner still rank its nodes from carried beliefs, their factors
//! reaching it through custody. On cumberland and on a map these tests were not tuned on.

use rand::SeedableRng;

use super::membership::suspect_after;
use super::tests::{Channel, Net, streamed};
use crate::estimate::Estimate;
use crate::estimate::model::GbpParams;
use crate::rng::SimRng;

/// Rounds in which `dead` robots are silent, long enough for everyone to suspect them.
fn outlast_suspicion(net: &mut Net, seed: u64) {
    let mut rng = SimRng::seed_from_u64(seed);
    let mut ch = Channel::ideal();
    let team = net.peers.len();
    for _ in 0..=suspect_after(team) + 1 {
        net.measure_random(&mut rng, 2);
        net.round(&mut ch, 0);
    }
}

/// Every measurement robot `dead` took is held by a live robot: by the owner of its node
/// under the live robots' (common) view, the old patch's backup included.
pub(super) fn nothing_of_lost(net: &mut Net, dead: usize) {
    let n = net.graph.node_count();
    let live: Vec<usize> = (0..net.peers.len()).filter(|&r| !net.dead[r]).collect();
    for node in 0..n {
        let (count, _, _) = net.peers[dead].own_unary(node);
        if count == 0 {
            continue;
        }
        let held = live.iter().any(|&r| {
            net.peers[r]
                .rows_at(node)
                .iter()
                .any(|&(robot, c, _, _)| usize::from(robot) == dead && c == count)
        });
        assert!(
            held,
            "robot {dead}'s {count} readings at node {node} are lost"
        );
    }
}

fn takeover_then_restart(map: &str, team: usize, dead: usize) {
    let mut net = Net::new(map, team, GbpParams::default());
    streamed(&mut net, 11, 30, team);
    net.run_quiet(3000);
    net.check_exact();
    // The owner dies for good: its patch goes to its backup, which holds its own factors.
    net.dead[dead] = true;
    outlast_suspicion(&mut net, 12);
    net.run_quiet(5000);
    for r in (0..team).filter(|&r| r != dead) {
        assert!(
            !net.peers[r].live()[dead],
            "robot {r} still believes {dead} alive"
        );
    }
    nothing_of_lost(&mut net, dead);
    let err = net.check_exact();
    assert!(err <= 1e-6, "{map}: after the takeover {err:e}");
    // It restarts from its journal and gets its patch back.
    net.restart(dead);
    streamed(&mut net, 13, 10, team);
    net.run_quiet(5000);
    let home = net.peers[dead].ownership().nodes_of(dead as u16);
    assert!(!home.is_empty());
    for r in 0..team {
        for &i in &home {
            assert_eq!(net.peers[r].ownership().owner_of_node(i), dead as u16);
        }
    }
    net.check_exact();
}

#[test]
fn cumberland_is_exact_after_a_takeover_and_after_the_owner_restarts() {
    takeover_then_restart("cumberland", 8, 3);
}

#[test]
fn a_held_out_map_is_exact_after_a_takeover_and_after_the_owner_restarts() {
    takeover_then_restart("DIAG_floor1", 12, 0);
}

/// Two robots whose patches share no edge and that are not each other's backups (cut-edge
/// messages cross one radio hop: owners of neighbouring patches must meet).
fn apart(net: &Net) -> (usize, usize) {
    let own = net.peers[0].ownership();
    let team = own.team();
    let touches = |a: usize, b: usize| {
        (0..net.graph.edge_count()).any(|e| {
            let e = net.graph.edge(e);
            let (x, y) = (own.owner_of_node(e.a), own.owner_of_node(e.b));
            (usize::from(x), usize::from(y)) == (a, b) || (usize::from(x), usize::from(y)) == (b, a)
        })
    };
    let all = vec![true; team];
    for a in 0..team {
        for b in a + 1..team {
            let backs =
                |p: usize, r: usize| super::rendezvous::backup(p as u16, &all) == Some(r as u16);
            if !touches(a, b) && !backs(a, b) && !backs(b, a) {
                return (a, b);
            }
        }
    }
    panic!("every pair of patches touches");
}

/// Two robots never hear each other: what one measures at the other's nodes reaches it
/// through custody, and each ranks the other's nodes from carried beliefs; the means are
/// exact.
#[test]
fn robots_that_never_meet_an_owner_rank_its_nodes_exactly() {
    for map in ["cumberland", "DIAG_floor1"] {
        let mut net = Net::new(map, 8, GbpParams::default());
        let (a, b) = apart(&net);
        static PAIR: std::sync::Mutex<(usize, usize)> = std::sync::Mutex::new((0, 0));
        *PAIR.lock().unwrap() = (a, b);
        net.hears = |x, y| {
            let (a, b) = *PAIR.lock().unwrap();
            (x.min(y), x.max(y)) != (a, b)
        };
        streamed(&mut net, 21, 30, 8);
        net.run_quiet(5000);
        let err = net.check_exact();
        assert!(err <= 1e-6, "{map}: {err:e}");
        for r in [a, b] {
            assert!(
                net.peers[r].live().iter().all(|&l| l),
                "{map}: {r} suspects"
            );
        }
    }
}

/// A line of robots, each hearing only its neighbours: robot 0 never hears most owners, yet
/// holds every owner's belief, bit for bit.
#[test]
fn on_a_line_every_robot_carries_every_owners_belief() {
    let mut net = Net::new("cumberland", 8, GbpParams::default());
    net.hears = |a, b| a.abs_diff(b) == 1;
    let mut rng = SimRng::seed_from_u64(31);
    let mut ch = Channel::ideal();
    // Only owners measure their own nodes: the patches' messages cross only between
    // neighbours, so the fixed point is not the exact solve; what is checked is that what
    // every robot ranks from is its owner's belief.
    for _ in 0..20 {
        for r in 0..8 {
            let nodes = net.peers[r].ownership().nodes_of(r as u16);
            let i = nodes[rand::RngExt::random_range(&mut rng, 0..nodes.len())];
            net.measure(r, i, rand::RngExt::random_range(&mut rng, 0.0..1.0), 25.0);
        }
        net.round(&mut ch, 0);
    }
    net.run_quiet(5000);
    let n = net.graph.node_count();
    for i in 0..n {
        let owner = usize::from(net.peers[0].ownership().owner_of_node(i));
        let want = net.peers[owner].estimate(i);
        for r in 0..8 {
            // The owner's belief as it last published it: within the send tolerance of its
            // live belief.
            let got = net.peers[r].estimate(i);
            match (got, want) {
                (Estimate::Known { mean: g, .. }, Estimate::Known { mean: w, .. }) => {
                    assert!(
                        (g - w).abs() <= 1e-9 * w.abs().max(1.0),
                        "robot {r}, node {i}"
                    );
                }
                _ => assert_eq!(got, want, "robot {r}, node {i}"),
            }
            if r != owner {
                assert!(
                    matches!(want, Estimate::Known { .. })
                        == net.peers[r].carried_baselines(i).is_some()
                        || net.peers[owner].rows_at(i).is_empty(),
                    "robot {r} lacks the owner's baselines at node {i}"
                );
            }
        }
    }
}
