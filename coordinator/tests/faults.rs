//! Fault plans in the in-process swarm (`swarmrank run`): kills, restarts, pauses, partitions,
//! lossy, duplicating and reordering channels, sensor faults. Every scenario checks the "lose
//! nothing" invariant against the world's ledger: with faults that heal before the end, no
//! measurement is missing and every surviving agent holds the same table. Where it matters, a
//! control run without anti-entropy shows that the check can fail.

use swarmrank_coordinator::config::RunConfig;
use swarmrank_coordinator::run::{NoTrace, RunReport, Swarm, resolve};
use swarmrank_sim_world::faults::{FaultAction, parse_fault_flag};

fn config(steps: u64, faults: &[&str]) -> RunConfig {
    let mut c = RunConfig {
        steps,
        ..RunConfig::default()
    };
    c.consensus.stop_at_consensus = false;
    c.consensus.series_every = 0;
    c.faults = faults
        .iter()
        .map(|f| parse_fault_flag(f).expect("valid flag"))
        .collect();
    c
}

fn run(c: &RunConfig) -> (Swarm, RunReport) {
    let mut swarm = Swarm::new(resolve(c).expect("resolves")).expect("swarm");
    let report = swarm.run_to_end(&mut NoTrace, |_| {}).expect("runs");
    (swarm, report)
}

fn assert_nothing_lost(r: &RunReport, survivors: usize, what: &str) {
    let l = r.ledger.as_ref().expect("ledger");
    assert!(l.measurements_taken > 0, "{what}: nothing measured");
    assert_eq!(l.measurements_lost, 0, "{what}: {l:?}");
    assert!(l.tables_identical, "{what}: tables differ");
    assert_eq!(l.surviving_agents.len(), survivors, "{what}");
}

#[test]
fn a_run_without_faults_loses_nothing_and_records_no_fault() {
    let (_, r) = run(&config(1500, &[]));
    assert_nothing_lost(&r, 8, "no faults");
    assert!(r.faults.is_empty());
    let l = r.ledger.as_ref().expect("ledger");
    assert_eq!(l.measurements_taken, r.measurements_taken);
}

#[test]
fn killing_one_then_three_agents_loses_none_of_what_they_sent() {
    let (swarm, r) = run(&config(1500, &["kill:1@300"]));
    assert_nothing_lost(&r, 7, "kill 1");
    assert_eq!(r.faults.len(), 1);
    assert_eq!(r.faults[0].step, 300);
    assert_eq!(r.faults[0].action, FaultAction::Kill { agent: 1 });
    assert!(swarm.agents().all(|(i, _)| i != 1));

    let (_, r) = run(&config(1500, &["kill:0@300", "kill:3@300", "kill:5@300"]));
    assert_nothing_lost(&r, 5, "kill 3 at once");
    assert!(r.faults.iter().all(|f| f.step == 300));
}

#[test]
fn a_killed_robot_stops_where_it_is() {
    let c = config(600, &["kill:2@300"]);
    let mut swarm = Swarm::new(resolve(&c).expect("resolves")).expect("swarm");
    swarm.start(&mut NoTrace).expect("start");
    while swarm.step() < 300 {
        swarm.advance(&mut NoTrace).expect("step");
    }
    let at_kill = swarm.world().position_m(2);
    let other = swarm.world().position_m(4);
    while swarm.step() < 600 {
        swarm.advance(&mut NoTrace).expect("step");
    }
    assert_eq!(swarm.world().position_m(2), at_kill);
    assert_ne!(
        swarm.world().position_m(4),
        other,
        "the others keep patrolling"
    );
}

