//! The life of a run from start to result folder, under faults: a planned restart when every
//! agent is down and a plan that kills every agent for good (every runtime alike), counters
//! after outside deaths, a world that stops answering, a world that dies (its faults still listed), a restart in a run paced by the
//! live view, user files below `--out` (never deleted) and the per-run folders of killed
//! launchers (removed by the next launch). Every test checks that no process and no
//! shared-memory file of its run remains.

mod multiprocess_support;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use multiprocess_support::{
    SIGINT, SIGKILL, Swarm, assert_same_files, bin_dir, kill, launcher, leftover_shm, prefix,
    reference,
};

const LIMIT: Duration = Duration::from_secs(120);
/// SIGSTOP (Linux).
const SIGSTOP: i32 = 19;

fn finish(swarm: &mut Swarm, p: &str) {
    assert_eq!(
        swarm.await_no_survivors(Duration::from_secs(5)),
        Vec::<u32>::new()
    );
    assert_eq!(leftover_shm(p), Vec::<String>::new());
}

fn world_pid(swarm: &Swarm) -> u32 {
    swarm
        .children()
        .into_iter()
        .find(|(_, cmd)| cmd.contains("swarmrank-world"))
        .map(|(pid, _)| pid)
        .expect("the world runs")
}

/// Every agent down with a restart ahead: the steps go on to the restart and the end, and a
/// lockstep launch writes what `run` writes, in both fusion modes; realtime reaches the end
/// too.
#[test]
fn a_planned_restart_comes_when_every_agent_is_down_in_every_runtime() {
    let gbp = [
        "--fusion",
        "gbp",
        "--smoothness-kappa",
        "1",
        "--robust",
        "none",
    ];
    let one: &[&str] = &[
        "--agents",
        "1",
        "--map",
        "lobby",
        "--steps",
        "200",
        "--fault",
        "kill:0@50",
        "--fault",
        "restart:0@60",
    ];
    let eight: &[&str] = &[
        "--agents",
        "8",
        "--steps",
        "200",
        "--fault",
        "random-kill:8@50..60+restart:50",
    ];
    let cases: [(&str, Vec<&str>); 3] = [
        ("one agent", one.to_vec()),
        ("eight, replica", eight.to_vec()),
        ("eight, gbp", [eight, &gbp[..]].concat()),
    ];
    for (what, args) in &cases {
        let reference = reference(args);
        let rj: serde_json::Value =
            serde_json::from_slice(&std::fs::read(reference.path().join("run.json")).unwrap())
                .unwrap();
        assert_eq!(rj["report"]["steps_run"], 200, "{what}: `run` stops early");
        let faults = rj["report"]["faults"].as_array().expect("faults").len();
        assert_eq!(faults, if *what == "one agent" { 2 } else { 16 }, "{what}");
        let p = prefix();
        let mut swarm = Swarm::launch(&p, &[&args[..], &["--lockstep"]].concat());
        let status = swarm.wait(LIMIT);
        assert!(status.success(), "{what}: lockstep launch {status:?}");
        assert_same_files(&swarm, &reference, what);
        finish(&mut swarm, &p);
    }
    let p = prefix();
    let mut swarm = Swarm::launch(&p, &[eight, &["--realtime", "50"]].concat());
    let status = swarm.wait(LIMIT);
    assert!(status.success(), "realtime launch {status:?}");
    let rj = swarm.run_json();
    assert_eq!(rj["report"]["steps_run"], 200);
    assert_eq!(rj["report"]["faults"].as_array().map(Vec::len), Some(16));
    finish(&mut swarm, &p);
}

/// Every agent killed for good by the plan: both runtimes stop there, cleanly (exit 0: it is
/// the plan), after the same settle phase, and a lockstep launch writes what `run` writes, in
/// both fusion modes (the launch once exited 4, "every agent died", and skipped the settle).
#[test]
fn a_plan_that_kills_every_agent_for_good_ends_alike_in_every_runtime() {
    let one: &[&str] = &[
        "--agents",
        "1",
        "--map",
        "lobby",
        "--steps",
        "200",
        "--fault",
        "kill:0@50",
    ];
    let eight_gbp: &[&str] = &[
        "--agents",
        "8",
        "--steps",
        "200",
        "--fault",
        "random-kill:8@50..60",
        "--fusion",
        "gbp",
        "--smoothness-kappa",
        "1",
        "--robust",
        "none",
    ];
    for (what, args) in [("one agent", one), ("eight, gbp", eight_gbp)] {
        let reference = reference(args);
        let p = prefix();
        let mut swarm = Swarm::launch(&p, &[args, &["--lockstep"]].concat());
        let status = swarm.wait(LIMIT);
        let rj = swarm.run_json();
        assert!(
            status.success(),
            "{what}: {status:?}: {}",
            rj["launch"]["problems"]
        );
        assert_eq!(rj["launch"]["stop"], "all-agents-dead", "{what}");
        assert!(rj["report"]["steps_run"].as_u64() < Some(61), "{what}");
        assert_same_files(&swarm, &reference, what);
        finish(&mut swarm, &p);
    }
}

