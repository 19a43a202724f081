//! A recording as tools nobody here wrote see it: its MCAP metadata record and its log times
//! read with the official MCAP reader (PyPI's `mcap`, `mcap_support/metadata.py`, through the
//! summary's metadata index), and its messages decoded as the Foxglove app decodes them
//! (protobufjs from the recorded schemas, `mcap_support/decode.js`): the time origin (fixed,
//! or the wall clock with `--time-origin wall-clock`), the step duration, the units (in the
//! metadata and in every message of swarmrank's own schemas), the project's version and the
//! run's configuration, as `run` was given them.
//!
//! The readers come from scripts/install-test-deps.sh (the venv and the npm packages in
//! `$SWARMRANK_TEST_DEPS`, default `~/.cache/swarmrank/test-deps`); without them a test says
//! it was skipped, except under CI, where it fails.

mod multiprocess_support;
mod test_deps;

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{SystemTime, UNIX_EPOCH};

use multiprocess_support::launcher;
use serde_json::Value;
use swarmrank_coordinator::observe::scene::STEP_PERIOD_NS;
use swarmrank_record::metadata::{FIXED_LOG_TIME, METADATA_NAME, WALL_CLOCK_LOG_TIME};
use swarmrank_record::topics;
use test_deps::{node_modules_or_skip, python_or_skip};

const STEPS: u64 = 120;

/// The test's run (seed 5, 120 steps, 3 agents, agent 1 killed at 30), recorded to `mcap`,
/// with `extra` flags.
fn record(mcap: &Path, out: &Path, extra: &[&str]) {
    let status = Command::new(launcher())
        .args(["run", "--no-picture", "--seed", "5", "--steps", "120"])
        .args([
            "--agents",
            "3",
            "--fault",
            "kill:1@30",
            "--no-stop-at-consensus",
        ])
        .args(extra)
        .arg("--mcap")
        .arg(mcap)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .status()
        .expect("running swarmrank run");
    assert!(status.success());
}

fn support(file: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/mcap_support")
        .join(file)
}

/// The metadata records and the topics of `mcap`, as the official reader sees them.
fn read_metadata(py: &Path, mcap: &Path) -> Value {
    let out = Command::new(py)
        .arg(support("metadata.py"))
        .arg(mcap)
        .stderr(Stdio::inherit())
        .output()
        .expect("running the MCAP reader");
    assert!(out.status.success(), "the MCAP reader failed");
    serde_json::from_slice(&out.stdout).expect("the reader's JSON")
}

/// The one `swarmrank` metadata record.
fn metadata(read: &Value) -> &Value {
    assert_eq!(read["indexes"], 1, "{read}");
    let records = read["records"].as_array().expect("records");
    assert_eq!(records.len(), 1, "{read}");
    assert_eq!(records[0]["name"], METADATA_NAME);
    &records[0]["metadata"]
}

fn field<'a>(m: &'a Value, k: &str) -> &'a str {
    m[k].as_str().unwrap_or_else(|| panic!("no {k} in {m}"))
}

fn log_times(read: &Value, topic: &str) -> (u64, u64) {
    let t = &read["topics"][topic];
    let n = |k: &str| {
        t[k].as_u64()
            .unwrap_or_else(|| panic!("{topic}: no {k}: {t}"))
    };
    (n("first_log_time"), n("last_log_time"))
}

#[test]
fn a_recording_says_its_time_origin_step_units_version_and_configuration() {
    let Some(py) = python_or_skip("recording_metadata") else {
        return;
    };
    let dir = tempfile::tempdir().expect("temp dir");
    let (out, mcap) = (dir.path().join("run"), dir.path().join("run.mcap"));
    record(&mcap, &out, &[]);
    let read = read_metadata(&py, &mcap);
    let m = metadata(&read);
    assert_eq!(field(m, "time_origin"), "fixed");
    assert_eq!(field(m, "log_time"), FIXED_LOG_TIME);
    assert!(m.get("start_unix_ns").is_none(), "{m}");
    assert_eq!(field(m, "step_duration_ns"), STEP_PERIOD_NS.to_string());
    assert_eq!(field(m, "unit.log_time"), "ns");
    assert_eq!(field(m, "unit.position"), "m (map frame)");
    assert_eq!(field(m, "unit.value"), "severity");
    assert_eq!(field(m, "unit.variance"), "severity²");
    assert_eq!(field(m, "version"), env!("CARGO_PKG_VERSION"));
    assert_eq!(field(m, "seed"), "5");
    assert_eq!(field(m, "robots"), "3");
    // Step 0 at log time 0, one second per step.
    assert_eq!(log_times(&read, topics::SCENE), (0, 0));
    assert_eq!(
        log_times(&read, topics::ROBOT_STATES),
        (0, STEPS * STEP_PERIOD_NS)
    );

    // The configuration is the run's, as `run` was given it on the command line.
    let config: Value = serde_json::from_str(field(m, "config")).expect("config JSON");
    assert_eq!(config["seed"], 5, "{config}");
    assert_eq!(config["steps"], 120, "{config}");
    assert_eq!(config["agents"], 3, "{config}");
    let faults = config["faults"].as_array().expect("faults");
    assert_eq!(faults.len(), 1, "{config}");

    // The same run recorded again: the same metadata, byte for byte (no wall clock).
    let again = dir.path().join("again.mcap");
    record(&again, &dir.path().join("again"), &[]);
    assert_eq!(read_metadata(&py, &again), read);
    assert!(std::fs::read(&mcap).expect("mcap") == std::fs::read(&again).expect("mcap"));
}

