//! Faults and the channel model in the multi-process swarm (`swarmrank launch`, lockstep):
//! the channel model reproduces `swarmrank run` byte for byte; planned kills, restarts and
//! pauses, an agent stopped from outside, partitions, heavy loss and a world that dies end
//! with the invariants the fault plan promises (the run completes, the survivors' tables are
//! complete and identical, nothing is left behind).
//!
//! Every test checks that no process and no shared-memory file of its run remains
//! (iceoryx2's per-prefix management file aside, removed on teardown). Small step counts and
//! `--step-timeout-ms 200` where an agent stopped from outside misses steps keep the file to
//! a few minutes on a loaded 2-core machine.

mod multiprocess_support;

use std::time::Duration;

use multiprocess_support::{
    SIGKILL, Swarm, assert_same_files, kill, leftover_shm, prefix, reference,
};
use serde_json::Value;

const LIMIT: Duration = Duration::from_secs(150);
const SIGSTOP: i32 = 19;
const SIGCONT: i32 = 18;
/// Scenario runs in which an agent misses steps: every step waits at most 200 ms for an answer.
const FAST: [&str; 4] = [
    "--lockstep",
    "--step-timeout-ms",
    "200",
    "--no-stop-at-consensus",
];
/// Runs in which every live agent keeps answering (loss and partitions act on the agents'
/// messages to each other, not on their replies to the world; a planned kill or pause is
/// told to the world, which then waits for nobody): the step timeout never has to fire, so it
/// is long enough that a loaded machine's slow reply is not taken for a missing one (with
/// 200 ms, 11 swarms at once on 2 busy cores closed a step or two without a reply).
const STEADY: [&str; 4] = [
    "--lockstep",
    "--step-timeout-ms",
    "2000",
    "--no-stop-at-consensus",
];

/// A config file in `dir` (kept alive by the caller).
fn config(dir: &tempfile::TempDir, toml: &str) -> String {
    let p = dir.path().join("run.toml");
    std::fs::write(&p, toml).expect("writing the config");
    p.display().to_string()
}

/// Runs a launch to its end and checks the common invariants: it succeeded, ran every step,
/// and left no process and no shared memory behind. Returns run.json.
fn finish(mut swarm: Swarm, steps: u64) -> (Swarm, Value) {
    let status = swarm.wait(LIMIT);
    let out = swarm.stdout();
    assert!(status.success(), "launch failed: {status:?}\n{out}");
    let rj = swarm.run_json();
    assert_eq!(rj["launch"]["problems"], serde_json::json!([]), "{out}");
    let rj = swarm.run_json();
    assert_eq!(rj["launch"]["stop"], "step-limit", "{out}");
    assert_eq!(rj["report"]["steps_run"], steps);
    assert_eq!(rj["launch"]["records_missing"], 0);
    assert!(swarm.await_no_survivors(Duration::from_secs(5)).is_empty());
    assert_eq!(leftover_shm(&swarm.prefix), Vec::<String>::new());
    (swarm, rj)
}

/// The run's ledger check; it must be there (the world's ledger and every survivor's table).
fn ledger(rj: &Value) -> &Value {
    let l = &rj["report"]["ledger"];
    assert!(
        l.is_object(),
        "run.json has no ledger check (agents must send their tables): {}",
        rj["launch"]["world"]["summary"]
    );
    l
}

/// Survivors hold every measurement the world handed out, in identical tables.
fn assert_complete_tables(rj: &Value, survivors: &[u64]) {
    let l = ledger(rj);
    assert!(l["measurements_taken"].as_u64() > Some(0));
    assert_eq!(l["measurements_lost"], 0, "ledger {l}");
    assert_eq!(l["tables_identical"], true, "ledger {l}");
    assert_eq!(l["surviving_agents"], serde_json::json!(survivors));
}

fn process_faults(rj: &Value, agent: usize) -> Vec<(String, u64, bool)> {
    rj["launch"]["agents"][agent]["faults"]
        .as_array()
        .expect("faults")
        .iter()
        .map(|f| {
            (
                f["request"].as_str().expect("request").to_string(),
                f["step"].as_u64().expect("step"),
                f["ok"].as_bool().expect("ok"),
            )
        })
        .collect()
}

fn all_but(n: u64, gone: &[u64]) -> Vec<u64> {
    (0..n).filter(|a| !gone.contains(a)).collect()
}

