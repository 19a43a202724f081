//! The statistics table as a CRDT: semilattice laws, convergence of replicas over a lossy,
//! duplicating, reordering channel, and no double counting (docs/model.md §10(b), §12.8).

use proptest::prelude::*;
use rand::RngExt;
use swarmrank_agent::estimate::{GbpParams, GbpState, RowDelta, StatsError, StatsTable};
use swarmrank_agent::map::{PatrolGraph, fixtures};
use swarmrank_agent::rng::{SimRng, Stream, rng_for};

const ROBOTS: usize = 3;
const NODES: usize = 5;

/// The full history of every robot's own row: `history[r][t]` is robot r's table after its
/// t-th measurement (t = 0: empty).
fn histories(ops: &[(usize, usize, f64, f64)]) -> Vec<Vec<StatsTable>> {
    let mut owners: Vec<StatsTable> = (0..ROBOTS)
        .map(|r| StatsTable::for_robot(ROBOTS, NODES, r).unwrap())
        .collect();
    let mut hist: Vec<Vec<StatsTable>> = owners.iter().map(|t| vec![t.clone()]).collect();
    for &(r, node, z, p) in ops {
        owners[r].record_own(r, node, z, p).unwrap();
        hist[r].push(owners[r].clone());
    }
    hist
}

/// A replica knowing robot r's row as of time `times[r]` (clamped to the history).
fn replica(hist: &[Vec<StatsTable>], times: &[usize]) -> StatsTable {
    let mut t = StatsTable::new(ROBOTS, NODES);
    for r in 0..ROBOTS {
        let h = &hist[r][times[r].min(hist[r].len() - 1)];
        t.merge_row(r, h.row(r)).unwrap();
    }
    t
}

/// Content of a table, ignoring the owner tag.
fn content(t: &StatsTable) -> (Vec<swarmrank_agent::estimate::Entry>, Vec<u64>) {
    let entries = (0..t.robots()).flat_map(|r| t.row(r).to_vec()).collect();
    (entries, t.versions().to_vec())
}

fn merged(a: &StatsTable, b: &StatsTable) -> StatsTable {
    let mut m = a.clone();
    m.merge(b).unwrap();
    m
}

fn ops_strategy() -> impl Strategy<Value = Vec<(usize, usize, f64, f64)>> {
    prop::collection::vec((0..ROBOTS, 0..NODES, 0.0..1.0f64, 10.0..400.0f64), 0..40)
}

fn times_strategy() -> impl Strategy<Value = Vec<usize>> {
    prop::collection::vec(0..45usize, ROBOTS)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn entrywise_merges_in_any_order_reach_the_join(
        ops in ops_strategy(),
        ta in times_strategy(),
        tb in times_strategy(),
        seed in any::<u64>(),
    ) {
        let h = histories(&ops);
        let (a, b) = (replica(&h, &ta), replica(&h, &tb));
        let mut items: Vec<(usize, usize)> = (0..ROBOTS)
            .flat_map(|r| (0..NODES).map(move |i| (r, i)))
            .collect();
        let mut rng: SimRng = rng_for(seed, Stream::Channel);
        rand::seq::SliceRandom::shuffle(&mut items[..], &mut rng);
        let mut x = a.clone();
        for (k, &(r, i)) in items.iter().enumerate() {
            x.merge_one(r, i, b.entry(r, i)).unwrap();
            if k % 3 == 0 {
                x.merge_one(r, i, b.entry(r, i)).unwrap(); // duplicate
            }
            // Whatever the order, the delta base is safe: a prefix version or 0.
            for rr in 0..ROBOTS {
                let base = x.delta_base(rr);
                prop_assert!(base == 0 || base == x.row_version(rr));
            }
        }
        prop_assert_eq!(content(&x), content(&merged(&a, &b)));
        for r in 0..ROBOTS {
            prop_assert_eq!(x.delta_base(r), x.row_version(r));
        }
    }

    #[test]
    fn merge_is_a_semilattice(
        ops in ops_strategy(),
        ta in times_strategy(),
        tb in times_strategy(),
        tc in times_strategy(),
    ) {
        let h = histories(&ops);
        let (a, b, c) = (replica(&h, &ta), replica(&h, &tb), replica(&h, &tc));
        // Idempotent.
        prop_assert_eq!(content(&merged(&a, &a)), content(&a));
        // Commutative.
        prop_assert_eq!(content(&merged(&a, &b)), content(&merged(&b, &a)));
        // Associative.
        prop_assert_eq!(
            content(&merged(&merged(&a, &b), &c)),
            content(&merged(&a, &merged(&b, &c)))
        );
        // The join is the replica at the later time of each row.
        let later: Vec<usize> = (0..ROBOTS).map(|r| ta[r].max(tb[r])).collect();
        prop_assert_eq!(content(&merged(&a, &b)), content(&replica(&h, &later)));
    }

    #[test]
    fn delta_from_own_version_equals_full_row(
        ops in ops_strategy(),
        ta in times_strategy(),
        tb in times_strategy(),
    ) {
        let h = histories(&ops);
        let (a, b) = (replica(&h, &ta), replica(&h, &tb));
        for r in 0..ROBOTS {
            let mut via_delta = a.clone();
            let delta = b.row_delta(r, a.row_version(r));
            via_delta.apply_delta(&delta).unwrap();
            let mut via_row = a.clone();
            via_row.merge_row(r, b.row(r)).unwrap();
            prop_assert_eq!(content(&via_delta), content(&via_row));
        }
    }

    #[test]
    fn gapped_delta_is_refused_without_change(
        ops in ops_strategy(),
        ta in times_strategy(),
        tb in times_strategy(),
        since in 0..45u64,
    ) {
        let h = histories(&ops);
        let (a, b) = (replica(&h, &ta), replica(&h, &tb));
        for r in 0..ROBOTS {
            let mut x = a.clone();
            let res = x.apply_delta(&b.row_delta(r, since));
            if since > a.row_version(r) {
                let is_gap = matches!(res, Err(StatsError::DeltaGap { .. }));
                prop_assert!(is_gap);
                prop_assert_eq!(content(&x), content(&a));
            } else {
                prop_assert!(res.is_ok());
            }
        }
    }
}

