//! `swarmrank replay` on synthetic trials (lobby map, simulated RSSI field, CGG patrol through
//! the bridge's arrival detector and recorder): the ranking clearly beats a random one,
//! until-converged GBP equals the exact solve, per-rover folders merge, outputs are written,
//! malformed files are reported with file, line and field, an unfinished recording is replayed
//! only when asked, and a synthetic pose error reaches the recording and the GBP model.

use std::path::{Path, PathBuf};
use std::process::Command;

use rand::SeedableRng;
use rand::seq::SliceRandom;
use swarmrank_agent::metrics::spearman;
use swarmrank_agent::rng::SimRng;
use swarmrank_coordinator::commands::replay::{ReplayArgs, replay};
use swarmrank_coordinator::config::GbpIterations;
use swarmrank_coordinator::config::KappaSetting;
use swarmrank_coordinator::replay::ESTIMATORS;
use swarmrank_coordinator::replay::synthetic::{SynthParams, generate};

fn synth(dir: &Path, seed: u64, per_rover: bool) -> Vec<f64> {
    let p = SynthParams {
        seed,
        duration_s: 300.0,
        per_rover,
        ..SynthParams::default()
    };
    generate(dir, &p).unwrap().truth
}

/// The 99th percentile of Spearman ρ of uniformly random rankings of `truth`.
fn random_q99(truth: &[f64]) -> f64 {
    let mut rng = SimRng::seed_from_u64(99);
    let mut perm: Vec<f64> = (0..truth.len()).map(|i| i as f64).collect();
    let mut rhos: Vec<f64> = (0..2000)
        .map(|_| {
            perm.shuffle(&mut rng);
            spearman(truth, &perm).unwrap()
        })
        .collect();
    rhos.sort_by(f64::total_cmp);
    rhos[rhos.len() * 99 / 100]
}

#[test]
fn synthetic_trial_ranks_far_better_than_chance_and_gbp_matches_exact() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("trial-a");
    let truth = synth(&dir, 11, false);
    let q99 = random_q99(&truth);
    assert!(q99 > 0.4 && q99 < 0.8, "random q99 {q99}");

    let mut args = ReplayArgs::new(vec![dir.clone()], tmp.path().join("out"));
    args.gbp_iterations = "until-converged".parse::<GbpIterations>().unwrap();
    args.smoothness_kappa = KappaSetting::Fixed(0.05);
    let replays = replay(&args).unwrap();
    let r = &replays[0];
    assert_eq!(r.trial, "trial-a");
    assert_eq!(r.robots, 4);
    assert!(r.measurements > 50, "{}", r.measurements);
    assert_eq!(r.gbp_cap_hits, 0);
    for e in &r.estimators {
        let rho = e.last.spearman.unwrap();
        assert!(
            rho > 0.8 && rho > q99 + 0.2,
            "{}: ρ = {rho}, random q99 {q99}",
            e.name
        );
        assert_eq!(e.last.unknown, 0, "{}", e.name);
        assert!(e.convergence_s.is_some(), "{}", e.name);
        assert!(e.series.windows(2).all(|w| w[0].t_s < w[1].t_s));
    }
    let gbp = &r.estimator("gbp").unwrap().final_estimates;
    let exact = &r.estimator("exact").unwrap().final_estimates;
    for (i, (g, x)) in gbp.iter().zip(exact).enumerate() {
        let (g, x) = (g.mean().unwrap(), x.mean().unwrap());
        assert!((g - x).abs() < 1e-9, "node {i}: gbp {g} exact {x}");
    }
    // The whole series agrees too: GBP is re-converged after every measurement.
    let (sg, sx) = (
        &r.estimator("gbp").unwrap().series,
        &r.estimator("exact").unwrap().series,
    );
    for (a, b) in sg.iter().zip(sx) {
        assert!(
            (a.mse.unwrap() - b.mse.unwrap()).abs() < 1e-9,
            "{a:?} {b:?}"
        );
    }

    // Outputs.
    let out = tmp.path().join("out");
    let csv = std::fs::read_to_string(out.join("replay.csv")).unwrap();
    let mut lines = csv.lines();
    assert!(
        lines
            .next()
            .unwrap()
            .starts_with("trial,estimator,mse,spearman,kendall,topk,convergence_s")
    );
    let names: Vec<&str> = lines.map(|l| l.split(',').nth(1).unwrap()).collect();
    assert_eq!(names, ESTIMATORS);
    let series = std::fs::read_to_string(out.join("replay_series.csv")).unwrap();
    assert!(series.lines().count() > 4 * 10);
    let png = std::fs::read(out.join("replay.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn synthetic_trials_are_deterministic() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let p = SynthParams {
        seed: 5,
        duration_s: 60.0,
        robots: 2,
        ..SynthParams::default()
    };
    generate(&a, &p).unwrap();
    generate(&b, &p).unwrap();
    for f in [
        "rssi.csv",
        "poses.csv",
        "arrivals.csv",
        "measurements.csv",
        "ground_truth.csv",
    ] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
}

