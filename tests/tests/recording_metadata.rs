//! A recording's MCAP metadata record, read with the official MCAP reader (PyPI's `mcap`,
//! `mcap_support/metadata.py`, through the summary's metadata index): the time origin, the
//! step duration, the units, the project's version and the run's configuration, as `run`
//! was given them.
//!
//! The reader comes from scripts/install-test-deps.sh (the venv in `$SWARMRANK_TEST_DEPS`,
//! default `~/.cache/swarmrank/test-deps`); without it the test says it was skipped, except
//! under CI, where it fails.

mod multiprocess_support;
mod test_deps;

use std::path::Path;
use std::process::{Command, Stdio};

use multiprocess_support::launcher;
use serde_json::Value;
use swarmrank_coordinator::observe::scene::STEP_PERIOD_NS;
use swarmrank_record::metadata::{METADATA_NAME, TIME_ORIGIN};
use test_deps::python_or_skip;

/// The test's run (seed 5, 120 steps, 3 agents, agent 1 killed at 30), recorded to `mcap`.
fn record(mcap: &Path, out: &Path) {
    let status = Command::new(launcher())
        .args(["run", "--no-picture", "--seed", "5", "--steps", "120"])
        .args(["--agents", "3", "--fault", "kill:1@30", "--mcap"])
        .arg(mcap)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .status()
        .expect("running swarmrank run");
    assert!(status.success());
}

/// The metadata records of `mcap`, as the official reader sees them.
fn read_metadata(py: &Path, mcap: &Path) -> Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/mcap_support/metadata.py");
    let out = Command::new(py)
        .arg(script)
        .arg(mcap)
        .stderr(Stdio::inherit())
        .output()
        .expect("running the MCAP reader");
    assert!(out.status.success(), "the MCAP reader failed");
    serde_json::from_slice(&out.stdout).expect("the reader's JSON")
}

#[test]
fn a_recording_says_its_time_origin_step_units_version_and_configuration() {
    let Some(py) = python_or_skip("recording_metadata") else {
        return;
    };
    let dir = tempfile::tempdir().expect("temp dir");
    let (out, mcap) = (dir.path().join("run"), dir.path().join("run.mcap"));
    record(&mcap, &out);
    let read = read_metadata(&py, &mcap);
    assert_eq!(read["indexes"], 1, "{read}");
    let records = read["records"].as_array().expect("records");
    assert_eq!(records.len(), 1, "{read}");
    assert_eq!(records[0]["name"], METADATA_NAME);
    let m = &records[0]["metadata"];
    let field = |k: &str| m[k].as_str().unwrap_or_else(|| panic!("no {k} in {m}"));
    assert_eq!(field("time_origin"), TIME_ORIGIN);
    assert_eq!(field("step_duration_ns"), STEP_PERIOD_NS.to_string());
    assert_eq!(field("unit.log_time"), "ns");
    assert_eq!(field("unit.position"), "m (map frame)");
    assert_eq!(field("unit.value"), "severity");
    assert_eq!(field("unit.variance"), "severity²");
    assert_eq!(field("version"), env!("CARGO_PKG_VERSION"));
    assert_eq!(field("seed"), "5");
    assert_eq!(field("robots"), "3");

    // The configuration is the run's, as `run` was given it on the command line.
    let config: Value = serde_json::from_str(field("config")).expect("config JSON");
    assert_eq!(config["seed"], 5, "{config}");
    assert_eq!(config["steps"], 120, "{config}");
    assert_eq!(config["agents"], 3, "{config}");
    let faults = config["faults"].as_array().expect("faults");
    assert_eq!(faults.len(), 1, "{config}");

    // The same run recorded again: the same metadata, byte for byte (no wall clock).
    let again = dir.path().join("again.mcap");
    record(&again, &dir.path().join("again"));
    assert_eq!(read_metadata(&py, &again), read);
    assert!(std::fs::read(&mcap).expect("mcap") == std::fs::read(&again).expect("mcap"));
}
