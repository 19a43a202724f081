//! The learned model in fusion mode `gbp`: κ and the noise scales learned by epochs from
//! statistics no robot holds all of, against the replica's refit of everyone's data, and the
//! means against the exact solve of the learned model (docs/model.md §16), also after an
//! owner died for good and its patch was taken over (§17).

use rand::{RngExt, SeedableRng};

use super::carry_tests::nothing_of_lost;
use super::epoch::PARTS;
use super::membership::suspect_after;
use super::tests::{Channel, Net};
use crate::estimate::gbp::GbpState;
use crate::estimate::model::GbpParams;
use crate::estimate::model_fit::{Calibration, FitSettings, ModelFit};
use crate::estimate::stats_table::StatsTable;
use crate::estimate::{Attribution, Estimate, exact_solve};
use crate::rng::SimRng;
use crate::wire::{GBP_ITEMS_PER_MESSAGE, GbpItem};

fn learned() -> FitSettings {
    FitSettings {
        calibration: Calibration::Auto,
        attribution: Attribution::Naive,
        ..FitSettings::default()
    }
}

/// A smooth field over the map's bounding box.
fn field(net: &Net) -> Vec<f64> {
    let nodes = net.graph.nodes();
    let (x0, x1) = nodes
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), n| (a.min(n.x), b.max(n.x)));
    let (y0, y1) = nodes
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), n| (a.min(n.y), b.max(n.y)));
    nodes
        .iter()
        .map(|n| {
            let (u, v) = ((n.x - x0) / (x1 - x0), (n.y - y0) / (y1 - y0));
            (std::f64::consts::TAU * u).sin() * (std::f64::consts::PI * v).cos()
        })
        .collect()
}

/// `count` readings of the field by random robots at random nodes (the last three never
/// visited), noise σ 0.1 (robot 1's sensor twice as noisy as configured).
fn measure(net: &mut Net, truth: &[f64], rng: &mut SimRng, count: usize) {
    measure_with(net, truth, rng, count, None);
}