#[test]
fn channel_model_launch_reproduces_the_in_process_run_byte_for_byte() {
    let cfg_dir = tempfile::tempdir().expect("temp dir");
    let jittery = config(
        &cfg_dir,
        "[comms]\nlatency_steps = 1\njitter_steps = 2\nduplicate = 0.1\nrange_m = 40.0\n",
    );
    let conditions: Vec<Vec<&str>> = vec![
        vec!["--loss", "0.5", "--steps", "300", "--no-stop-at-consensus"],
        vec![
            "--config",
            &jittery,
            "--steps",
            "250",
            "--no-stop-at-consensus",
        ],
        // Stopping at consensus: the world stops at the step `run` stops at (ledger included).
        vec!["--loss", "0.2", "--steps", "600"],
    ];
    for args in conditions {
        let want = reference(&args);
        let p = prefix();
        let mut swarm = Swarm::launch(&p, &[&["--lockstep"], args.as_slice()].concat());
        let status = swarm.wait(LIMIT);
        assert!(status.success(), "launch {args:?} failed: {status:?}");
        assert_same_files(&swarm, &want, &format!("{args:?}"));
        let rj = swarm.run_json();
        assert!(
            rj["report"]["channel"]["dropped_loss"].as_u64() > Some(0)
                || rj["report"]["channel"]["dropped_range"].as_u64() > Some(0),
            "{args:?}: the channel dropped nothing"
        );
        assert_eq!(rj["launch"]["world"]["summary"]["step_timeouts"], 0);
        assert_eq!(rj["launch"]["world"]["summary"]["envelopes_undecodable"], 0);
        assert!(swarm.await_no_survivors(Duration::from_secs(5)).is_empty());
        assert_eq!(leftover_shm(&p), Vec::<String>::new());
    }
}

#[test]
fn a_planned_kill_of_one_agent_leaves_seven_complete_tables() {
    let p = prefix();
    let swarm = Swarm::launch(
        &p,
        &[&STEADY[..], &["--steps", "400", "--fault", "kill:3@100"]].concat(),
    );
    let (_swarm, rj) = finish(swarm, 400);
    assert_eq!(
        process_faults(&rj, 3),
        vec![("Kill".to_string(), 100, true)]
    );
    let a3 = &rj["launch"]["agents"][3];
    assert_eq!(a3["exit"], "signal 9");
    assert_eq!(a3["alive_at_end"], false);
    assert_eq!(
        rj["launch"]["dead_agents"],
        serde_json::json!([]),
        "a planned kill is no death"
    );
    for (i, a) in rj["launch"]["agents"]
        .as_array()
        .expect("agents")
        .iter()
        .enumerate()
    {
        if i != 3 {
            assert_eq!(a["exit"], "exit 0", "agent {i}");
        }
    }
    let applied = rj["report"]["faults"].as_array().expect("faults");
    assert_eq!(applied.len(), 1);
    assert_eq!(applied[0]["step"], 100);
    assert_complete_tables(&rj, &all_but(8, &[3]));
}

#[test]
fn three_of_eight_killed_at_once() {
    let p = prefix();
    let swarm = Swarm::launch(
        &p,
        &[
            &STEADY[..],
            &[
                "--steps",
                "400",
                "--fault",
                "kill:1@150",
                "--fault",
                "kill:4@150",
                "--fault",
                "kill:6@150",
            ],
        ]
        .concat(),
    );
    let (_swarm, rj) = finish(swarm, 400);
    for a in [1, 4, 6] {
        assert_eq!(
            process_faults(&rj, a),
            vec![("Kill".to_string(), 150, true)],
            "agent {a}"
        );
        assert_eq!(rj["launch"]["agents"][a]["exit"], "signal 9");
    }
    assert_complete_tables(&rj, &all_but(8, &[1, 4, 6]));
}

#[test]
fn a_killed_agent_restarts_from_its_journal_and_catches_up() {
    let p = prefix();
    let swarm = Swarm::launch(
        &p,
        &[
            &STEADY[..],
            &[
                "--steps",
                "600",
                "--fault",
                "kill:2@150",
                "--fault",
                "restart:2@250",
            ],
        ]
        .concat(),
    );
    let (swarm, rj) = finish(swarm, 600);
    assert_eq!(
        process_faults(&rj, 2),
        vec![
            ("Kill".to_string(), 150, true),
            ("Restart".to_string(), 250, true)
        ]
    );
    let a2 = &rj["launch"]["agents"][2];
    assert_eq!(a2["exit"], "exit 0", "the new process ran to the end");
    assert_eq!(a2["earlier_pids"].as_array().map(Vec::len), Some(1));
    assert_eq!(a2["alive_at_end"], true);
    assert!(
        a2["counters"]["measurements_replayed"].as_u64() > Some(0),
        "the restarted agent replayed nothing: {}",
        a2["counters"]
    );
    assert!(
        swarm.out.path().join("state").is_dir(),
        "no journal directory"
    );
    assert_complete_tables(&rj, &all_but(8, &[]));
}