fn swarmrank(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_swarmrank"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn cli_replays_per_rover_folders_of_several_trials_against_an_external_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let t1 = tmp.path().join("t1");
    let t2 = tmp.path().join("t2");
    for (dir, seed) in [(&t1, "3"), (&t2, "3")] {
        let (ok, _, err) = swarmrank(&[
            "synth-trial",
            "--out",
            s(dir),
            "--seed",
            seed,
            "--duration-s",
            "200",
            "--per-rover",
        ]);
        assert!(ok, "{err}");
    }
    assert!(t1.join("rover-3").join("trial.toml").is_file());
    // One survey for both trials (same field seed), given explicitly.
    let truth: PathBuf = tmp.path().join("survey.csv");
    std::fs::rename(t1.join("ground_truth.csv"), &truth).unwrap();
    let out = tmp.path().join("out");
    let (ok, stdout, err) = swarmrank(&[
        "replay",
        s(&t1),
        s(&t2),
        "--truth",
        s(&truth),
        "--out",
        s(&out),
        "--smoothness-kappa",
        "variogram",
    ]);
    assert!(ok, "{err}");
    assert!(
        stdout.contains("t1: ") && stdout.contains("variogram"),
        "{stdout}"
    );
    let csv = std::fs::read_to_string(out.join("replay.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2 * 4, "{csv}");
    assert!(csv.lines().any(|l| l.starts_with("t2,gbp,")), "{csv}");
    assert!(out.join("replay.png").is_file());
    // Without --truth, t1 has no ground_truth.csv any more.
    let (ok, _, err) = swarmrank(&["replay", s(&t1), "--out", s(&out)]);
    assert!(!ok && err.contains("--truth"), "{err}");
}

/// A one-minute synthetic trial (seed 2) at `tmp/t`.
fn minute_trial(tmp: &Path) -> PathBuf {
    let dir = tmp.join("t");
    let p = SynthParams {
        seed: 2,
        duration_s: 60.0,
        ..SynthParams::default()
    };
    generate(&dir, &p).unwrap();
    dir
}

/// Replays a broken copy of a synthetic trial; returns the error text.
fn replay_error(edit: impl Fn(&Path)) -> String {
    let tmp = tempfile::tempdir().unwrap();
    let dir = minute_trial(tmp.path());
    edit(&dir);
    let args = ReplayArgs::new(vec![dir], tmp.path().join("out"));
    format!("{:#}", replay(&args).unwrap_err())
}

fn rewrite(path: &Path, f: impl Fn(&str) -> String) {
    let text = std::fs::read_to_string(path).unwrap();
    let new = f(&text);
    assert_ne!(new, text, "{} unchanged", path.display());
    std::fs::write(path, new).unwrap();
}

/// Replaces field `col` of line `line` (1 = header) of a CSV.
fn set_field(path: &Path, line: usize, col: usize, value: &str) {
    rewrite(path, |t| {
        let mut lines: Vec<String> = t.lines().map(str::to_owned).collect();
        let mut f: Vec<&str> = lines[line - 1].split(',').collect();
        f[col] = value;
        lines[line - 1] = f.join(",");
        lines.join("\n") + "\n"
    });
}

#[test]
fn malformed_trial_files_name_file_line_and_field() {
    let e = replay_error(|d| set_field(&d.join("measurements.csv"), 4, 3, "-6x"));
    assert!(e.contains("measurements.csv line 4, field `value`"), "{e}");
    let e = replay_error(|d| set_field(&d.join("measurements.csv"), 3, 2, "14"));
    assert!(
        e.contains("measurements.csv line 3, field `node`") && e.contains("14 nodes"),
        "{e}"
    );
    let e = replay_error(|d| set_field(&d.join("arrivals.csv"), 2, 1, "r2"));
    assert!(e.contains("arrivals.csv line 2, field `robot`"), "{e}");
    let e = replay_error(|d| set_field(&d.join("ground_truth.csv"), 6, 1, "strong"));
    assert!(
        e.contains("ground_truth.csv line 6, field `rssi_dbm`"),
        "{e}"
    );
    let e = replay_error(|d| {
        rewrite(&d.join("ground_truth.csv"), |t| {
            t.lines().take(10).collect::<Vec<_>>().join("\n") + "\n"
        })
    });
    assert!(
        e.contains("ground_truth.csv") && e.contains("[9, 10, 11, 12, 13]"),
        "{e}"
    );
    let e = replay_error(|d| {
        rewrite(&d.join("trial.toml"), |t| {
            t.replace("map = \"lobby\"", "map = \"hall\"")
        })
    });
    assert!(e.contains("hall"), "{e}");
    let e = replay_error(|d| {
        rewrite(&d.join("trial.toml"), |t| {
            t.replace("robots = [0, 1, 2, 3]", "robots = \"all\"")
        })
    });
    assert!(e.contains("trial.toml") && e.contains("robots"), "{e}");
    // A finished trial whose measurements.csv lost its rows: refused against its [counts].
    let e = replay_error(|d| {
        rewrite(&d.join("measurements.csv"), |t| {
            t.lines().take(1).collect::<String>() + "\n"
        })
    });
    assert!(
        e.contains("measurements.csv") && e.contains("holds 0 rows") && e.contains("[counts]"),
        "{e}"
    );
    // A time before the trial start.
    let e = replay_error(|d| set_field(&d.join("measurements.csv"), 5, 0, "-0.5"));
    assert!(
        e.contains("measurements.csv line 5, field `t_s`") && e.contains("before the trial start"),
        "{e}"
    );
    // A trial cut short while recording (no [counts]): refused unless asked for.
    let e = replay_error(drop_counts);
    assert!(
        e.contains("never finished") && e.contains("--allow-unfinished"),
        "{e}"
    );
}

/// Removes `[counts]` from trial.toml: the recorder never finished.
fn drop_counts(d: &Path) {
    rewrite(&d.join("trial.toml"), |t| {
        let start = t.find("[counts]").expect("a finished trial has [counts]");
        let rest = &t[start + "[counts]".len()..];
        let end = rest
            .find("\n[")
            .map_or(t.len(), |i| start + "[counts]".len() + i + 1);
        format!("{}{}", &t[..start], &t[end..])
    })
}

#[test]
fn an_unfinished_trial_replays_only_when_asked_and_as_what_it_flushed() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = minute_trial(tmp.path());
    let whole = replay(&ReplayArgs::new(vec![dir.clone()], tmp.path().join("a"))).unwrap();
    drop_counts(&dir);
    let mut args = ReplayArgs::new(vec![dir.clone()], tmp.path().join("b"));
    assert!(replay(&args).is_err());
    args.allow_unfinished = true;
    let cut = replay(&args).unwrap();
    assert_eq!(cut.len(), 1);
    assert_eq!(cut[0].measurements, whole[0].measurements);
    // With no measurement flushed there is nothing to replay, and it says so.
    std::fs::write(
        dir.join("measurements.csv"),
        std::fs::read_to_string(dir.join("measurements.csv"))
            .unwrap()
            .lines()
            .next()
            .unwrap()
            .to_owned()
            + "\n",
    )
    .unwrap();
    let e = format!("{:#}", replay(&args).unwrap_err());
    assert!(e.contains("no measurements"), "{e}");
}

#[test]
fn a_synthetic_pose_error_reaches_the_recording_and_only_gbp_reads_it() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("t");
    let p = SynthParams {
        seed: 3,
        duration_s: 120.0,
        pose_sigma_m: 0.5,
        ..SynthParams::default()
    };
    generate(&dir, &p).unwrap();
    let trial = swarmrank_hardware::trial::TrialReader::new()
        .load_any(&dir)
        .unwrap();
    assert!(!trial.measurements.is_empty());
    for m in &trial.measurements {
        let v = m.pose_var.expect("pose_var_m2");
        assert!((v - 0.25).abs() < 1e-12, "line {}: {v}", m.line);
    }
    let mut args = ReplayArgs::new(vec![dir.clone()], tmp.path().join("naive"));
    args.attribution = swarmrank_coordinator::config::Attribution::Naive;
    let naive = replay(&args).unwrap();
    let aware = replay(&ReplayArgs::new(vec![dir], tmp.path().join("aware"))).unwrap();
    let by = |r: &[swarmrank_coordinator::replay::TrialReplay], name: &str| {
        r[0].estimators
            .iter()
            .find(|e| e.name == name)
            .map(|e| e.last.mse)
            .unwrap()
    };
    // The averages ignore pose variance; the pose-aware model widens rows, so GBP differs.
    for name in ["simple", "weighted"] {
        assert_eq!(by(&naive, name), by(&aware, name), "{name}");
    }
    assert_ne!(by(&naive, "gbp"), by(&aware, "gbp"));
}

