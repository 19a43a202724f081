//! Same seed → the same bytes in every output file; another seed → other results.

use swarmrank_coordinator::commands::run::run_in_process;
use swarmrank_coordinator::config::RunConfig;
use swarmrank_tests::dir_files;

fn config(seed: u64, patrol: &str) -> RunConfig {
    RunConfig {
        seed,
        patrol: patrol.into(),
        steps: 400,
        ..RunConfig::default()
    }
}

#[test]
fn same_seed_gives_identical_files_for_every_strategy() {
    for patrol in ["sebs", "cgg", "rand", "cr"] {
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        run_in_process(&config(7, patrol), a.path(), true).unwrap();
        run_in_process(&config(7, patrol), b.path(), true).unwrap();
        let (fa, fb) = (dir_files(a.path()), dir_files(b.path()));
        let names: Vec<&str> = fa.iter().map(|f| f.0.as_str()).collect();
        for expected in [
            "map.png",
            "run.json",
            "runs.csv",
            "series.csv",
            "calibration.csv",
            "trace.csv",
            "visits.csv",
        ] {
            assert!(
                names.contains(&expected),
                "{patrol}: {expected} missing from {names:?}"
            );
        }
        assert_eq!(fa.len(), fb.len());
        for ((na, ba), (nb, bb)) in fa.iter().zip(&fb) {
            assert_eq!(na, nb);
            assert!(
                ba == bb,
                "{patrol}: {na} differs between two runs of the same seed"
            );
        }
    }
}

#[test]
fn different_seeds_give_different_runs() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    run_in_process(&config(1, "sebs"), a.path(), false).unwrap();
    run_in_process(&config(2, "sebs"), b.path(), false).unwrap();
    let read = |d: &tempfile::TempDir, f: &str| std::fs::read(d.path().join(f)).unwrap();
    assert_ne!(read(&a, "visits.csv"), read(&b, "visits.csv"));
    assert_ne!(read(&a, "runs.csv"), read(&b, "runs.csv"));
}

/// The simulated channel with nothing to simulate (a range larger than the map) must deliver
/// exactly what the ideal next-step channel delivers: same rows, same bytes.
#[test]
fn simulated_channel_without_limits_equals_the_ideal_channel() {
    let ideal = config(3, "sebs");
    let mut simulated = ideal.clone();
    simulated.comms.range_m = Some(1e9);
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    run_in_process(&ideal, a.path(), false).unwrap();
    run_in_process(&simulated, b.path(), false).unwrap();
    for f in ["runs.csv", "visits.csv", "series.csv", "calibration.csv"] {
        assert_eq!(
            std::fs::read(a.path().join(f)).unwrap(),
            std::fs::read(b.path().join(f)).unwrap(),
            "{f}"
        );
    }
    // And a lossy channel really changes what the agents know.
    let mut lossy = ideal.clone();
    lossy.comms.loss = 0.5;
    let c = tempfile::tempdir().unwrap();
    run_in_process(&lossy, c.path(), false).unwrap();
    assert_ne!(
        std::fs::read(a.path().join("runs.csv")).unwrap(),
        std::fs::read(c.path().join("runs.csv")).unwrap()
    );
    let run: serde_json::Value =
        serde_json::from_slice(&std::fs::read(c.path().join("run.json")).unwrap()).unwrap();
    assert!(run["report"]["channel"]["dropped_loss"].as_u64().unwrap() > 0);
}