#[test]
fn a_restarted_agent_replays_its_journal_and_resyncs_the_rest() {
    let (swarm, r) = run(&config(2000, &["kill:2@300", "restart:2@700"]));
    assert_nothing_lost(&r, 8, "kill + restart");
    let (_, a2) = swarm
        .agents()
        .find(|(i, _)| *i == 2)
        .expect("agent 2 is back");
    assert!(a2.counters().measurements_replayed > 0, "journal replayed");
    assert!(a2.counters().digests_sent > 0);

    // Control: without anti-entropy the restarted agent never learns what was measured
    // before its restart (upon-new-data messages carry only new entries).
    let mut c = config(2000, &["kill:2@300", "restart:2@700"]);
    c.estimators.anti_entropy_every = Some(0);
    let (_, r) = run(&c);
    let l = r.ledger.as_ref().expect("ledger");
    assert!(l.measurements_lost > 0, "{l:?}");
    assert!(!l.tables_identical);
}

#[test]
fn a_paused_agent_catches_up_after_resuming() {
    let (_, r) = run(&config(2000, &["pause:4@200..900"]));
    assert_nothing_lost(&r, 8, "pause");
    let kinds: Vec<_> = r
        .faults
        .iter()
        .map(|f| (f.step, f.action.clone()))
        .collect();
    assert_eq!(
        kinds,
        vec![
            (200, FaultAction::Pause { agent: 4 }),
            (900, FaultAction::Resume { agent: 4 })
        ]
    );
}

#[test]
fn two_halves_partitioned_for_1000_steps_agree_after_healing() {
    let c = config(2500, &["partition:0,1,2,3|4,5,6,7@200..1200"]);
    let mut swarm = Swarm::new(resolve(&c).expect("resolves")).expect("swarm");
    swarm.start(&mut NoTrace).expect("start");
    while swarm.step() < 1100 {
        swarm.advance(&mut NoTrace).expect("step");
    }
    let during = swarm.ledger();
    assert!(
        !during.tables_identical,
        "the halves cannot agree while split"
    );
    assert!(during.measurements_lost > 0);
    while swarm.step() < 2500 {
        swarm.advance(&mut NoTrace).expect("step");
    }
    assert_nothing_lost(&swarm.report(), 8, "partition healed");
}

#[test]
fn heavy_loss_heals_with_anti_entropy_and_not_without() {
    for loss in [0.5, 0.9] {
        let flag = "loss:0@2500".to_string();
        let mut c = config(3500, &[flag.as_str()]);
        c.comms.loss = loss;
        let (_, r) = run(&c);
        assert_nothing_lost(&r, 8, &format!("loss {loss}"));
        let ch = r.channel.expect("channel stats");
        assert!(ch.dropped_loss > 0);
    }
    let mut c = config(3500, &["loss:0@2500"]);
    c.comms.loss = 0.9;
    c.estimators.anti_entropy_every = Some(0);
    let (_, r) = run(&c);
    let l = r.ledger.as_ref().expect("ledger");
    assert!(l.measurements_lost > 0, "without anti-entropy: {l:?}");
}

#[test]
fn duplication_and_reordering_lose_nothing_and_count_nothing_twice() {
    let mut c = config(1500, &[]);
    c.comms.duplicate = 0.3;
    c.comms.latency_steps = 2;
    c.comms.jitter_steps = 3;
    let (swarm, r) = run(&c);
    assert_nothing_lost(&r, 8, "duplicate + reorder");
    assert!(r.channel.expect("stats").duplicated > 0);
    // Idempotent merge: no replica holds more of a robot's measurements than it took.
    let ledger = swarm.ledger();
    assert_eq!(ledger.measurements_taken, r.measurements_taken);
}