/// The agents' counters after outside SIGKILLs of every agent: each agent's last snapshot
/// counts once, so the run's totals are the sum of the agents' own counters.
#[test]
fn counters_after_outside_deaths_are_each_agents_counted_once() {
    let p = prefix();
    let mut swarm = Swarm::launch(
        &p,
        &["--pace", "50", "--steps", "600", "--no-stop-at-consensus"],
    );
    swarm.wait_for_children(9, Duration::from_secs(30));
    swarm.wait_for_progress(Duration::from_secs(60));
    for a in 0..8 {
        kill(swarm.agent_pid(a).expect("agent runs"), SIGKILL);
    }
    let status = swarm.wait(LIMIT);
    assert_eq!(status.code(), Some(4), "every agent died outside the plan");
    let rj = swarm.run_json();
    let agents = rj["launch"]["agents"].as_array().expect("agents");
    let sum = |k: &str| -> u64 {
        agents
            .iter()
            .map(|a| a["counters"][k].as_u64().expect("counters"))
            .sum()
    };
    let taken = rj["report"]["measurements_taken"].as_u64();
    assert_eq!(taken, Some(sum("measurements_taken")));
    assert_eq!(
        rj["report"]["messages_sent"].as_u64(),
        Some(sum("messages_sent"))
    );
    let runs = String::from_utf8(swarm.file("runs.csv")).expect("utf-8");
    let row = runs.lines().nth(1).expect("a row");
    assert!(row.ends_with(&format!(",{}", taken.unwrap())), "{row}");
    // The world handed out every visit in visits.csv; the agents took all but those of their
    // last steps (visits to a process that was already dead).
    let visits = String::from_utf8(swarm.file("visits.csv")).expect("utf-8");
    let handed = visits.lines().count() as u64 - 1;
    assert!(taken.unwrap() <= handed, "{taken:?} > {handed}");
    assert_eq!(
        rj["report"]["ledger"]["measurements_taken"].as_u64(),
        Some(handed)
    );
    // The report reconciles the two: what the agents counted plus what went to agents that
    // died before reporting it is what the world handed out (the field is absent at zero).
    let unreported = rj["report"]["measurements_unreported"]
        .as_u64()
        .unwrap_or(0);
    assert_eq!(taken.unwrap() + unreported, handed);
    finish(&mut swarm, &p);
}

/// `kill -STOP` of the world: the watchdog names it within its bound and the launch exits 5
/// with what was collected; SIGINT while it is stopped does not report a clean stop either.
#[test]
fn a_stopped_world_is_detected_and_the_launch_exits_5_naming_it() {
    for interrupt in [false, true] {
        let p = prefix();
        let mut swarm = Swarm::launch(
            &p,
            &[
                "--pace",
                "100",
                "--steps",
                "100000",
                "--no-stop-at-consensus",
            ],
        );
        swarm.wait_for_children(9, Duration::from_secs(30));
        swarm.wait_for_progress(Duration::from_secs(60));
        kill(world_pid(&swarm), SIGSTOP);
        let stopped = Instant::now();
        if interrupt {
            kill(swarm.pid(), SIGINT);
        }
        let status = swarm.wait(LIMIT);
        // The bound is 2 s stopped; the rest is the end of the launch on a loaded machine.
        assert!(stopped.elapsed() < Duration::from_secs(60), "{interrupt}");
        assert_eq!(status.code(), Some(5), "interrupt {interrupt}: {status:?}");
        let rj = swarm.run_json();
        let failed = rj["launch"]["world"]["failed"].as_str().unwrap_or_default();
        assert!(
            failed.contains("stopped from outside"),
            "{interrupt}: {failed}"
        );
        assert_ne!(rj["launch"]["world"]["exit"], "exit 0", "{interrupt}");
        let problems = rj["launch"]["problems"].to_string();
        assert!(problems.contains("the world process"), "{problems}");
        assert!(rj["report"]["steps_run"].as_u64() > Some(0));
        finish(&mut swarm, &p);
    }
}

