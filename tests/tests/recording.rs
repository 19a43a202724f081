//! MCAP recordings: they hold what the CSVs hold, change no result, are the same bytes for the
//! same seed, hold the same frames in `run` and `launch --lockstep`, and `swarmrank view`
//! plays them.

mod multiprocess_support;

use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use multiprocess_support::{Swarm, launcher, prefix};
use swarmrank_coordinator::commands::run::run_watched;
use swarmrank_coordinator::config::RunConfig;
use swarmrank_coordinator::observe::WatchOptions;
use swarmrank_record::{Recording, read_recording, topics};
use swarmrank_sim_world::faults::parse_fault_flag;
use swarmrank_tests::dir_files;

const STEPS: u64 = 300;

fn config() -> RunConfig {
    let mut c = RunConfig {
        seed: 4,
        steps: STEPS,
        ..RunConfig::default()
    };
    c.consensus.stop_at_consensus = false;
    for f in ["kill:2@40", "restart:2@120", "loss:0.3@10"] {
        c.faults.push(parse_fault_flag(f).expect("fault flag"));
    }
    c
}

fn record(out: &Path, mcap: &Path) -> Recording {
    let watch = WatchOptions {
        mcap: Some(mcap.to_path_buf()),
        ..WatchOptions::default()
    };
    run_watched(&config(), out, false, &watch).expect("run");
    read_recording(mcap).expect("the recording reads back")
}

fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(path).expect("csv");
    r.records()
        .map(|row| row.expect("row").iter().map(str::to_string).collect())
        .collect()
}

#[test]
fn a_recording_holds_what_the_csvs_and_run_json_hold() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("run");
    let rec = record(&out, &dir.path().join("run.mcap"));
    let schema = |t: &str| rec.channels[t].0.clone();
    assert_eq!(schema(topics::MAP), "foxglove.Grid");
    assert_eq!(schema(topics::GRAPH), "foxglove.SceneUpdate");
    assert_eq!(schema(topics::ROBOTS), "foxglove.SceneUpdate");
    assert_eq!(schema(&topics::robot_pose(7)), "foxglove.PoseInFrame");
    assert_eq!(schema(topics::LOG), "foxglove.Log");
    assert_eq!(rec.channels[topics::SCENE].1, "json");
    assert_eq!(rec.channels[&topics::collective("gbp")].1, "protobuf");

    // Visits: one message per visits.csv row, the same numbers bit for bit.
    let visits = csv_rows(&out.join("visits.csv"));
    assert_eq!(rec.counts[topics::VISITS], visits.len() as u64);
    let recorded: Vec<[String; 4]> = rec
        .frames
        .iter()
        .flat_map(|f| f.visits.iter().map(move |v| (f.step, v)))
        .map(|(s, v)| {
            [
                s.to_string(),
                v.robot.to_string(),
                v.node.to_string(),
                v.value.to_string(),
            ]
        })
        .collect();
    let written: Vec<[String; 4]> = visits
        .iter()
        .map(|r| [r[0].clone(), r[1].clone(), r[2].clone(), r[3].clone()])
        .collect();
    assert_eq!(recorded, written);

    // Poses: one per trace.csv row and robot; metrics: one per series.csv row, equal values.
    let trace = csv_rows(&out.join("trace.csv"));
    for robot in 0..8 {
        let rows = trace.iter().filter(|r| r[1] == robot.to_string()).count() as u64;
        assert_eq!(
            rec.counts[&topics::robot_pose(robot)],
            rows,
            "robot {robot}"
        );
    }
    let series = csv_rows(&out.join("series.csv"));
    let gbp_rows: Vec<&Vec<String>> = series.iter().filter(|r| r[1] == "gbp").collect();
    assert_eq!(rec.counts[&topics::metrics("gbp")], gbp_rows.len() as u64);
    let mse: Vec<String> = rec
        .frames
        .iter()
        .flat_map(|f| f.metrics.iter().filter(|m| m.estimator == "gbp"))
        .map(|m| m.mse_sum.to_string())
        .collect();
    assert_eq!(
        mse,
        gbp_rows.iter().map(|r| r[4].clone()).collect::<Vec<_>>()
    );

    // Faults as log lines at their steps; every step recorded, the last on run.json's ranking.
    let events: Vec<(u64, String)> = rec
        .frames
        .iter()
        .flat_map(|f| f.events.iter().map(move |e| (f.step, e.text.clone())))
        .collect();
    assert_eq!(
        events,
        vec![
            (10, "loss set to 0.3".to_string()),
            (40, "kill agent 2".to_string()),
            (120, "restart agent 2".to_string())
        ]
    );
    assert_eq!(rec.frames.len() as u64, STEPS + 1);
    let run: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("run.json")).expect("run.json"))
            .expect("json");
    assert_eq!(rec.report.as_ref(), Some(&run));
    let last = rec.frames.last().expect("frames");
    let gbp = last
        .estimates
        .iter()
        .find(|e| e.estimator == "gbp")
        .expect("gbp");
    let final_gbp = &run["report"]["final_ranking"][2];
    assert_eq!(final_gbp["estimator"], "gbp");
    assert_eq!(serde_json::json!(gbp.ranking), final_gbp["nodes"]);
    // A killed robot is recorded dead between its kill and its restart.
    let at = |s: u64| rec.frames.iter().find(|f| f.step == s).expect("frame");
    assert!(!at(80).robots[2].alive && at(80).robots[1].alive && at(200).robots[2].alive);
    // Robots' own estimates every 10 steps, for the live robots only.
    assert!(at(80).estimates[0].robots.iter().all(|r| r.robot != 2));
    assert_eq!(at(200).estimates[0].robots.len(), 8);
    assert!(at(201).estimates[0].robots.is_empty());
}