#[test]
fn a_stuck_sensor_reports_its_value_and_others_are_unaffected() {
    let (swarm, _) = run(&config(800, &["stuck:1=0.9@1..800"]));
    let (clean, _) = run(&config(800, &[]));
    let (_, a0) = swarm.agents().find(|(i, _)| *i == 0).expect("agent 0");
    let (_, c0) = clean.agents().find(|(i, _)| *i == 0).expect("agent 0");
    let nodes = swarm.run.bundle.graph.node_count();
    let mut stuck_entries = 0;
    for node in 0..nodes {
        let e = a0.table().entry(1, node);
        // Every reading after step 0 is stuck; the start reading (step 0) is not.
        if e.count > 0 && node != swarm.run.start_nodes[1] {
            let mean = e.weighted_sum / e.prec_sum;
            assert!((mean - 0.9).abs() < 1e-9, "node {node}: mean {mean}");
            stuck_entries += 1;
        }
        // The fault draws the same noise: agent 0's own readings are those of the clean run.
        assert_eq!(
            a0.table().entry(0, node),
            c0.table().entry(0, node),
            "node {node}"
        );
    }
    assert!(stuck_entries > 0);
}

#[test]
fn the_same_seed_gives_the_same_faults_and_results() {
    let c = config(
        1500,
        &["random-kill:3@200..800+restart:300", "loss:0.3@100"],
    );
    let (_, a) = run(&c);
    let (_, b) = run(&c);
    assert_eq!(
        serde_json::to_string(&a).expect("json"),
        serde_json::to_string(&b).expect("json")
    );
    assert_eq!(
        a.faults
            .iter()
            .filter(|f| matches!(f.action, FaultAction::Kill { .. }))
            .count(),
        3
    );
    let mut c2 = c.clone();
    c2.seed = 2;
    let (_, other) = run(&c2);
    let kills = |r: &RunReport| -> Vec<(u64, FaultAction)> {
        r.faults
            .iter()
            .map(|f| (f.step, f.action.clone()))
            .collect()
    };
    assert_ne!(kills(&a), kills(&other), "another seed draws another plan");
}

#[test]
fn out_of_range_faults_are_refused_before_anything_runs() {
    let c = config(1000, &["kill:9@100"]);
    let err = format!("{:#}", resolve(&c).err().expect("refused"));
    assert!(err.contains("faults[0]"), "{err}");
    let c = config(1000, &["kill:1@5000"]);
    assert!(resolve(&c).is_err());
}

/// The settle phase tells "not yet arrived" from "lost": with half the messages lost to the
/// very last step, something is still propagating at the stop, and after settling nothing is
/// lost; the run's figures are those of the stop, settled or not.
#[test]
fn half_loss_to_the_last_step_settles_to_nothing_lost_and_leaves_the_figures_alone() {
    let mut pending = 0;
    for seed in 1..=3 {
        let mut c = config(3000, &[]);
        c.seed = seed;
        c.comms.loss = 0.5;
        let (_, r) = run(&c);
        assert_nothing_lost(&r, 8, &format!("seed {seed}"));
        let l = r.ledger.as_ref().expect("ledger");
        assert!(l.settle_steps > 0, "seed {seed}: {l:?}");
        pending += l.measurements_pending_at_stop.expect("a census ran");
        c.settle_max_steps = 0;
        let (_, unsettled) = run(&c);
        let u = unsettled.ledger.as_ref().expect("ledger");
        assert_eq!((u.settle_steps, u.measurements_pending_at_stop), (0, None));
        assert_eq!(
            r.estimators, unsettled.estimators,
            "seed {seed}: figures moved"
        );
        assert_eq!(r.series, unsettled.series, "seed {seed}");
    }
    assert!(pending > 0, "no measurement was on its way at any stop");
}

/// Without anti-entropy lost messages are never made up: the settle phase runs to its bound
/// and the losses are reported as lost.
#[test]
fn settling_is_bounded_and_reports_what_cannot_be_made_up() {
    let mut c = config(800, &[]);
    c.comms.loss = 0.5;
    c.estimators.anti_entropy_every = Some(0);
    c.settle_max_steps = 120;
    let (_, r) = run(&c);
    let l = r.ledger.as_ref().expect("ledger");
    assert_eq!(l.settle_steps, 120, "{l:?}");
    assert!(l.measurements_lost > 0, "{l:?}");
    assert!(
        l.measurements_pending_at_stop >= Some(l.measurements_lost),
        "{l:?}"
    );
}
