//! Bad input on the `swarmrank` command line and in its files: refused before any work, naming
//! the flag, key or file, and leaving `--out` as it was (it is never created). Plus the two
//! accepted-but-odd inputs whose outcome is a warning or a `-`, not a silent wrong figure.

use std::path::Path;
use std::process::{Command, Output};

fn swarmrank(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_swarmrank"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("running swarmrank")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `args` (with `--out out` appended) is refused with `code`, its message contains every one of
/// `says`, and no `out` folder appears.
fn refused(args: &[&str], code: i32, says: &[&str]) {
    let dir = tempfile::tempdir().expect("temp dir");
    std::fs::write(dir.path().join("zero.graph"), "0 10 10 1 0 0\n").unwrap();
    std::fs::write(dir.path().join("comment.graph"), "# a comment\n").unwrap();
    std::fs::write(dir.path().join("tiny.toml"), "cell_size = 1e-300\n").unwrap();
    std::fs::write(
        dir.path().join("kappa.toml"),
        "[estimators]\nsmoothness_kappa = \"lots\"\n",
    )
    .unwrap();
    let all = [args, &["--out", "out"]].concat();
    let o = swarmrank(dir.path(), &all);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(code), "{args:?}: {err}");
    for s in says {
        assert!(err.contains(s), "{args:?}: {s:?} not in {err:?}");
    }
    assert!(!dir.path().join("out").exists(), "{args:?} created --out");
}

#[test]
fn a_negative_step_count_names_the_flag() {
    refused(&["run", "--steps", "-1"], 2, &["--steps", "-1"]);
}

#[test]
fn a_bad_iceoryx2_prefix_names_the_flag_and_what_it_may_hold() {
    refused(
        &["launch", "--steps", "5", "--iox-prefix", "bad/prefix!"],
        1,
        &["--iox-prefix", "bad/prefix!", "letters, digits"],
    );
}

#[test]
fn a_zero_step_timeout_is_refused_not_raised_to_one() {
    refused(
        &["launch", "--steps", "5", "--step-timeout-ms", "0"],
        1,
        &["--step-timeout-ms", "at least 1"],
    );
}

#[test]
fn a_map_without_nodes_is_named_as_such() {
    refused(
        &["run", "--steps", "5", "--map", "zero.graph"],
        1,
        &["zero.graph", "no nodes"],
    );
}

#[test]
fn a_map_parse_error_names_the_line_and_no_option_that_does_not_exist() {
    let dir = tempfile::tempdir().expect("temp dir");
    std::fs::write(dir.path().join("comment.graph"), "# a comment\n").unwrap();
    let o = swarmrank(
        dir.path(),
        &["run", "--steps", "5", "--map", "comment.graph"],
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("comment.graph: line 1"), "{err}");
    assert!(!err.contains("format option"), "{err}");
}

#[test]
fn a_tiny_cell_size_names_the_key_and_a_sane_grid_size() {
    refused(
        &["run", "--steps", "5", "--config", "tiny.toml"],
        1,
        &["cell_size", "more than the 268435456 a grid may hold"],
    );
}

#[test]
fn a_string_for_kappa_names_the_key_and_what_it_accepts() {
    refused(
        &["run", "--steps", "5", "--config", "kappa.toml"],
        1,
        &["kappa.toml", "line 2", "smoothness_kappa", "\"auto\""],
    );
}

#[test]
fn an_existing_folder_as_the_recording_is_refused_before_the_run() {
    let dir = tempfile::tempdir().expect("temp dir");
    std::fs::create_dir(dir.path().join("rec")).unwrap();
    std::fs::write(dir.path().join("rec/mine.txt"), "keep me").unwrap();
    let o = swarmrank(
        dir.path(),
        &["run", "--steps", "5", "--mcap", "rec", "--out", "out"],
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("--mcap rec") && err.contains("is a folder"),
        "{err}"
    );
    assert!(!dir.path().join("out").exists(), "the run went ahead");
    assert!(
        !dir.path().join("rec.partial").exists(),
        "a partial recording"
    );
    let kept = std::fs::read_to_string(dir.path().join("rec/mine.txt")).unwrap();
    assert_eq!(kept, "keep me");
}