#[test]
fn recording_changes_no_result_and_the_same_seed_gives_the_same_bytes() {
    let dir = tempfile::tempdir().expect("tmp");
    let plain = dir.path().join("plain");
    run_watched(&config(), &plain, false, &WatchOptions::default()).expect("run");
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    record(&a, &dir.path().join("a.mcap"));
    record(&b, &dir.path().join("b.mcap"));
    assert_eq!(
        dir_files(&plain),
        dir_files(&a),
        "a recorded run wrote other files"
    );
    let bytes = |n: &str| std::fs::read(dir.path().join(n)).expect("mcap");
    assert!(
        bytes("a.mcap") == bytes("b.mcap"),
        "two recordings of one seed differ"
    );
    assert!(!dir.path().join("a.mcap.partial").exists());
}

#[test]
fn run_and_lockstep_launch_record_the_same_frames() {
    let dir = tempfile::tempdir().expect("tmp");
    let mine = record(&dir.path().join("run"), &dir.path().join("run.mcap"));
    let mcap = dir.path().join("launch.mcap");
    let mcap_s = mcap.display().to_string();
    let mut swarm = Swarm::launch(
        &prefix(),
        &[
            "--seed",
            "4",
            "--steps",
            "300",
            "--no-stop-at-consensus",
            "--lockstep",
            "--fault",
            "kill:2@40",
            "--fault",
            "restart:2@120",
            "--fault",
            "loss:0.3@10",
            "--mcap",
            &mcap_s,
        ],
    );
    assert!(swarm.wait(Duration::from_secs(120)).success());
    let theirs = read_recording(&mcap).expect("launch recording");
    assert_eq!(theirs.scene, mine.scene);
    assert_eq!(theirs.frames.len(), mine.frames.len());
    for (t, m) in theirs.frames.iter().zip(&mine.frames) {
        assert_eq!(t, m, "frames differ at step {}", m.step);
    }
}

