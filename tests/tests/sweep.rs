//! The sweep's output does not depend on the number of threads, and a resumed sweep skips
//! finished runs and ends with the same files.

use swarmrank_coordinator::sweep::{Experiment, SweepOptions, run_sweep, summarise};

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
    // One part per run (beside it the run's `.fusion.csv`, written first: a part implies it).
    let parts: Vec<_> = std::fs::read_dir(dir.path().join("parts"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| !p.to_string_lossy().ends_with(".fusion.csv"))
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

/// The channel axes expand after every other axis, in `loss`, `range` order whatever the
/// order in the file, and a value the channel would refuse is refused naming the axis.
#[test]
fn channel_axes_expand_in_order_and_bad_values_name_the_axis() {
    let exp = Experiment::from_toml_str(
        "name = \"t\"\n[axes]\nrange = [10, \"global\"]\nloss = [0.0, 0.9]\npatrol = [\"sebs\"]\n",
    )
    .unwrap();
    let keys: Vec<String> = exp.conditions().iter().map(|c| c.key(1)).collect();
    assert_eq!(
        keys,
        [
            "patrol=sebs,loss=0,range=10,seed=1",
            "patrol=sebs,loss=0,range=global,seed=1",
            "patrol=sebs,loss=0.9,range=10,seed=1",
            "patrol=sebs,loss=0.9,range=global,seed=1",
        ]
    );
    let err = format!(
        "{:#}",
        Experiment::from_toml_str("name = \"t\"\n[axes]\nloss = [0.5, 1.5]\n").unwrap_err()
    );
    assert!(err.contains("axes.loss") && err.contains("1.5"), "{err}");
}

/// A channel sweep's rows carry the channel, and the channel matters: with every message lost
/// no robot hears another, so no estimator's replicas ever agree (censored), whereas on the
/// ideal channel GBP reaches consensus.
#[test]
fn loss_axis_reaches_the_runs_and_the_summary() {
    let exp = Experiment::from_toml_str(
        r#"
name = "t"
runs = 1
[base]
map = "lobby"
agents = 4
steps = 300
patrol = "cgg"
[axes]
loss = [0.0, 1.0]
"#,
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = run_sweep(
        &exp,
        &SweepOptions {
            out: dir.path().into(),
            jobs: Some(1),
        },
    )
    .unwrap();
    let summary = summarise(&out.rows);
    let find = |loss: f64, est: &str| {
        summary
            .iter()
            .find(|r| r.loss == loss && r.estimator == est)
            .unwrap_or_else(|| panic!("no row loss={loss} {est}"))
    };
    assert_eq!(find(0.0, "gbp").censored, 0);
    for est in ["simple", "weighted", "gbp"] {
        assert_eq!(find(1.0, est).censored, 1, "{est}");
    }
    let csv = std::fs::read_to_string(dir.path().join("runs.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(
        header.ends_with(
            ",loss,range_m,pose_sigma_m,attribution,scenario,fusion,bytes_per_robot_step_mean,\
             bytes_per_robot_step_max,peak_state_bytes_per_robot,gbp_iterations_per_robot,\
             max_abs_error_vs_centralised,kendall_vs_centralised_mean,kendall_vs_centralised_min"
        ),
        "{header}"
    );
    let names: Vec<&str> = header.split(',').collect();
    let at = names.iter().position(|&n| n == "loss").unwrap();
    let row: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
    assert_eq!(
        row[at..at + 6],
        ["0.0", "", "0.0", "pose-aware", "", "replica"],
        "{csv}"
    );
}
