//! Fusion mode `gbp` as real processes (`swarmrank launch --lockstep --fusion gbp`): the GBP
//! messages go through the world process's channel model exactly as they do in process, so
//! every output file and run.json (minus how it was executed) are the bytes of `swarmrank
//! run` — on an ideal channel, where after the settle phase every robot's means are the
//! exact solve of all measurements to 1e-6, and with loss and a kill/restart plan, where the
//! restarted agent rebuilds from its journal and its peers' messages, and with an owner
//! killed for good, whose patch its backup takes over — also while the swarm learns its
//! model (`--smoothness-kappa auto`), whose epochs go on without the dead robot.

mod multiprocess_support;

use std::time::Duration;

use multiprocess_support::{Swarm, assert_same_files, leftover_shm, prefix, reference};

const LIMIT: Duration = Duration::from_secs(180);

/// Mode `gbp` with a fixed κ (as the fusion-modes experiment runs it); the settle phase
/// gets an explicit bound, which it must end before.
const GBP: [&str; 6] = [
    "--fusion",
    "gbp",
    "--smoothness-kappa",
    "450",
    "--settle-max-steps",
    "400",
];
const SETTLE_BOUND: u64 = 400;

/// Runs `args` both ways and checks the bytes; returns the launch's run.json.
fn same_both_ways(args: &[&str]) -> serde_json::Value {
    let want = reference(args);
    let p = prefix();
    let mut swarm = Swarm::launch(&p, &[&["--lockstep"], args].concat());
    let status = swarm.wait(LIMIT);
    let out = swarm.stdout();
    assert!(
        status.success(),
        "launch {args:?} failed: {status:?}\n{out}"
    );
    assert_same_files(&swarm, &want, &format!("{args:?}"));
    let rj = swarm.run_json();
    assert_eq!(rj["report"]["fusion"]["mode"], "gbp", "{args:?}");
    assert_eq!(rj["launch"]["records_missing"], 0, "{args:?}");
    assert_eq!(rj["launch"]["problems"], serde_json::json!([]), "{args:?}");
    assert_eq!(rj["launch"]["world"]["summary"]["step_timeouts"], 0);
    assert_eq!(rj["launch"]["world"]["summary"]["envelopes_undecodable"], 0);
    assert!(swarm.await_no_survivors(Duration::from_secs(5)).is_empty());
    assert_eq!(leftover_shm(&p), Vec::<String>::new());
    rj
}

/// The settle phase ended on its own before its bound and lost nothing.
fn settled_whole(rj: &serde_json::Value, what: &str) {
    let l = &rj["report"]["ledger"];
    assert!(l["measurements_taken"].as_u64() > Some(0), "{what}: {l}");
    assert_eq!(l["measurements_lost"], 0, "{what}: {l}");
    let steps = l["settle_steps"].as_u64().expect("settle steps");
    assert!(
        steps > 0 && steps < SETTLE_BOUND,
        "{what}: settled {steps} of {SETTLE_BOUND}"
    );
}

#[test]
fn gbp_launch_on_an_ideal_channel_is_the_in_process_run_and_settles_exactly() {
    let args = [&GBP[..], &["--steps", "300", "--no-stop-at-consensus"]].concat();
    let rj = same_both_ways(&args);
    settled_whole(&rj, "ideal");
    let after = &rj["report"]["fusion_after_settle"];
    let err = after["max_abs_error_vs_centralised"]
        .as_f64()
        .expect("every robot knows some node");
    assert!(err <= 1e-6, "after settle: max |mean - exact| = {err:e}");
    assert_eq!(after["kendall_vs_centralised_min"], 1.0, "{after}");
    // The messages were GBP's, not the replica's statistics.
    let agents = rj["launch"]["agents"].as_array().expect("agents");
    assert!(
        agents
            .iter()
            .all(|a| a["counters"]["gbp_items_sent"].as_u64() > Some(0)),
        "an agent sent no GBP item"
    );
}

#[test]
fn gbp_launch_with_loss_and_a_kill_restart_plan_is_the_in_process_run() {
    let args = [
        &GBP[..],
        &[
            "--seed",
            "5",
            "--loss",
            "0.5",
            "--fault",
            "kill:2@80",
            "--fault",
            "restart:2@150",
            "--steps",
            "300",
            "--no-stop-at-consensus",
        ],
    ]
    .concat();
    let rj = same_both_ways(&args);
    settled_whole(&rj, "loss + restart");
    assert!(
        rj["report"]["channel"]["dropped_loss"].as_u64() > Some(0),
        "the channel dropped nothing"
    );
    let faults = rj["report"]["faults"].as_array().expect("faults");
    assert_eq!(faults.len(), 2, "{faults:?}");
    assert!(
        rj["report"]["measurements_replayed"].as_u64() > Some(0),
        "the restarted agent replayed nothing from its journal"
    );
}

/// A permanent kill: the survivors take the dead owner's patch over (its backup held its own
/// factors), deterministically, so the launch writes the bytes of the in-process run, and the
/// settle phase ends exactly with nothing lost.
#[test]
fn gbp_launch_with_a_permanent_kill_is_the_in_process_run_and_loses_nothing() {
    let args = [
        &GBP[..],
        &[
            "--seed",
            "3",
            "--fault",
            "kill:3@100",
            "--steps",
            "500",
            "--no-stop-at-consensus",
        ],
    ]
    .concat();
    let rj = same_both_ways(&args);
    settled_whole(&rj, "permanent kill");
    let after = &rj["report"]["fusion_after_settle"];
    let err = after["max_abs_error_vs_centralised"]
        .as_f64()
        .expect("every robot knows some node");
    assert!(err <= 1e-6, "after settle: max |mean - exact| = {err:e}");
    assert_eq!(after["kendall_vs_centralised_min"], 1.0, "{after}");
}

/// A permanent kill while the swarm learns κ and the noise scales (`auto`, the default): the
/// survivors stop waiting for the dead robot's epoch records once they suspect it, and the
/// epochs — which records arrive when, who is suspected when — are the in-process run's, so
/// the launch writes its bytes; the settle phase ends before its bound with nothing lost.
#[test]
fn gbp_launch_learning_its_model_with_a_permanent_kill_is_the_in_process_run() {
    let args = [
        "--fusion",
        "gbp",
        "--smoothness-kappa",
        "auto",
        "--settle-max-steps",
        "400",
        "--seed",
        "3",
        "--fault",
        "kill:3@100",
        "--steps",
        "600",
        "--no-stop-at-consensus",
    ];
    let rj = same_both_ways(&args);
    settled_whole(&rj, "learned κ, permanent kill");
    let faults = rj["report"]["faults"].as_array().expect("faults");
    assert_eq!(faults.len(), 1, "{faults:?}");
    let survivors = rj["report"]["ledger"]["surviving_agents"]
        .as_array()
        .expect("survivors");
    assert_eq!(survivors.len(), 7, "{survivors:?}");
}