fn unix_ns(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH).expect("clock").as_nanos() as u64
}

/// `--time-origin wall-clock`: step 0 is the run's start on the wall clock, and every log
/// time is that plus one second per step; the metadata says so.
#[test]
fn a_wall_clock_recording_starts_at_the_run_s_start() {
    let Some(py) = python_or_skip("recording_metadata") else {
        return;
    };
    let dir = tempfile::tempdir().expect("temp dir");
    let (out, mcap) = (dir.path().join("run"), dir.path().join("run.mcap"));
    let before = unix_ns(SystemTime::now());
    record(&mcap, &out, &["--time-origin", "wall-clock"]);
    let after = unix_ns(SystemTime::now());
    let read = read_metadata(&py, &mcap);
    let m = metadata(&read);
    assert_eq!(field(m, "time_origin"), "wall-clock");
    assert_eq!(field(m, "log_time"), WALL_CLOCK_LOG_TIME);
    let start: u64 = field(m, "start_unix_ns").parse().expect("a number");
    assert!(
        (before..=after).contains(&start),
        "{before} {start} {after}"
    );
    assert_eq!(log_times(&read, topics::SCENE), (start, start));
    assert_eq!(
        log_times(&read, topics::ROBOT_STATES),
        (start, start + STEPS * STEP_PERIOD_NS)
    );
    // The fault's log line at its step, on the same axis.
    assert_eq!(log_times(&read, topics::LOG).0, start + 30 * STEP_PERIOD_NS);
    // swarmrank reads it back on its steps.
    let rec = swarmrank_record::read_recording(&mcap).expect("reads back");
    assert_eq!(rec.scene.time_base.start_unix_ns, start);
    let kill = rec
        .frames
        .iter()
        .find(|f| !f.events.is_empty())
        .expect("event");
    assert_eq!(kill.step, 30);
}

/// A topic, its message's field names, and the unit fields with their values.
type Expected<'a> = (&'a str, &'a [&'a str], &'a [(&'a str, &'a str)]);

/// What the Foxglove app shows of each message of swarmrank's own schemas: every value says
/// its unit, in its field's name or in a unit field beside it; the collective estimate is the
/// swarm's, with no robot.
#[test]
fn every_value_of_our_own_messages_says_its_unit() {
    let Some(py) = python_or_skip("recording_metadata") else {
        return;
    };
    let Some(modules) = node_modules_or_skip("recording_metadata") else {
        return;
    };
    let dir = tempfile::tempdir().expect("temp dir");
    let (out, mcap) = (dir.path().join("run"), dir.path().join("run.mcap"));
    record(&mcap, &out, &[]);
    let read = read_metadata(&py, &mcap);
    let mut node = Command::new("node")
        .arg(support("decode.js"))
        .env("NODE_PATH", &modules)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("node");
    node.stdin
        .take()
        .expect("stdin")
        .write_all(read.to_string().as_bytes())
        .expect("to node");
    let done = node.wait_with_output().expect("node");
    assert!(done.status.success(), "decode.js failed");
    let decoded: Value = serde_json::from_slice(&done.stdout).expect("decode.js's JSON");
    let of = |topic: &str| -> (Vec<String>, &Value) {
        let t = &decoded[topic];
        let fields = t["fields"]
            .as_array()
            .unwrap_or_else(|| panic!("{topic}: {t}"));
        let names = fields.iter().map(|f| f.as_str().expect("name").to_string());
        (names.collect(), &t["value"])
    };
    let gbp = topics::collective("gbp");
    let metrics = topics::metrics("gbp");
    let robot = topics::robot_estimates(0, "gbp");
    let expect: [Expected; 5] = [
        (
            &gbp,
            &["step", "estimator", "mean", "var", "unit", "var_unit"],
            &[("unit", "severity"), ("var_unit", "severity²")],
        ),
        (
            &robot,
            &[
                "step",
                "robot",
                "estimator",
                "mean",
                "var",
                "unit",
                "var_unit",
            ],
            &[("unit", "severity"), ("var_unit", "severity²")],
        ),
        (
            topics::VISITS,
            &["step", "robot", "node", "value", "truth", "unit"],
            &[("unit", "severity")],
        ),
        (
            topics::ROBOT_STATES,
            &["step", "robot", "x_m", "y_m", "target", "alive"],
            &[],
        ),
        (
            &metrics,
            &[
                "step",
                "estimator",
                "max_std",
                "unknown_entries",
                "mse_sum",
                "spearman",
                "kendall",
                "topk_precision",
                "max_std_unit",
                "mse_sum_unit",
            ],
            &[("max_std_unit", "severity"), ("mse_sum_unit", "severity²")],
        ),
    ];
    for (topic, fields, units) in expect {
        let (names, value) = of(topic);
        assert_eq!(names, fields, "{topic}");
        for (k, unit) in units {
            assert_eq!(value[k], *unit, "{topic}: {value}");
        }
    }
    assert_eq!(
        read["topics"][&gbp]["schema"],
        "swarmestimates.SwarmEstimates"
    );
    assert_eq!(of(&gbp).1["mean"].as_array().map(Vec::len), Some(40));
}