/// Gossip over a channel that loses, duplicates and reorders row deltas, sometimes computed
/// against a wrong (too high) base version; then a lossless tail. All replicas must end equal
/// to the owners' rows, with bit-identical node totals and GBP estimates.
#[test]
fn replicas_converge_under_loss_duplication_and_reordering() {
    for seed in 0..8 {
        let mut rng: SimRng = rng_for(seed, Stream::Channel);
        let robots = 6;
        let nodes = 12;
        let mut tables: Vec<StatsTable> = (0..robots)
            .map(|r| StatsTable::for_robot(robots, nodes, r).unwrap())
            .collect();
        let mut truth = StatsTable::new(robots, nodes);
        let mut in_flight: Vec<(usize, RowDelta)> = Vec::new();
        let send = |from: &StatsTable,
                    to_versions: &[u64],
                    to: usize,
                    rng: &mut SimRng,
                    lossy: bool,
                    in_flight: &mut Vec<(usize, RowDelta)>| {
            for r in from.rows_ahead_of(to_versions) {
                let mut since = to_versions[r];
                if lossy && rng.random_bool(0.2) {
                    since = rng.random_range(0..=from.row_version(r));
                }
                if lossy && rng.random_bool(0.5) {
                    continue; // lost
                }
                in_flight.push((to, from.row_delta(r, since)));
            }
        };
        for step in 0..400 {
            // A few measurements.
            let r = rng.random_range(0..robots);
            let (node, z, p) = (
                rng.random_range(0..nodes),
                rng.random::<f64>(),
                rng.random_range(10.0..400.0),
            );
            tables[r].record_own(r, node, z, p).unwrap();
            truth.record_own(r, node, z, p).unwrap();
            // A meeting: `a` sends to `b` using the version vector `b` advertised.
            let (a, b) = (rng.random_range(0..robots), rng.random_range(0..robots));
            if a != b {
                let adv = tables[b].delta_bases();
                send(&tables[a], &adv, b, &mut rng, true, &mut in_flight);
            }
            // Deliver some messages in random order, sometimes keeping a duplicate.
            for _ in 0..rng.random_range(0..4) {
                if in_flight.is_empty() {
                    break;
                }
                let k = rng.random_range(0..in_flight.len());
                let (to, msg) = if rng.random_bool(0.2) {
                    in_flight[k].clone()
                } else {
                    in_flight.swap_remove(k)
                };
                let before = tables[to].clone();
                if rng.random_bool(0.3) {
                    // Entry-wise delivery (the agents' "new data" messages), possibly only a
                    // later entry of the row: leaves holes that only full rows may fill.
                    for &(node, ref e) in msg.entries.iter().rev().take(1) {
                        tables[to]
                            .merge_one(msg.robot as usize, node as usize, e)
                            .unwrap();
                    }
                    continue;
                }
                match tables[to].apply_delta(&msg) {
                    Ok(_) => {}
                    Err(StatsError::DeltaGap { .. }) => assert_eq!(tables[to], before),
                    Err(e) => panic!("step {step}: {e}"),
                }
            }
        }
        // Lossless anti-entropy tail: everyone exchanges with everyone, a few rounds.
        in_flight.clear();
        for _ in 0..3 {
            for a in 0..robots {
                for b in 0..robots {
                    if a != b {
                        let adv = tables[b].delta_bases();
                        let mut q = Vec::new();
                        send(&tables[a], &adv, b, &mut rng, false, &mut q);
                        for (to, msg) in q {
                            tables[to].apply_delta(&msg).unwrap();
                        }
                    }
                }
            }
        }
        let g = ring(nodes);
        let mut reference = GbpState::new(&g, GbpParams::default()).unwrap();
        reference.set_unaries_from_table(&truth).unwrap();
        reference.iterate(20);
        for t in &tables {
            assert_eq!(content(t), content(&truth), "seed {seed}");
            for i in 0..nodes {
                let (a, b) = (t.node_totals(i), truth.node_totals(i));
                assert_eq!(a.prec_sum.to_bits(), b.prec_sum.to_bits());
                assert_eq!(a.weighted_sum.to_bits(), b.weighted_sum.to_bits());
            }
            let mut s = GbpState::new(&g, GbpParams::default()).unwrap();
            s.set_unaries_from_table(t).unwrap();
            s.iterate(20);
            assert_eq!(s.estimates(), reference.estimates());
        }
    }
}

