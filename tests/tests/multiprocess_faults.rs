//! Faults of the multi-process swarm: signals to the coordinator, SIGKILL of the coordinator
//! and of one agent. Every test checks that no process and no shared-memory file of its run
//! remains (iceoryx2's per-prefix management file aside, removed on teardown).

mod multiprocess_support;

use std::time::Duration;

use multiprocess_support::{SIGINT, SIGKILL, SIGTERM, Swarm, kill, leftover_shm, prefix};

const LIMIT: Duration = Duration::from_secs(120);
/// A run that would take minutes: only a signal ends it.
const LONG: [&str; 6] = [
    "--steps",
    "1000000",
    "--no-stop-at-consensus",
    "--pace",
    "500",
    "--lockstep",
];

#[test]
fn sigint_or_sigterm_stops_every_child_and_writes_what_was_collected() {
    for sig in [SIGINT, SIGTERM] {
        let p = prefix();
        let mut swarm = Swarm::launch(&p, &LONG);
        swarm.wait_for_children(9, Duration::from_secs(30));
        swarm.wait_for_progress(Duration::from_secs(60));
        kill(swarm.pid(), sig);
        let status = swarm.wait(LIMIT);
        assert!(
            status.success(),
            "signal {sig}: launch exited with {status:?}"
        );
        assert_eq!(
            swarm.await_no_survivors(Duration::from_secs(5)),
            Vec::<u32>::new(),
            "signal {sig}"
        );
        let rj = swarm.run_json();
        assert_eq!(rj["launch"]["stop"], "interrupted", "signal {sig}");
        assert!(
            rj["report"]["steps_run"].as_u64() > Some(0),
            "signal {sig}: nothing collected"
        );
        let runs = String::from_utf8(swarm.file("runs.csv")).expect("utf-8");
        assert_eq!(
            runs.lines().count(),
            1 + 4,
            "signal {sig}: runs.csv has a header and 4 rows"
        );
        assert_eq!(
            rj["launch"]["dead_agents"],
            serde_json::json!([]),
            "signal {sig}"
        );
        assert_eq!(leftover_shm(&p), Vec::<String>::new(), "signal {sig}");
    }
}

#[test]
fn sigkill_of_the_coordinator_ends_the_children_and_the_next_launch_cleans_up() {
    let p = prefix();
    let mut first = Swarm::launch(&p, &LONG);
    let kids = first.wait_for_children(9, Duration::from_secs(30));
    first.wait_for_progress(Duration::from_secs(60));
    kill(first.pid(), SIGKILL);
    let _ = first.wait(LIMIT);
    let survivors = first.await_no_survivors(Duration::from_secs(10));
    assert_eq!(
        survivors,
        Vec::<u32>::new(),
        "children outlived their coordinator: {kids:?}"
    );
    // The coordinator's node died with it: its resources are stale now.
    let stale = leftover_shm(&p);
    let mut next = Swarm::launch(&p, &["--steps", "50", "--no-stop-at-consensus"]);
    assert!(next.wait(LIMIT).success());
    let rj = next.run_json();
    if !stale.is_empty() {
        assert!(
            rj["launch"]["cleanup"]["own_dead_nodes_cleaned"].as_u64() > Some(0),
            "stale resources {stale:?} were not cleaned"
        );
    }
    assert_eq!(rj["report"]["steps_run"], 50);
    assert!(next.await_no_survivors(Duration::from_secs(5)).is_empty());
    assert_eq!(leftover_shm(&p), Vec::<String>::new());
    drop(first);
}

#[test]
fn sigkill_of_one_agent_is_detected_and_the_others_finish_the_run() {
    let p = prefix();
    let steps = 1500;
    let mut swarm = Swarm::launch(
        &p,
        &[
            "--lockstep",
            "--pace",
            "500",
            "--steps",
            "1500",
            "--no-stop-at-consensus",
        ],
    );
    swarm.wait_for_children(9, Duration::from_secs(30));
    swarm.wait_for_progress(Duration::from_secs(60));
    let victim = swarm.agent_pid(3).expect("agent 3 runs");
    kill(victim, SIGKILL);
    let status = swarm.wait(LIMIT);
    assert!(status.success(), "launch exited with {status:?}");
    let rj = swarm.run_json();
    assert_eq!(rj["launch"]["stop"], "step-limit");
    assert_eq!(rj["report"]["steps_run"], steps);
    assert_eq!(rj["launch"]["dead_agents"], serde_json::json!([3]));
    let a3 = &rj["launch"]["agents"][3];
    assert_eq!(a3["exit"], "signal 9");
    assert!(a3["died_after_step"].as_u64().is_some());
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
    assert!(swarm.await_no_survivors(Duration::from_secs(5)).is_empty());
    assert_eq!(leftover_shm(&p), Vec::<String>::new());
}