#[test]
fn a_planned_pause_then_resume() {
    let p = prefix();
    let swarm = Swarm::launch(
        &p,
        &[
            &STEADY[..],
            &["--steps", "500", "--fault", "pause:5@100..200"],
        ]
        .concat(),
    );
    let (_swarm, rj) = finish(swarm, 500);
    assert_eq!(
        process_faults(&rj, 5),
        vec![
            ("Pause".to_string(), 100, true),
            ("Resume".to_string(), 200, true)
        ]
    );
    assert_eq!(rj["launch"]["agents"][5]["exit"], "exit 0");
    assert_complete_tables(&rj, &all_but(8, &[]));
}

#[test]
fn an_agent_stopped_from_outside_longer_than_the_step_timeout_catches_up_and_is_a_problem() {
    let cfg_dir = tempfile::tempdir().expect("temp dir");
    let cfg = config(&cfg_dir, "[estimators]\nanti_entropy_every = 50\n");
    let p = prefix();
    let swarm = Swarm::launch(
        &p,
        &[
            &FAST[..],
            &["--config", &cfg, "--steps", "900", "--pace", "300"],
        ]
        .concat(),
    );
    swarm.wait_for_children(9, Duration::from_secs(30));
    swarm.wait_for_progress(Duration::from_secs(60));
    let victim = swarm.agent_pid(6).expect("agent 6 runs");
    kill(victim, SIGSTOP);
    std::thread::sleep(Duration::from_millis(1500));
    kill(victim, SIGCONT);
    // Stopped from outside: the steps it missed closed without it, so the run is no longer
    // the reproducible one, and the launch says so (exit 4, degraded) with that one problem.
    let mut swarm = swarm;
    let status = swarm.wait(LIMIT);
    let out = swarm.stdout();
    assert_eq!(status.code(), Some(4), "{out}");
    let rj = swarm.run_json();
    let summary = &rj["launch"]["world"]["summary"];
    let timeouts = summary["step_timeouts"].as_u64().unwrap_or(0);
    assert!(timeouts > 0, "the stop went unnoticed: {summary}");
    assert_eq!(
        rj["launch"]["problems"],
        serde_json::json!([format!(
            "{timeouts} lockstep steps closed at the step timeout (200 ms without a reply) with \
             a live agent's reply missing: the run is not the reproducible one (raise \
             --step-timeout-ms)"
        )]),
        "{out}"
    );
    assert_eq!(rj["launch"]["stop"], "step-limit", "{out}");
    assert_eq!(rj["report"]["steps_run"], 900);
    assert_eq!(rj["launch"]["records_missing"], 0);
    assert!(swarm.await_no_survivors(Duration::from_secs(5)).is_empty());
    assert_eq!(leftover_shm(&swarm.prefix), Vec::<String>::new());
    assert_eq!(rj["launch"]["agents"][6]["exit"], "exit 0");
    assert_eq!(rj["launch"]["dead_agents"], serde_json::json!([]));
    assert_complete_tables(&rj, &all_but(8, &[]));
}

#[test]
fn a_partition_into_halves_heals_and_the_tables_converge() {
    let p = prefix();
    let swarm = Swarm::launch(
        &p,
        &[
            &STEADY[..],
            &[
                "--steps",
                "1600",
                "--fault",
                "partition:0,1,2,3|4,5,6,7@100..1100",
            ],
        ]
        .concat(),
    );
    let (_swarm, rj) = finish(swarm, 1600);
    assert!(rj["report"]["channel"]["dropped_partition"].as_u64() > Some(0));
    assert_eq!(rj["report"]["faults"].as_array().map(Vec::len), Some(2));
    assert_complete_tables(&rj, &all_but(8, &[]));
}

#[test]
fn heavy_loss_then_a_clear_channel_converges() {
    for (loss, until) in [("0.5", 900), ("0.9", 1000)] {
        let p = prefix();
        let clear = format!("loss:0@{until}");
        let steps = until + 500;
        let swarm = Swarm::launch(
            &p,
            &[
                &STEADY[..],
                &[
                    "--loss",
                    loss,
                    "--steps",
                    &steps.to_string(),
                    "--fault",
                    &clear,
                ],
            ]
            .concat(),
        );
        let (_swarm, rj) = finish(swarm, steps);
        let ch = &rj["report"]["channel"];
        let lost = ch["dropped_loss"].as_f64().expect("dropped_loss");
        let delivered = ch["delivered"].as_f64().expect("delivered");
        assert!(lost > 0.0 && delivered > 0.0, "loss {loss}: {ch}");
        let entries = rj["launch"]["agents"][0]["counters"]["entries_resent"].as_u64();
        assert!(
            entries > Some(0),
            "loss {loss}: anti-entropy resent nothing"
        );
        assert_complete_tables(&rj, &all_but(8, &[]));
    }
}