/// A world SIGKILLed after the plan's first faults: run.json still lists them.
#[test]
fn the_faults_carried_out_are_listed_after_the_world_dies() {
    let p = prefix();
    let mut swarm = Swarm::launch(
        &p,
        &[
            "--lockstep",
            "--pace",
            "200",
            "--steps",
            "100000",
            "--no-stop-at-consensus",
            "--fault",
            "kill:1@5",
            "--fault",
            "restart:1@10",
            "--fault",
            "loss:0.5@12",
        ],
    );
    swarm.wait_for_children(9, Duration::from_secs(30));
    swarm.wait_for_progress(Duration::from_secs(60));
    kill(world_pid(&swarm), SIGKILL);
    let status = swarm.wait(LIMIT);
    assert_eq!(status.code(), Some(5));
    let rj = swarm.run_json();
    assert_eq!(rj["launch"]["stop"], "world-died");
    let faults = rj["report"]["faults"].as_array().expect("faults");
    let steps: Vec<u64> = faults.iter().filter_map(|f| f["step"].as_u64()).collect();
    assert_eq!(steps, vec![5, 10, 12], "{faults:?}");
    finish(&mut swarm, &p);
}

/// A restart in a run paced by the live view: the world waits for the coordinator to reach
/// the request, so the restart takes effect and the run ends clean.
#[test]
fn a_restart_in_a_run_paced_by_the_view_takes_effect() {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
        .to_string();
    let p = prefix();
    let mut swarm = Swarm::launch(
        &p,
        &[
            "--view",
            "--view-port",
            &port,
            "--view-speed",
            "8",
            "--view-hold",
            "0",
            "--steps",
            "210",
            "--no-stop-at-consensus",
            "--fault",
            "kill:1@80",
            "--fault",
            "restart:1@200",
        ],
    );
    let status = swarm.wait(Duration::from_secs(240));
    let rj = swarm.run_json();
    assert!(status.success(), "{status:?}: {}", rj["launch"]["problems"]);
    let faults: Vec<u64> = rj["report"]["faults"]
        .as_array()
        .expect("faults")
        .iter()
        .filter_map(|f| f["step"].as_u64())
        .collect();
    assert_eq!(faults, vec![80, 200]);
    assert!(swarm.stdout().contains("restart:1@200"));
    finish(&mut swarm, &p);
}

fn run_into(out: &Path) -> std::process::Output {
    Command::new(launcher())
        .args(["run", "--steps", "30", "--no-picture", "--out"])
        .arg(out)
        .stdin(Stdio::null())
        .output()
        .expect("running swarmrank run")
}

/// Files a user put below a result folder — in its `state/` too — are refused before any
/// work, named, and kept; so is a folder.
#[test]
fn user_files_anywhere_below_out_are_refused_and_kept() {
    let root = tempfile::tempdir().expect("temp dir");
    let out = root.path().join("o1");
    let p = prefix();
    let mut swarm = Swarm::launch_into(
        &p,
        &out,
        &[
            "--steps",
            "40",
            "--fault",
            "kill:1@10",
            "--fault",
            "restart:1@20",
        ],
    );
    assert!(swarm.wait(LIMIT).success());
    finish(&mut swarm, &p);
    assert!(out.join("state/agent-1.journal").is_file());
    std::fs::write(out.join("state/thesis.tex"), "mine").unwrap();
    let r = run_into(&out);
    assert_eq!(r.status.code(), Some(1));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("state/thesis.tex"), "{err}");
    assert_eq!(
        std::fs::read_to_string(out.join("state/thesis.tex")).unwrap(),
        "mine"
    );
    std::fs::remove_file(out.join("state/thesis.tex")).unwrap();
    std::fs::create_dir_all(out.join("state/mydata")).unwrap();
    let r = run_into(&out);
    assert_eq!(r.status.code(), Some(1));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("state/mydata"), "{err}");
    assert!(out.join("state/mydata").is_dir() && out.join("run.json").is_file());
    std::fs::remove_dir(out.join("state/mydata")).unwrap();
    assert!(
        run_into(&out).status.success(),
        "only what runs write: replaced"
    );
    assert!(
        !out.join("state").exists(),
        "the launch's journals went with its result"
    );
}

/// A launcher killed by SIGKILL leaves its per-run folder in the temporary directory; the
/// next launch removes it (only folders of dead launchers, only of our name).
#[test]
fn the_per_run_folder_of_a_killed_launcher_is_removed_by_the_next_launch() {
    // A launcher's default prefix is `swarmrank_<pid>_0_`: a pid above the kernel's limit
    // stands for a launcher that died.
    let stale = std::env::temp_dir().join("swarmrank_4999997_0_run");
    std::fs::create_dir_all(&stale).unwrap();
    std::fs::write(stale.join("launch.spec"), "spec").unwrap();
    let out = tempfile::tempdir().expect("temp dir");
    let status = Command::new(launcher())
        .args([
            "launch",
            "--steps",
            "5",
            "--agents",
            "2",
            "--no-picture",
            "--out",
        ])
        .arg(out.path().join("r"))
        .arg("--bin-dir")
        .arg(bin_dir())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .status()
        .expect("launch");
    assert!(status.success());
    assert!(!stale.exists(), "the dead launcher's folder is gone");
}