/// [`measure`], robot `stuck` (if any) reading 1.0 whatever the field.
fn measure_with(
    net: &mut Net,
    truth: &[f64],
    rng: &mut SimRng,
    count: usize,
    stuck: Option<usize>,
) {
    let n = net.graph.node_count();
    for _ in 0..count {
        let r = rng.random_range(0..net.peers.len());
        let node = rng.random_range(0..n - 3);
        let (a, b): (f64, f64) = (rng.random_range(1e-12..1.0), rng.random_range(0.0..1.0));
        let normal = (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos();
        let sigma = if r == 1 { 0.2 } else { 0.1 };
        let value = if stuck == Some(r) {
            1.0
        } else {
            truth[node] + sigma * normal
        };
        if net.dead[r] {
            continue;
        }
        net.measure(r, node, value, 100.0);
    }
}

/// The robots not killed, by id.
fn live(net: &Net) -> Vec<usize> {
    (0..net.peers.len()).filter(|&r| !net.dead[r]).collect()
}

/// Rounds until every live robot has been quiet (no GBP news, no record due or pending) for
/// five rounds in a row; returns the rounds run.
fn settle(net: &mut Net, ch: &mut Channel, refresh: usize, cap: usize) -> usize {
    let mut streak = 0;
    for k in 0..cap {
        net.round(ch, refresh);
        streak = if live(net).iter().all(|&r| net.peers[r].quiet()) {
            streak + 1
        } else {
            0
        };
        if streak == 5 {
            return k;
        }
    }
    panic!("not settled after {cap} rounds");
}

/// The replica's κ: its refit of a table holding every robot's readings.
fn replica_kappa(net: &Net) -> (f64, f64) {
    let (team, n) = (net.peers.len(), net.graph.node_count());
    let mut table = StatsTable::new(team, n);
    for (r, journal) in net.journals.iter().enumerate() {
        for &(node, value, precision) in journal {
            table.record_own(r, node, value, precision).unwrap();
        }
    }
    let mut fit = ModelFit::new(learned(), net.params, team, n);
    let gbp = GbpState::new(&net.graph, net.params).unwrap();
    fit.refit(&net.graph, &table, &gbp).unwrap();
    (fit.params().kappa, fit.noise_scale())
}

/// Every live robot holds the same epoch, κ and noise scales (bit for bit); returns the
/// first one's.
fn agreed(net: &Net) -> (GbpParams, Vec<f64>, u16) {
    let live = live(net);
    let l0 = net.peers[live[0]].learner().unwrap();
    for &r in &live {
        let l = net.peers[r].learner().unwrap();
        assert_eq!(l.epoch(), l0.epoch(), "robot {r}'s epoch");
        assert_eq!(l.model(), l0.model(), "robot {r}'s model");
        assert_eq!(l.scales(), l0.scales(), "robot {r}'s noise scales");
    }
    assert!(l0.model().settled, "the run of epochs has not ended");
    (l0.params(), l0.scales().to_vec(), l0.epoch())
}

/// The live robots agree on one learned model after more than one epoch, its κ within 5 %
/// of the replica's refit of every reading, and their means are its exact solve.
fn learned_one_model_like_the_replica(net: &Net, what: &str) {
    let (learned, scales, epoch) = agreed(net);
    let (replica, _) = replica_kappa(net);
    eprintln!(
        "{what}: κ {} (replica {replica}), epoch {epoch}",
        learned.kappa
    );
    assert!(epoch > 1, "the swarm learned nothing");
    assert!(
        (learned.kappa / replica - 1.0).abs() < 0.05,
        "κ {} vs {replica}",
        learned.kappa
    );
    check_exact(net, learned, &scales);
}

/// Every live robot's means against the exact solve of the learned model: κ, and every
/// robot's readings (a dead robot's too) at its noise scale. Returns the largest
/// |mean − exact|.
fn check_exact(net: &Net, params: GbpParams, scales: &[f64]) -> f64 {
    let n = net.graph.node_count();
    let mut unaries = vec![(0.0, 0.0); n];
    for (r, p) in net.peers.iter().enumerate() {
        let f = 1.0 / scales[r];
        for (i, u) in unaries.iter_mut().enumerate() {
            let (_, prec, sum) = p.own_unary(i);
            u.0 += f * prec;
            u.1 += f * sum;
        }
    }
    let exact = exact_solve(&net.graph, &params, &unaries).unwrap();
    let mut worst = 0.0f64;
    for r in live(net) {
        for (i, x) in exact.iter().enumerate() {
            match (net.peers[r].estimate(i), x) {
                (Estimate::Known { mean, .. }, Estimate::Known { mean: m, .. }) => {
                    worst = worst.max((mean - m).abs());
                }
                (Estimate::Unknown, Estimate::Unknown) => {}
                (got, want) => panic!("robot {r} node {i}: {got:?}, exact {want:?}"),
            }
        }
    }
    assert!(worst <= 1e-6, "max |mean - exact| = {worst:e}");
    worst
}

/// Streams readings, settles, and checks agreement, κ against the replica's and exactness.
fn learns_like_the_replica(map: &str, team: usize, seed: u64, readings: usize) -> (f64, f64) {
    let params = GbpParams {
        kappa: 1.0,
        ..GbpParams::default()
    };
    let mut net = Net::with_fit(map, team, params, learned());
    let truth = field(&net);
    let mut rng = SimRng::seed_from_u64(seed);
    let mut ch = Channel::ideal();
    for _ in 0..40 {
        measure(&mut net, &truth, &mut rng, readings / 40);
        net.round(&mut ch, 0);
    }
    let rounds = settle(&mut net, &mut ch, 0, 20_000);
    let (learned, scales, epoch) = agreed(&net);
    let (replica, replica_noise) = replica_kappa(&net);
    let ratio = learned.kappa / replica;
    eprintln!(
        "{map}: κ {:.4} (replica {replica:.4}, ratio {ratio:.4}), noise {:.4} (replica \
         {replica_noise:.4}), scales {scales:.3?}, epoch {epoch}, settled in {rounds} rounds",
        learned.kappa,
        net.peers[0].learner().unwrap().model().noise
    );
    assert!(
        (ratio - 1.0).abs() < 0.05,
        "κ {} against the replica's {replica}",
        learned.kappa
    );
    let worst = check_exact(&net, learned, &scales);
    (ratio, worst)
}

#[test]
fn cumberland_learns_the_replicas_kappa_and_solves_its_model_exactly() {
    learns_like_the_replica("cumberland", 8, 41, 1200);
}

#[test]
fn diag_floor1_learns_the_replicas_kappa_and_solves_its_model_exactly() {
    learns_like_the_replica("DIAG_floor1", 6, 43, 1500);
}

/// Loss, duplicates and reordering, and a robot restarted from its journal in the middle of
/// the learning: every robot still ends at the same epoch with the same κ (records are first
/// wins and relayed; the restarted robot catches up from the records its peers keep), κ
/// still within 5 % of the replica's, and the means the exact solve of that model.
#[test]
fn a_lossy_channel_and_a_restart_still_agree_on_one_learned_model() {
    let mut net = Net::with_fit("cumberland", 8, GbpParams::default(), learned());
    let truth = field(&net);
    let mut rng = SimRng::seed_from_u64(51);
    let mut ch = Channel {
        loss: 0.3,
        duplicate: 0.2,
        shuffle: true,
        rng: SimRng::seed_from_u64(52),
    };
    for k in 0..60 {
        measure(&mut net, &truth, &mut rng, 20);
        net.round(&mut ch, 8);
        if k == 45 {
            net.restart(5);
        }
    }
    for _ in 0..3000 {
        net.round(&mut ch, 8);
    }
    learned_one_model_like_the_replica(&net, "lossy");
}

/// Exchange rounds of a settled learned team refresh no record: a round sends nothing at all
/// (before, every round refreshed one complete record for the rest of the run, settled or
/// not: a third of what mode `gbp` sent with a learned model), while an announcement still
/// refreshes exactly one record, which is what repairs a lost one.
#[test]
fn a_settled_learned_team_refreshes_records_at_announcements_only() {
    let mut net = Net::with_fit("cumberland", 8, GbpParams::default(), learned());
    let truth = field(&net);
    let mut rng = SimRng::seed_from_u64(61);
    let mut ch = Channel::ideal();
    for _ in 0..30 {
        measure(&mut net, &truth, &mut rng, 20);
        net.round(&mut ch, 0);
    }
    settle(&mut net, &mut ch, 0, 20_000);
    let (learned, scales, epoch) = agreed(&net);
    assert!(epoch > 1, "the swarm learned nothing");
    check_exact(&net, learned, &scales);
    let records = |items: &[GbpItem]| {
        items
            .iter()
            .filter(|i| matches!(i, GbpItem::ModelStat { .. }))
            .count()
    };
    for (r, p) in net.peers.iter_mut().enumerate() {
        let round = p.take_due_items(4 * GBP_ITEMS_PER_MESSAGE, 0);
        assert!(round.is_empty(), "robot {r}'s settled round sent {round:?}");
        let (_, announcement) = p.take_items(4 * GBP_ITEMS_PER_MESSAGE, 0);
        assert_eq!(records(&announcement), PARTS, "robot {r}'s announcement");
    }
}

/// The world core's schedule (an announcement, then three exchange rounds, which refresh
/// records only while a run of epochs is under way) on a channel that loses 30 % and duplicates and reorders: the epochs still end
/// on one model, κ within 5 % of the replica's refit of every reading, and the means the
/// exact solve of that model.
#[test]
fn learning_over_the_world_cores_rounds_on_a_lossy_channel_agrees_on_one_model() {
    let mut net = Net::with_fit("cumberland", 8, GbpParams::default(), learned());
    let truth = field(&net);
    let mut rng = SimRng::seed_from_u64(71);
    let mut ch = Channel {
        loss: 0.3,
        duplicate: 0.2,
        shuffle: true,
        rng: SimRng::seed_from_u64(72),
    };
    let step = |net: &mut Net, ch: &mut Channel| {
        net.round(ch, 8);
        for _ in 0..3 {
            net.due_round(ch);
        }
    };
    for _ in 0..60 {
        measure(&mut net, &truth, &mut rng, 20);
        step(&mut net, &mut ch);
    }
    for _ in 0..3000 {
        step(&mut net, &mut ch);
    }
    learned_one_model_like_the_replica(&net, "rounds");
}

/// Records carry only what can be right: a robot outside the team, an unknown part, a κ
/// that is not positive or a count that is not a whole number are refused; a second copy of
/// a part (a duplicate, or a conflicting one) does not replace the first.
#[test]
fn records_are_first_wins_and_bad_parts_are_refused() {
    let graph = crate::map::patrol_graph::test_graphs::chain(4);
    let mut l = super::epoch::Learner::new(&graph, GbpParams::default(), 0, 2).unwrap();
    use super::epoch::RecordFate::*;
    assert_eq!(l.on_item(2, 0, 0, 1.0, 1.0), Refused);
    assert_eq!(l.on_item(1, 0, 6, 1.0, 1.0), Refused);
    assert_eq!(l.on_item(1, 0, 0, -1.0, 1.0), Refused);
    assert_eq!(l.on_item(1, 0, 5, 1.5, 1.0), Refused);
    assert_eq!(l.on_item(1, 0, 4, f64::NAN, 1.0), Refused);
    assert_eq!(l.on_item(1, 0, 0, 2.0, 1.0), Accepted);
    assert_eq!(l.on_item(1, 0, 0, 2.0, 1.0), Stale);
    assert_eq!(l.on_item(1, 0, 0, 3.0, 1.0), Stale);
    assert!(
        !l.advance(&[true; 2]),
        "one part of one robot's record is no epoch"
    );
    assert_eq!(l.epoch(), 0);
}

fn huber(k: f64) -> FitSettings {
    FitSettings {
        robust: crate::estimate::robust::RobustKernel::Huber { k },
        attribution: Attribution::Naive,
        ..FitSettings::default()
    }
}

/// The exact solve of the model the owners hold (each node's unary from its owner under the
/// live robots' view).
fn owners_exact(net: &Net, params: GbpParams) -> Vec<Estimate> {
    let own = net.peers[live(net)[0]].ownership().clone();
    let unaries: Vec<(f64, f64)> = (0..net.graph.node_count())
        .map(|i| net.peers[usize::from(own.owner_of_node(i))].model_unary(i))
        .collect();
    exact_solve(&net.graph, &params, &unaries).unwrap()
}

fn worst_against(net: &Net, exact: &[Estimate]) -> f64 {
    let mut worst = 0.0f64;
    for r in live(net) {
        for (i, x) in exact.iter().enumerate() {
            if let (Some(g), Some(m)) = (net.peers[r].estimate(i).mean(), x.mean()) {
                worst = worst.max((g - m).abs());
            }
        }
    }
    worst
}

/// A kernel whose threshold no row exceeds is the plain model exactly: every weight 1.0 (bit
/// for bit), the means the exact solve of the plain model (which is also the replica's
/// robust solution then: its weights are 1 too).
#[test]
fn a_kernel_no_row_exceeds_is_the_plain_solve() {
    let params = GbpParams {
        kappa: 450.0,
        ..GbpParams::default()
    };
    let mut net = Net::with_fit("cumberland", 8, params, huber(50.0));
    let truth = field(&net);
    let mut rng = SimRng::seed_from_u64(61);
    let mut ch = Channel::ideal();
    for _ in 0..30 {
        measure(&mut net, &truth, &mut rng, 20);
        net.round(&mut ch, 0);
    }
    settle(&mut net, &mut ch, 0, 5000);
    let mut plain = vec![(0.0, 0.0); net.graph.node_count()];
    for p in &net.peers {
        for (i, u) in plain.iter_mut().enumerate() {
            let (_, prec, sum) = p.own_unary(i);
            u.0 += prec;
            u.1 += sum;
        }
    }
    let exact = exact_solve(&net.graph, &params, &plain).unwrap();
    let worst = worst_against(&net, &exact);
    assert!(worst <= 1e-6, "max |mean - plain exact| = {worst:e}");
    assert_eq!(
        owners_exact(&net, params),
        exact,
        "the owners' model is the plain one"
    );
}

/// A stuck robot (robot 3 reads 1.0 everywhere) under Huber, κ learned: the owners discount
/// it, every robot's means are the exact solve of the re-weighed learned model after settle,
/// and the ranking error against the truth is smaller than without the kernel.
#[test]
fn a_stuck_robot_is_discounted_at_its_owners_and_the_weighted_model_solved_exactly() {
    let run = |fit: FitSettings| {
        let mut net = Net::with_fit("cumberland", 8, GbpParams::default(), fit);
        let truth = field(&net);
        let mut rng = SimRng::seed_from_u64(71);
        let mut ch = Channel::ideal();
        for _ in 0..40 {
            measure_with(&mut net, &truth, &mut rng, 30, Some(3));
            net.round(&mut ch, 0);
        }
        settle(&mut net, &mut ch, 0, 20_000);
        let params = net.peers[0].learner().unwrap().params();
        let worst = worst_against(&net, &owners_exact(&net, params));
        assert!(worst <= 1e-6, "max |mean - exact of the model| = {worst:e}");
        let mse = (0..net.graph.node_count())
            .filter_map(|i| Some((net.peers[0].estimate(i).mean()? - truth[i]).powi(2)))
            .sum::<f64>();
        (net, mse)
    };
    let (net, robust_mse) = run(FitSettings {
        calibration: Calibration::Auto,
        ..huber(crate::estimate::robust::DEFAULT_THRESHOLD)
    });
    let (_, plain_mse) = run(learned());
    agreed(&net);
    let own = net.peers[0].ownership().clone();
    let (mut w3, mut n3) = (0.0, 0.0);
    for i in 0..net.graph.node_count() {
        let owner = &net.peers[usize::from(own.owner_of_node(i))];
        if let Some(w) = owner.row_weight(i, 3) {
            w3 += w;
            n3 += 1.0;
        }
    }
    eprintln!(
        "stuck: robot 3's mean weight {:.3} over {n3} nodes; summed squared error {robust_mse:.4} \
         (plain {plain_mse:.4})",
        w3 / n3
    );
    assert!(
        w3 / n3 < 0.8,
        "the stuck robot is not discounted: {}",
        w3 / n3
    );
    assert!(robust_mse < plain_mse, "{robust_mse} vs {plain_mse}");
}

/// Learns, settles, then kills robot `dead` for good and streams on until every live robot
/// suspects it and its patch has been taken over. The epochs go on without the dead robot's
/// record (the readings streamed since start a new run of epochs, which must end), every
/// live robot ends on the same model, and after settle its means are the exact solve of
/// that learned model: of every robot's readings, the dead robot's included, at their noise
/// scales (`fit` without a kernel), or of the re-weighed model its owners hold (with one).
/// A takeover rebuilds a patch at the configured κ, so this fails unless the rebuild
/// re-applies the learned model and the weights.
fn takeover_under_the_learned_model(map: &str, team: usize, dead: usize, fit: FitSettings) {
    let params = GbpParams {
        kappa: 1.0,
        ..GbpParams::default()
    };
    let mut net = Net::with_fit(map, team, params, fit);
    let truth = field(&net);
    let mut rng = SimRng::seed_from_u64(81 + dead as u64);
    let mut ch = Channel::ideal();
    for _ in 0..40 {
        measure(&mut net, &truth, &mut rng, 30);
        net.round(&mut ch, 0);
    }
    settle(&mut net, &mut ch, 0, 20_000);
    let (before, _, epoch_before) = agreed(&net);
    assert!(epoch_before > 1, "{map}: nothing learned before the kill");
    let home = net.peers[dead].ownership().nodes_of(dead as u16);
    net.dead[dead] = true;
    for _ in 0..=suspect_after(team) + 1 {
        measure(&mut net, &truth, &mut rng, 2);
        net.round(&mut ch, 0);
    }
    let rounds = settle(&mut net, &mut ch, 0, 20_000);
    for r in live(&net) {
        assert!(
            !net.peers[r].live()[dead],
            "{map}: robot {r} believes {dead} alive"
        );
        for &i in &home {
            assert_ne!(net.peers[r].ownership().owner_of_node(i), dead as u16);
        }
    }
    nothing_of_lost(&mut net, dead);
    let (learned, scales, epoch) = agreed(&net);
    assert!(
        epoch > epoch_before,
        "{map}: no epoch completed without the dead robot (epoch {epoch})"
    );
    let (replica, _) = replica_kappa(&net);
    eprintln!(
        "{map}: κ {:.4} before the kill, {:.4} after (epoch {epoch_before} → {epoch}); the \
         replica's refit of every reading {replica:.4}",
        before.kappa, learned.kappa
    );
    assert!(
        (learned.kappa / replica - 1.0).abs() < 0.05,
        "{map}: κ {} after the kill, the replica's {replica}",
        learned.kappa
    );
    let worst = if fit.robust.is_none() {
        check_exact(&net, learned, &scales)
    } else {
        let worst = worst_against(&net, &owners_exact(&net, learned));
        assert!(
            worst <= 1e-6,
            "{map}: max |mean - exact of the model| = {worst:e}"
        );
        worst
    };
    eprintln!(
        "{map}: takeover of robot {dead}'s patch under κ {:.4} (epoch {epoch}), settled in \
         {rounds} rounds, max |mean - exact| {worst:e}",
        learned.kappa
    );
}

#[test]
fn cumberland_is_the_exact_solve_of_the_learned_model_after_a_takeover() {
    takeover_under_the_learned_model("cumberland", 8, 3, learned());
}

#[test]
fn a_held_out_map_is_the_exact_solve_of_the_learned_model_after_a_takeover() {
    takeover_under_the_learned_model("DIAG_floor1", 6, 0, learned());
}

#[test]
fn a_takeover_under_a_learned_model_and_a_kernel_solves_the_reweighed_model_exactly() {
    let fit = FitSettings {
        calibration: Calibration::Auto,
        ..huber(crate::estimate::robust::DEFAULT_THRESHOLD)
    };
    takeover_under_the_learned_model("cumberland", 8, 5, fit);
}