/// Every agent dead before it measured much: the estimators know nothing of most nodes, and
/// an estimator that knows none scores `-`, not an MSE sum of 0 (run.json: null).
#[test]
fn all_agents_dead_scores_nothing_rather_than_zero() {
    let dir = tempfile::tempdir().expect("temp dir");
    let o = swarmrank(
        dir.path(),
        &[
            "run",
            "--steps",
            "300",
            "--agents",
            "2",
            "--fault",
            "kill:0@10",
            "--fault",
            "kill:1@10",
            "--out",
            "out",
            "--no-picture",
        ],
    );
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        out.contains("MSE sum -: that estimator knows none of the 40 nodes"),
        "{out}"
    );
    assert!(!out.contains("0.0000"), "a zero MSE sum was printed: {out}");
    let rj: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("out/run.json")).unwrap()).unwrap();
    let estimators = rj["report"]["estimators"].as_array().expect("estimators");
    assert!(!estimators.is_empty());
    for e in estimators {
        assert!(e["mse_sum"].is_null(), "{e}");
    }
}

/// A cell size that cannot fit the map is said, with the size used instead, not a long wait
/// followed by a failure.
#[test]
fn a_cell_size_that_does_not_fit_warns_and_says_what_is_used() {
    let dir = tempfile::tempdir().expect("temp dir");
    let o = swarmrank(
        dir.path(),
        &[
            "run",
            "--steps",
            "5",
            "--cell-size",
            "1e8",
            "--out",
            "out",
            "--no-picture",
        ],
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(
        err.contains("a 100000000 m cell does not fit `cumberland`") && err.contains("0.4 m cells"),
        "{err}"
    );
    let rj = std::fs::read_to_string(dir.path().join("out/run.json")).unwrap();
    assert!(
        rj.contains("does not fit"),
        "the warning is not in run.json"
    );
}

#[test]
fn the_same_trial_given_twice_to_replay_is_refused_before_it_is_read() {
    let dir = tempfile::tempdir().expect("temp dir");
    std::fs::create_dir(dir.path().join("trial")).unwrap();
    let o = swarmrank(dir.path(), &["replay", "trial", "./trial", "--out", "out"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("trial ./trial is given twice (also as trial)"),
        "{err}"
    );
    assert!(!dir.path().join("out").exists(), "the replay went ahead");
}

/// Two vertices listed at one position: one is moved to the nearest free cell, and run.json's
/// `setup.warnings` says which and how far.
#[test]
fn two_vertices_at_one_position_leave_a_setup_warning() {
    let dir = tempfile::tempdir().expect("temp dir");
    let o = swarmrank(
        dir.path(),
        &[
            "run",
            "--steps",
            "5",
            "--map",
            "move_base_arena",
            "--out",
            "out",
            "--no-picture",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let rj: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("out/run.json")).unwrap()).unwrap();
    let warnings = rj["setup"]["warnings"].as_array().expect("setup.warnings");
    assert!(
        warnings.iter().any(|w| w.as_str().is_some_and(
            |w| w.contains("vertices 0 and 2 of `move_base_arena` are at one position")
        )),
        "{warnings:?}"
    );
}

/// A huge or tiny value is quoted as given (`1e50`, `1e-300`), not as a 51-digit number or
/// `0.000`.
#[test]
fn huge_and_tiny_values_are_quoted_short() {
    refused(
        &["run", "--steps", "5", "--smoothness-kappa", "1e50"],
        1,
        &["`estimators.smoothness_kappa` = 1e50:"],
    );
    refused(
        &["run", "--steps", "5", "--pose-sigma-m", "1e300"],
        1,
        &["`pose.sigma_m` = 1e300 m"],
    );
    refused(
        &["run", "--steps", "5", "--cell-size", "1e-300"],
        1,
        &["a 1.000e-300 m cell", "`cell_size`"],
    );
}

/// `estimate --measurement-sigma` whose precision 1/σ² a double cannot hold is refused as the
/// flag, before the measurements are read (it once refused every reading, naming the file).
#[test]
fn a_measurement_sigma_without_a_precision_names_the_flag() {
    let dir = tempfile::tempdir().expect("temp dir");
    std::fs::write(dir.path().join("m.csv"), "robot,node,value\n0,0,0.5\n").unwrap();
    for sigma in ["1e300", "0"] {
        let o = swarmrank(
            dir.path(),
            &[
                "estimate",
                "--map",
                "cumberland",
                "--measurements",
                "m.csv",
                "--measurement-sigma",
                sigma,
            ],
        );
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(
            err.contains(&format!("`--measurement-sigma` = {sigma}:")),
            "{err}"
        );
        assert!(!err.contains("m.csv"), "{err}");
    }
}