#[test]
fn a_world_that_dies_ends_the_run_cleanly() {
    let p = prefix();
    let mut swarm = Swarm::launch(
        &p,
        &[&FAST[..], &["--steps", "1000000", "--pace", "300"]].concat(),
    );
    swarm.wait_for_children(9, Duration::from_secs(30));
    swarm.wait_for_progress(Duration::from_secs(60));
    // Command lines read once the run steps (a child between fork and exec shows the
    // coordinator's).
    let kids = swarm.children();
    let world = kids
        .iter()
        .find(|(_, cmd)| cmd.contains("swarmrank-world"))
        .map(|(pid, _)| *pid)
        .expect("the world runs");
    kill(world, SIGKILL);
    let status = swarm.wait(LIMIT);
    assert_eq!(
        status.code(),
        Some(5),
        "a dead world exits 5, got {status:?}"
    );
    assert!(
        swarm.await_no_survivors(Duration::from_secs(5)).is_empty(),
        "agents outlived their world"
    );
    let rj = swarm.run_json();
    assert_eq!(rj["launch"]["stop"], "world-died");
    assert_eq!(rj["launch"]["world"]["exit"], "signal 9");
    assert!(
        rj["report"]["steps_run"].as_u64() > Some(0),
        "nothing collected"
    );
    for (i, a) in rj["launch"]["agents"]
        .as_array()
        .expect("agents")
        .iter()
        .enumerate()
    {
        assert_ne!(a["exit"], "running", "agent {i}");
    }
    assert_eq!(leftover_shm(&p), Vec::<String>::new());
}

/// Realtime with the channel model and a fault plan (`realtime-relayed`): the world ticks at
/// its rate, relays the messages through the channel and carries out the plan at the step
/// its clock reaches; kill + restart, half the messages lost and a partition of the halves,
/// and after settling nothing is lost.
#[test]
fn realtime_runs_fault_plans_and_a_lossy_partitioned_channel_and_loses_nothing() {
    let p = prefix();
    let steps = 600;
    let swarm = Swarm::launch(
        &p,
        &[
            "--realtime",
            "200",
            "--no-stop-at-consensus",
            "--steps",
            "600",
            "--loss",
            "0.5",
            "--fault",
            "kill:2@100",
            "--fault",
            "restart:2@300",
            "--fault",
            "partition:0,1,2,3|4,5,6,7@150..400",
        ],
    );
    let (_swarm, rj) = finish(swarm, steps);
    assert_eq!(rj["launch"]["clock"], "realtime-relayed");
    let applied: Vec<u64> = rj["report"]["faults"]
        .as_array()
        .expect("faults")
        .iter()
        .map(|f| f["step"].as_u64().expect("step"))
        .collect();
    assert_eq!(
        applied,
        vec![100, 150, 300, 400],
        "{}",
        rj["report"]["faults"]
    );
    assert_eq!(
        process_faults(&rj, 2),
        vec![("Kill".into(), 100, true), ("Restart".into(), 300, true)]
    );
    assert!(rj["report"]["channel"]["dropped_loss"].as_u64() > Some(0));
    assert!(rj["report"]["channel"]["dropped_partition"].as_u64() > Some(0));
    assert_complete_tables(&rj, &[0, 1, 2, 3, 4, 5, 6, 7]);
    assert!(ledger(&rj)["settle_steps"].as_u64() > Some(0));
}

/// Every agent's table reaches the ledger at any team size: tables go in chunks that fit the
/// links' slots, and an agent exits only once the world has read its final account (its
/// publisher goes with its process). 256 agents on broughton: the ledger is there, nothing is
/// lost, every agent gave its account, and nothing is left in /dev/shm (checked by `finish`).
#[test]
fn every_table_of_256_agents_reaches_the_ledger() {
    let p = prefix();
    let swarm = Swarm::launch(
        &p,
        &[
            "--lockstep",
            "--map",
            "broughton",
            "--agents",
            "256",
            "--steps",
            "100",
            "--no-stop-at-consensus",
        ],
    );
    let (_swarm, rj) = finish(swarm, 100);
    let l = ledger(&rj);
    assert_eq!(l["measurements_lost"], 0, "{l}");
    assert_eq!(l["tables_identical"], true, "{l}");
    assert_eq!(l["surviving_agents"].as_array().map(Vec::len), Some(256));
    let agents = rj["launch"]["agents"].as_array().expect("agents");
    assert!(
        agents.iter().all(|a| a["stats"].is_object()),
        "an account is missing"
    );
}