/// A ring of `n` nodes, 5 m edges.
fn ring(n: usize) -> PatrolGraph {
    let edges: Vec<_> = (0..n).map(|i| (i, (i + 1) % n, 5.0)).collect();
    fixtures::graph("ring", &fixtures::on_a_line(n), &edges)
}

#[test]
fn echoes_and_self_merges_never_double_count() {
    let mut me = StatsTable::for_robot(2, 3, 0).unwrap();
    let mut peer = StatsTable::for_robot(2, 3, 1).unwrap();
    me.record_own(0, 1, 0.8, 100.0).unwrap();
    peer.record_own(1, 1, 0.6, 100.0).unwrap();
    let before = me.node_totals(1);
    // Re-merging one's own state.
    let copy = me.clone();
    assert_eq!(me.merge(&copy).unwrap().entries_changed, 0);
    assert_eq!(me.node_totals(1), before);
    // Five rounds of exchange in both directions (docs/model.md §10: fused totals would inflate to
    // 16× the precision); the totals stay at the sum of the two robots' own data.
    for _ in 0..5 {
        let m = me.clone();
        peer.merge(&m).unwrap();
        let p = peer.clone();
        me.merge(&p).unwrap();
    }
    assert_eq!(me.node_totals(1).prec_sum, 200.0);
    assert_eq!(peer.node_totals(1).prec_sum, 200.0);
    assert_eq!(me.row(0), copy.row(0));
    // A stale echo of my own row after I measured more changes nothing.
    let stale = peer.row_delta(0, 0);
    me.record_own(0, 1, 0.7, 100.0).unwrap();
    let now = *me.entry(0, 1);
    assert_eq!(me.apply_delta(&stale).unwrap().entries_changed, 0);
    assert_eq!(*me.entry(0, 1), now);
    // A robot that lost its state recovers its own row from a peer's echo.
    peer.merge(&me).unwrap();
    let mut rebooted = StatsTable::for_robot(2, 3, 0).unwrap();
    rebooted.apply_delta(&peer.row_delta(0, 0)).unwrap();
    assert_eq!(rebooted.row(0), me.row(0));
}

#[test]
fn bad_rows_and_shapes_are_rejected() {
    let mut t = StatsTable::new(2, 3);
    assert!(matches!(
        t.merge(&StatsTable::new(2, 4)),
        Err(StatsError::Shape(..))
    ));
    assert!(matches!(
        t.merge_row(2, &[Default::default(); 3]),
        Err(StatsError::RobotOutOfRange { .. })
    ));
    let bad = RowDelta {
        robot: 0,
        since: 0,
        version: 1,
        entries: vec![(7, Default::default())],
    };
    assert!(matches!(
        t.apply_delta(&bad),
        Err(StatsError::NodeOutOfRange { .. })
    ));
    assert!(StatsTable::for_robot(2, 3, 2).is_err());
}

#[test]
fn a_hole_from_single_entries_forces_a_full_row() {
    // Owner: node 0 at t = 1, node 1 at t = 2, node 2 at t = 3.
    let mut owner = StatsTable::for_robot(1, 3, 0).unwrap();
    for node in 0..3 {
        owner.record_own(0, node, 0.5, 10.0).unwrap();
    }
    let mut x = StatsTable::new(1, 3);
    x.merge_one(0, 2, owner.entry(0, 2)).unwrap();
    assert_eq!((x.row_version(0), x.delta_base(0)), (1, 0));
    // A delta computed against the version (1) would miss node 0 for ever: refused.
    assert!(matches!(
        x.apply_delta(&owner.row_delta(0, 1)),
        Err(StatsError::DeltaGap { .. })
    ));
    x.apply_delta(&owner.row_delta(0, x.delta_base(0))).unwrap();
    assert_eq!(x.row(0), owner.row(0));
    assert_eq!(x.delta_base(0), 3);
}