#[test]
fn joint_replays_a_pose_error_with_one_offset_per_measurement_and_is_naive_without_one() {
    use swarmrank_coordinator::config::Attribution;
    let tmp = tempfile::tempdir().unwrap();
    let (exact, posed) = (tmp.path().join("exact"), tmp.path().join("posed"));
    for (dir, sigma) in [(&exact, 0.0), (&posed, 0.5)] {
        let p = SynthParams {
            seed: 4,
            duration_s: 120.0,
            pose_sigma_m: sigma,
            ..SynthParams::default()
        };
        generate(dir, &p).unwrap();
    }
    // The simulation's true errors are written only when there are some.
    assert!(!exact.join("pose_errors.csv").exists());
    let truth = std::fs::read_to_string(posed.join("pose_errors.csv")).unwrap();
    assert!(truth.starts_with("robot,t_ms,ex_m,ey_m\n"), "{truth:.40}");
    let run = |dir: &Path, attribution, out: &str| {
        let mut args = ReplayArgs::new(vec![dir.to_path_buf()], tmp.path().join(out));
        args.attribution = attribution;
        args.no_figure = true;
        let r = replay(&args).unwrap();
        let csv = std::fs::read_to_string(tmp.path().join(out).join("replay.csv")).unwrap();
        (r, csv)
    };
    // Without pose error joint is the naive model: the same file byte for byte, no offsets.
    let (_, naive) = run(&exact, Attribution::Naive, "n0");
    let (r, joint) = run(&exact, Attribution::Joint, "j0");
    assert_eq!(naive, joint);
    assert!(r[0].offsets.is_empty());
    assert!(!tmp.path().join("j0").join("offsets.csv").exists());
    // With one, every measurement gets its offset, finite and within a few σ of 0.
    let (r, _) = run(&posed, Attribution::Joint, "j1");
    assert_eq!(r[0].offsets.len(), r[0].measurements);
    for o in &r[0].offsets {
        assert!(o.ex_m.is_finite() && o.ey_m.is_finite());
        assert!(o.ex_m.hypot(o.ey_m) < 2.5, "{o:?}");
    }
    let written = std::fs::read_to_string(tmp.path().join("j1").join("offsets.csv")).unwrap();
    assert_eq!(written.lines().count(), r[0].measurements + 1);
}
