//! The sweep's output does not depend on the number of threads, and a resumed sweep skips
//! finished runs and ends with the same files.

use swarmrank_coordinator::sweep::{Experiment, SweepOptions, run_sweep};

const EXP: &str = r#"
name = "t"
runs = 2
[base]
map = "lobby"
agents = 4
steps = 300
[axes]
patrol = ["cgg", "sebs"]
misorder = [0.1, 0.3]
"#;

#[test]
fn jobs_one_and_two_write_identical_runs_csv() {
    let exp = Experiment::from_toml_str(EXP).unwrap();
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let ra = run_sweep(
        &exp,
        &SweepOptions {
            out: a.path().into(),
            jobs: Some(1),
        },
    )
    .unwrap();
    let rb = run_sweep(
        &exp,
        &SweepOptions {
            out: b.path().into(),
            jobs: Some(2),
        },
    )
    .unwrap();
    assert_eq!((ra.ran, rb.ran), (8, 8));
    assert_eq!(ra.rows.len(), 8 * 4, "one row per run and estimator");
    let read = |d: &tempfile::TempDir| std::fs::read(d.path().join("runs.csv")).unwrap();
    assert_eq!(read(&a), read(&b));
}

#[test]
fn resumed_sweep_skips_finished_runs() {
    let exp = Experiment::from_toml_str(EXP).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let opts = SweepOptions {
        out: dir.path().into(),
        jobs: Some(2),
    };
    let first = run_sweep(&exp, &opts).unwrap();
    let full = std::fs::read(dir.path().join("runs.csv")).unwrap();
    // Lose two runs, as if the sweep had been killed before them.
    let parts: Vec<_> = std::fs::read_dir(dir.path().join("parts"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(parts.len(), 8);
    let mut sorted = parts.clone();
    sorted.sort();
    for p in &sorted[..2] {
        std::fs::remove_file(p).unwrap();
    }
    let second = run_sweep(&exp, &opts).unwrap();
    assert_eq!((second.ran, second.skipped), (2, 6));
    assert_eq!(first.rows, second.rows);
    assert_eq!(std::fs::read(dir.path().join("runs.csv")).unwrap(), full);
}