/// `swarmrank view FILE` serves the recording: scene, frames and the report reach a page.
#[test]
fn view_plays_a_recording_to_its_report() {
    let dir = tempfile::tempdir().expect("tmp");
    let mcap = dir.path().join("run.mcap");
    record(&dir.path().join("run"), &mcap);
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("port")
        .port();
    let mut child = std::process::Command::new(launcher())
        .args([
            "view",
            "--speed",
            "max",
            "--hold",
            "20",
            "--port",
            &port.to_string(),
        ])
        .arg(&mcap)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("swarmrank view");
    let start = Instant::now();
    let stream = loop {
        if let Ok(s) = std::net::TcpStream::connect(("127.0.0.1", port)) {
            break s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "view never came up"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    stream
        .set_read_timeout(Some(Duration::from_secs(20)))
        .expect("timeout");
    write!(&stream, "GET /events HTTP/1.1\r\nHost: x\r\n\r\n").expect("request");
    let mut kinds = Vec::new();
    let mut last_frame = String::new();
    for line in BufReader::new(&stream).lines() {
        let line = line.expect("event stream");
        if let Some(k) = line.strip_prefix("event: ") {
            kinds.push(k.to_string());
        }
        if kinds.last().is_some_and(|k| k == "frame") && line.starts_with("data: ") {
            last_frame = line;
        }
        if kinds.last().is_some_and(|k| k == "report") {
            break;
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    assert_eq!(kinds.first().map(String::as_str), Some("scene"));
    assert!(kinds.iter().any(|k| k == "history"));
    assert!(
        last_frame.contains(&format!("\"step\":{STEPS}")),
        "{}",
        &last_frame[..80.min(last_frame.len())]
    );
}

/// `--mcap FILE` never overwrites a file swarmrank did not write: `run` and `launch` refuse
/// it (or a foreign `FILE.partial`) before any work, naming it, and leave it as it was; a
/// recording swarmrank wrote is replaced, as `--out` replaces a run's folder.
#[test]
fn mcap_refuses_a_file_it_did_not_write_and_replaces_its_own() {
    let dir = tempfile::tempdir().expect("tmp");
    let cli = |verb: &str, mcap: &Path, out: &str| {
        std::process::Command::new(launcher())
            .args([
                verb,
                "--no-picture",
                "--seed",
                "3",
                "--steps",
                "20",
                "--mcap",
            ])
            .arg(mcap)
            .arg("--out")
            .arg(dir.path().join(out))
            .stdout(std::process::Stdio::null())
            .output()
            .expect("swarmrank")
    };
    let notes = dir.path().join("notes.mcap");
    std::fs::write(&notes, b"my notes").expect("write");
    let fresh = dir.path().join("fresh.mcap");
    std::fs::write(dir.path().join("fresh.mcap.partial"), b"mine too").expect("write");
    for (verb, file, named) in [
        ("run", &notes, "notes.mcap"),
        ("launch", &notes, "notes.mcap"),
        ("run", &fresh, "fresh.mcap.partial"),
    ] {
        let done = cli(verb, file, verb);
        let err = String::from_utf8_lossy(&done.stderr);
        assert!(!done.status.success(), "{verb} {}", file.display());
        let says = err.contains(named) && err.contains("not a recording swarmrank wrote");
        assert!(says, "{verb}: {err}");
        assert!(!dir.path().join(verb).exists(), "{verb} did work first");
    }
    assert_eq!(std::fs::read(&notes).expect("notes"), b"my notes");
    let partial = std::fs::read(dir.path().join("fresh.mcap.partial")).expect("partial");
    assert_eq!(partial, b"mine too");

    let own = dir.path().join("own.mcap");
    assert!(cli("run", &own, "a").status.success());
    let first = read_recording(&own).expect("recording");
    assert!(cli("run", &own, "b").status.success(), "its own recording");
    assert_eq!(read_recording(&own).expect("replaced").frames, first.frames);
}
