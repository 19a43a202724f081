//! Faults of the multi-process swarm: signals to the coordinator, SIGKILL of the coordinator
//! and of one agent. Every test checks that no process and no shared-memory file of its run
//! remains, iceoryx2's per-prefix management file included (the coordinator removes its
//! prefix once every process of the run is gone).

mod multiprocess_support;

use std::time::Duration;

use swarmrank_protocol::transport::supervise::is_management_file;

/// SIGSTOP (Linux).
const SIGSTOP: i32 = 19;

use multiprocess_support::{
    SIGHUP, SIGINT, SIGKILL, SIGQUIT, SIGTERM, Swarm, bin_dir, kill, launcher, leftover_shm, prefix,
};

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
fn an_interrupting_signal_stops_every_child_and_writes_what_was_collected() {
    // SIGHUP: a closed terminal; SIGQUIT: Ctrl-\.
    for sig in [SIGINT, SIGTERM, SIGHUP, SIGQUIT] {
        let p = prefix();
        let mut swarm = Swarm::launch(&p, &LONG);
        swarm.wait_for_children(9, Duration::from_secs(30));
        swarm.wait_for_progress(Duration::from_secs(60));
        kill(swarm.pid(), sig);
        let status = swarm.wait(LIMIT);
        assert_eq!(
            status.code(),
            Some(3),
            "signal {sig}: an interrupted launch exits 3, got {status:?}"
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

/// SIGINT while the coordinator is still spawning a big swarm: it stops spawning, stops what
/// it started, writes no result and leaves nothing in /dev/shm (1 024 agents take a minute
/// to start here; the signal comes after the first few).
#[test]
fn an_interrupt_while_starting_stops_what_was_started_and_writes_nothing() {
    let root = tempfile::tempdir().expect("temp dir");
    let out = root.path().join("out");
    let p = prefix();
    let mut swarm = Swarm::launch_into(&p, &out, &["--agents", "1024", "--steps", "10"]);
    let started = swarm.wait_for_children(8, Duration::from_secs(60)).len();
    kill(swarm.pid(), SIGINT);
    let status = swarm.wait(LIMIT);
    assert_eq!(status.code(), Some(3), "an interrupted start exits 3");
    assert!(
        started < 1025,
        "the signal came after every child was spawned"
    );
    assert_eq!(
        swarm.await_no_survivors(Duration::from_secs(10)),
        Vec::<u32>::new()
    );
    assert!(
        !out.exists(),
        "an interrupted start wrote {}",
        out.display()
    );
    assert!(!swarm.staging().exists(), "the staging folder is left");
    assert_eq!(leftover_shm(&p), Vec::<String>::new());
}

/// A launch that cannot open the files it needs (`ulimit -n 64`, 200 agents) fails before
/// any agent runs: it says to raise the limit, writes nothing and leaves nothing in
/// /dev/shm, not even the prefix's management file.
#[test]
fn a_launch_without_enough_file_descriptors_says_so_and_leaves_nothing() {
    let p = prefix();
    let mut swarm = Swarm::launch_with_fd_limit(&p, 64, &["--agents", "200", "--steps", "10"]);
    let status = swarm.wait(LIMIT);
    let err = swarm.stderr();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("ulimit -n"),
        "no hint to raise the limit: {err}"
    );
    assert_eq!(
        swarm.await_no_survivors(Duration::from_secs(10)),
        Vec::<u32>::new()
    );
    assert!(
        !swarm.out.path().exists(),
        "a failed start wrote its folder"
    );
    assert_eq!(leftover_shm(&p), Vec::<String>::new());
}

/// The coordinator has the files it needs but the world runs out while opening its links
/// (`ulimit -n 100`, 8 agents): the start failed, so the launch exits 1 with the world's
/// reason and how to raise the limit, `--out` is not written (no run with empty files and
/// agents blamed), and nothing is left running or in /dev/shm.
#[test]
fn a_world_out_of_file_descriptors_at_start_up_is_a_failed_start() {
    let p = prefix();
    let mut swarm = Swarm::launch_with_fd_limit(&p, 100, &["--steps", "50"]);
    let status = swarm.wait(LIMIT);
    let err = swarm.stderr();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("swarmrank-world: error") && err.contains("out of file descriptors"),
        "the world does not say it ran out: {err}"
    );
    assert!(
        err.contains("failed while starting") && err.contains("ulimit -n"),
        "no hint to raise the limit: {err}"
    );
    assert_eq!(
        swarm.await_no_survivors(Duration::from_secs(10)),
        Vec::<u32>::new()
    );
    assert!(
        !swarm.out.path().exists(),
        "a failed start wrote its folder"
    );
    assert!(!swarm.staging().exists(), "the staging folder is left");
    assert_eq!(leftover_shm(&p), Vec::<String>::new());
}

/// With a little more room (`ulimit -n 150`, 8 agents) the world opens its links and runs
/// out while connecting to the agents' ports, during the hellos or at the first step
/// (iceoryx2 would only warn and run on without those agents): either way the world says it
/// ran out and the launch fails: exit 1 with `--out` untouched when it was still starting,
/// exit 5 (the world failed) when the swarm had started; nothing is left running or in
/// /dev/shm.
#[test]
fn a_world_out_of_file_descriptors_while_connecting_says_so() {
    let p = prefix();
    let mut swarm = Swarm::launch_with_fd_limit(&p, 150, &["--steps", "50"]);
    let status = swarm.wait(LIMIT);
    let err = swarm.stderr();
    assert!(
        matches!(status.code(), Some(1) | Some(5)),
        "neither a failed start nor a failed world: {status:?} {err}"
    );
    assert!(
        err.contains("swarmrank-world: error") && err.contains("out of file descriptors"),
        "the world does not say it ran out: {err}"
    );
    if status.code() == Some(5) {
        assert!(err.contains("the world process failed (exit 1)"), "{err}");
    } else {
        assert!(
            !swarm.out.path().exists(),
            "a failed start wrote its folder"
        );
    }
    assert_eq!(
        swarm.await_no_survivors(Duration::from_secs(10)),
        Vec::<u32>::new()
    );
    assert_eq!(leftover_shm(&p), Vec::<String>::new());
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
    // The coordinator's node died with it: its resources are stale now (the prefix's
    // management file is no node's resource).
    let stale: Vec<String> = leftover_shm(&p)
        .into_iter()
        .filter(|f| !is_management_file(f))
        .collect();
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

/// `--out` appears whole: a launch SIGKILLed while writing into a folder that holds a
/// finished run leaves that run as it was (no file of the killed run beside it), a second
/// launch on a folder in use is refused, and the next launch replaces the folder whole.
#[test]
fn a_killed_launch_leaves_the_previous_result_whole_and_a_busy_out_is_refused() {
    let root = tempfile::tempdir().expect("temp dir");
    let out = root.path().join("result");
    let short = ["--steps", "60", "--no-stop-at-consensus", "--seed", "1"];
    let mut first = Swarm::launch_into(&prefix(), &out, &short);
    assert!(first.wait(LIMIT).success());
    let files = [
        "run.json",
        "runs.csv",
        "series.csv",
        "calibration.csv",
        "trace.csv",
        "visits.csv",
    ];
    let before: Vec<Vec<u8>> = files.iter().map(|f| first.file(f)).collect();

    let p = prefix();
    let seven = [&LONG[..], &["--seed", "7"]].concat();
    let mut killed = Swarm::launch_into(&p, &out, &seven);
    killed.wait_for_children(9, Duration::from_secs(30));
    killed.wait_for_progress(Duration::from_secs(60));
    let busy = std::process::Command::new(launcher())
        .arg("launch")
        .arg("--out")
        .arg(&out)
        .args(["--iox-prefix", &prefix(), "--bin-dir"])
        .arg(bin_dir())
        .args(short)
        .output()
        .expect("running a second launch");
    let err = String::from_utf8_lossy(&busy.stderr);
    assert!(
        !busy.status.success(),
        "a second launch on a busy --out ran"
    );
    assert!(
        err.contains("in use by another swarmrank run")
            && err.contains(&format!("pid {}", killed.pid())),
        "{err}"
    );
    let stderr_hint = format!("{}", out.display());
    kill(killed.pid(), SIGKILL);
    let _ = killed.wait(LIMIT);
    assert!(
        killed
            .await_no_survivors(Duration::from_secs(10))
            .is_empty()
    );
    for (f, want) in files.iter().zip(&before) {
        assert!(
            &first.file(f) == want,
            "{f} in {stderr_hint} changed under a launch that was killed"
        );
    }

    let mut next = Swarm::launch_into(&p, &out, &["--steps", "40", "--no-stop-at-consensus"]);
    assert!(next.wait(LIMIT).success());
    assert_eq!(next.run_json()["report"]["steps_run"], 40);
    let hidden: Vec<String> = std::fs::read_dir(root.path())
        .expect("read root")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("partial") || n.contains("previous"))
        .collect();
    assert!(hidden.is_empty(), "staging folders left: {hidden:?}");
    assert!(next.await_no_survivors(Duration::from_secs(5)).is_empty());
    assert_eq!(leftover_shm(&p), Vec::<String>::new());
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
    assert_eq!(
        status.code(),
        Some(4),
        "a death outside the plan is degraded"
    );
    let rj = swarm.run_json();
    assert_eq!(rj["launch"]["stop"], "step-limit");
    let problems = rj["launch"]["problems"].to_string();
    assert!(
        problems.contains("agent 3 died outside the plan after step"),
        "{problems}"
    );
    assert!(swarm.stdout().contains("problem: agent 3 died"));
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

/// Deaths outside the plan make a run degraded (exit 4) and are listed; a planned restart of
/// an agent that died outside the plan brings it back: alive at the end, its table checked.
#[test]
fn outside_kills_and_stops_are_reported_and_reconciled_with_the_plan() {
    let paced = ["--lockstep", "--pace", "300", "--no-stop-at-consensus"];
    // An outside SIGKILL of agent 3, then the plan's kill (of a dead agent) and restart.
    let p = prefix();
    let plan = [
        "--steps",
        "900",
        "--fault",
        "kill:3@500",
        "--fault",
        "restart:3@700",
    ];
    let mut swarm = Swarm::launch(&p, &[&paced[..], &plan].concat());
    swarm.wait_for_children(9, Duration::from_secs(30));
    swarm.wait_for_progress(Duration::from_secs(60));
    kill(swarm.agent_pid(3).expect("agent 3 runs"), SIGKILL);
    let status = swarm.wait(LIMIT);
    assert_eq!(status.code(), Some(4), "{status:?}");
    let rj = swarm.run_json();
    let a3 = &rj["launch"]["agents"][3];
    assert_eq!(a3["alive_at_end"], true, "{a3}");
    assert!(a3["died_after_step"].as_u64() < Some(500), "{a3}");
    let ledger = &rj["report"]["ledger"];
    assert!(
        ledger["surviving_agents"]
            .as_array()
            .is_some_and(|s| s.contains(&serde_json::json!(3))),
        "{ledger}"
    );
    let problems = rj["launch"]["problems"].to_string();
    assert!(
        problems.contains("restarted by the plan later"),
        "{problems}"
    );
    assert!(swarm.await_no_survivors(Duration::from_secs(5)).is_empty());
    assert_eq!(leftover_shm(&p), Vec::<String>::new());

    // Every agent SIGKILLed from outside: the run stops early, and says why. The step limit is
    // far (100 s at the pace) so that a loaded machine, slow to see progress and to kill, still
    // kills long before it; the kills end the run.
    let p = prefix();
    let mut swarm = Swarm::launch(&p, &[&paced[..], &["--steps", "30000"]].concat());
    swarm.wait_for_children(9, Duration::from_secs(30));
    swarm.wait_for_progress(Duration::from_secs(60));
    // Read the command lines once the run steps: a child caught between fork and exec still
    // shows the coordinator's, and would be spared.
    let kids = swarm.children();
    assert_eq!(
        kids.iter()
            .filter(|k| k.1.contains("swarmrank-agent"))
            .count(),
        8,
        "{kids:?}"
    );
    for (pid, cmd) in &kids {
        if cmd.contains("swarmrank-agent") {
            kill(*pid, SIGKILL);
        }
    }
    let status = swarm.wait(LIMIT);
    assert_eq!(status.code(), Some(4), "{status:?}");
    let rj = swarm.run_json();
    assert_eq!(rj["launch"]["stop"], "all-agents-dead");
    assert!(rj["report"]["steps_run"].as_u64() < Some(30000));
    assert_eq!(
        rj["launch"]["dead_agents"],
        serde_json::json!([0, 1, 2, 3, 4, 5, 6, 7])
    );
    assert!(swarm.await_no_survivors(Duration::from_secs(5)).is_empty());
    assert_eq!(leftover_shm(&p), Vec::<String>::new());

    // One agent SIGSTOPped and never continued: no final account, no ledger, degraded.
    let p = prefix();
    let stopped = [&paced[..], &["--steps", "600", "--step-timeout-ms", "50"]].concat();
    let mut swarm = Swarm::launch(&p, &stopped);
    swarm.wait_for_children(9, Duration::from_secs(30));
    swarm.wait_for_progress(Duration::from_secs(60));
    kill(swarm.agent_pid(2).expect("agent 2 runs"), SIGSTOP);
    let status = swarm.wait(LIMIT);
    assert_eq!(status.code(), Some(4), "{status:?}");
    let rj = swarm.run_json();
    let problems = rj["launch"]["problems"].to_string();
    assert!(
        problems.contains("agent 2 gave no final account")
            && problems.contains("the ledger was not checked: no table from agents 2"),
        "{problems}"
    );
    // No ledger, but the counters still reconcile with visits.csv: the visit handed to the
    // stopped agent is unreported, not lost from the sum.
    let visits = String::from_utf8(swarm.file("visits.csv")).expect("utf-8");
    let handed = visits.lines().count() as u64 - 1;
    let taken = rj["report"]["measurements_taken"].as_u64().expect("taken");
    let unreported = rj["report"]["measurements_unreported"]
        .as_u64()
        .unwrap_or(0);
    assert_eq!(taken + unreported, handed, "{}", rj["report"]);
    assert!(swarm.await_no_survivors(Duration::from_secs(5)).is_empty());
    assert_eq!(leftover_shm(&p), Vec::<String>::new());
}
