//! `swarmrank replay` on a run's MCAP recording: the recording becomes exactly the run's
//! `visits.csv` as measurements (row by row, bit for bit), the replay's final estimates are
//! those of the estimators fed those rows directly, and damaged or foreign files are refused
//! with errors naming the file.

use std::path::{Path, PathBuf};

use swarmrank_agent::estimate::GbpParams;
use swarmrank_coordinator::commands::replay::{ReplayArgs, replay};
use swarmrank_coordinator::commands::run::run_watched;
use swarmrank_coordinator::config::RunConfig;
use swarmrank_coordinator::measurements::{pooled_sigma, read_measurements};
use swarmrank_coordinator::observe::WatchOptions;
use swarmrank_coordinator::replay::recording::load_recording;
use swarmrank_coordinator::replay::{EstimatorSet, replay_fit, resolve_sigma};
use swarmrank_record::{McapRecorder, Recording, ValueUnit, read_recording};

/// Runs a short simulation into `dir/run` with its recording at `dir/run.mcap`.
fn record(dir: &Path) -> (PathBuf, PathBuf) {
    let cfg = RunConfig {
        seed: 4,
        steps: 300,
        ..RunConfig::default()
    };
    let (out, mcap) = (dir.join("run"), dir.join("run.mcap"));
    let watch = WatchOptions {
        mcap: Some(mcap.clone()),
        ..WatchOptions::default()
    };
    run_watched(&cfg, &out, false, &watch).expect("run");
    (out, mcap)
}

fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(path).expect("csv");
    r.records()
        .map(|row| row.expect("row").iter().map(str::to_string).collect())
        .collect()
}

/// Writes `rec`'s frames again, with `scene` (or none) first.
fn rewrite(path: &Path, rec: &Recording, with_scene: bool) {
    let mut w = McapRecorder::create(path).expect("create");
    if with_scene {
        w.scene(&rec.scene).expect("scene");
    }
    for f in &rec.frames {
        w.step(f).expect("step");
    }
    w.finish(rec.report.as_ref()).expect("finish");
}

fn error_of(path: &Path, out: &Path) -> String {
    let args = ReplayArgs::new(vec![path.to_path_buf()], out.to_path_buf());
    let e = replay(&args).expect_err("refused");
    format!("{e:#}")
}

#[test]
fn a_recording_replays_as_its_visits_csv() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (out, mcap) = record(tmp.path());
    let visits = csv_rows(&out.join("visits.csv"));
    conversion_is_visits_csv(&mcap, &visits);
    replay_ends_where_the_direct_estimators_end(tmp.path(), &out, &mcap);
    refusals_name_the_file(tmp.path(), &mcap, visits.len());
}

/// Every visits.csv row, in order, the same numbers bit for bit.
fn conversion_is_visits_csv(mcap: &Path, visits: &[Vec<String>]) {
    let trial = load_recording(mcap).expect("loads");
    assert!(visits.len() > 20, "{} visits", visits.len());
    assert_eq!(trial.measurements.len(), visits.len());
    let period_s = read_recording(mcap).expect("reads").scene.step_period_ns as f64 / 1e9;
    for (m, row) in trial.measurements.iter().zip(visits) {
        let step: u64 = row[0].parse().expect("step");
        assert_eq!(m.step, Some(step), "line {}", m.line);
        assert_eq!(m.t_s.to_bits(), (step as f64 * period_s).to_bits());
        assert_eq!(m.robot.to_string(), row[1], "line {}", m.line);
        assert_eq!(m.node.to_string(), row[2], "line {}", m.line);
        let value: f64 = row[3].parse().expect("value");
        assert_eq!(m.value.to_bits(), value.to_bits(), "line {}", m.line);
    }
    assert!(trial.measurements.windows(2).all(|w| w[0].t_s <= w[1].t_s));
    // The truth comes from the scene, which is JSON: it must come back bit for bit (the
    // record crate parses with serde_json's `float_roundtrip`).
    let truth = trial.truth.as_ref().expect("a simulated run has its truth");
    for (m, row) in trial.measurements.iter().zip(visits) {
        let t: f64 = row[4].parse().expect("true_value");
        assert_eq!(
            truth[m.node].to_bits(),
            t.to_bits(),
            "truth at node {}: {} vs {t}",
            m.node,
            truth[m.node]
        );
    }
}

/// The replay sees every visit, and ends where the estimators fed visits.csv directly end.
fn replay_ends_where_the_direct_estimators_end(tmp: &Path, out: &Path, mcap: &Path) {
    let mut args = ReplayArgs::new(vec![mcap.to_path_buf()], tmp.join("replay"));
    args.no_figure = true;
    let replays = replay(&args).expect("replays");
    let r = &replays[0];
    let trial = load_recording(mcap).expect("loads");
    assert_eq!(r.trial, "run");
    assert_eq!(r.measurements, trial.measurements.len());
    let graph = &trial.bundle.graph;
    let recorded = read_measurements(&out.join("visits.csv"), graph.node_count()).expect("csv");
    let sigma = resolve_sigma(None, pooled_sigma(&recorded)).expect("σ");
    let estimators = args.estimators();
    let (kappa, fit) = replay_fit(&estimators, 0.0);
    let params = GbpParams {
        kappa,
        ..estimators.gbp_params()
    };
    let robots = recorded.iter().map(|m| m.robot + 1).max().expect("visits");
    let mut set = EstimatorSet::new(graph, robots, params, fit, args.gbp_iterations, sigma)
        .expect("estimators");
    for m in &recorded {
        set.add(m.robot, m.node, m.reading()).expect("add");
    }
    let [simple, _, gbp, _] = set.current().expect("estimates");
    assert_eq!(
        r.estimator("simple").expect("simple").final_estimates,
        simple
    );
    assert_eq!(r.estimator("gbp").expect("gbp").final_estimates, gbp);
    assert!(tmp.join("replay/replay.csv").is_file());
}

/// Rewritten copies of the recording, each damaged in one way; `visits` is its visit count.
fn refusals_name_the_file(tmp: &Path, mcap: &Path, visits: usize) {
    // A recording without its scene.
    let rec = read_recording(mcap).expect("reads");
    let no_scene = tmp.join("no-scene.mcap");
    rewrite(&no_scene, &rec, false);
    let e = error_of(&no_scene, &tmp.join("o1"));
    assert!(
        e.contains("no-scene.mcap") && e.contains("/swarmrank/scene"),
        "{e}"
    );

    // A map that does not exist, and a node outside the map.
    let mut other = rec.clone();
    other.scene.map = "no-such-map".into();
    let bad_map = tmp.join("bad-map.mcap");
    rewrite(&bad_map, &other, true);
    let e = error_of(&bad_map, &tmp.join("o2"));
    assert!(
        e.contains("bad-map.mcap") && e.contains("no-such-map"),
        "{e}"
    );
    let mut other = rec.clone();
    let n = other.scene.nodes.len() as u32;
    let frame = other.frames.iter_mut().find(|f| !f.visits.is_empty());
    frame.expect("a visit").visits[0].node = n;
    let bad_node = tmp.join("bad-node.mcap");
    rewrite(&bad_node, &other, true);
    let e = error_of(&bad_node, &tmp.join("o3"));
    assert!(
        e.contains("bad-node.mcap") && e.contains(&format!("node {n}")),
        "{e}"
    );

    // Without run.json (the run stopped early) only with --allow-unfinished.
    let mut other = rec.clone();
    other.report = None;
    let unfinished = tmp.join("unfinished.mcap");
    rewrite(&unfinished, &other, true);
    let e = error_of(&unfinished, &tmp.join("o5"));
    assert!(
        e.contains("unfinished.mcap") && e.contains("--allow-unfinished"),
        "{e}"
    );
    let mut args = ReplayArgs::new(vec![unfinished], tmp.join("o5"));
    args.no_figure = true;
    args.allow_unfinished = true;
    assert_eq!(replay(&args).expect("replays")[0].measurements, visits);

    // A truncated recording is refused too.
    let bytes = std::fs::read(mcap).expect("bytes");
    let cut = tmp.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).expect("write");
    let e = error_of(&cut, &tmp.join("o4"));
    assert!(e.contains("cut.mcap"), "{e}");
}

#[test]
fn a_file_that_is_not_mcap_is_refused_naming_it() {
    let tmp = tempfile::tempdir().expect("tmp");
    for name in ["garbage.mcap", "notes.txt"] {
        let path = tmp.path().join(name);
        std::fs::write(&path, b"this is not an MCAP file\n").expect("write");
        let e = error_of(&path, &tmp.path().join("out"));
        assert!(e.contains(name) && e.contains("recording"), "{e}");
    }
    let missing = tmp.path().join("missing.mcap");
    let e = error_of(&missing, &tmp.path().join("out"));
    assert!(e.contains("missing.mcap"), "{e}");
}

/// The sim recording turned into what a rover records: RSSI in dBm (an affine map of the
/// severity), no truth in the scene; and the survey of that field, `node,rssi_dbm`.
fn as_rover(rec: &Recording, path: &Path, survey: &Path) {
    let dbm = |v: f64| -90.0 + 40.0 * v;
    let mut rover = rec.clone();
    rover.scene.unit = ValueUnit::Dbm;
    let mut text = String::from("node,rssi_dbm\n");
    for n in &mut rover.scene.nodes {
        text.push_str(&format!("{},{}\n", n.id, dbm(n.truth)));
        n.truth = f64::NAN;
    }
    std::fs::write(survey, text).expect("survey");
    for v in rover.frames.iter_mut().flat_map(|f| &mut f.visits) {
        v.value = dbm(v.value);
        v.truth = f64::NAN;
    }
    rewrite(path, &rover, true);
}

/// A rover's recording (dBm, no truth) replays against a survey and stays in dBm: its
/// values are the recorded ones, the outputs say `dBm`; a simulated run's say `severity`;
/// without a survey it is refused, and so is a replay mixing the two units.
#[test]
fn a_rover_recording_replays_in_dbm_against_a_survey() {
    let tmp = tempfile::tempdir().expect("tmp");
    let (_, mcap) = record(tmp.path());
    let rec = read_recording(&mcap).expect("reads");
    let (rover, survey) = (tmp.path().join("rover.mcap"), tmp.path().join("survey.csv"));
    as_rover(&rec, &rover, &survey);

    let trial = load_recording(&rover).expect("loads");
    assert_eq!(trial.unit, ValueUnit::Dbm);
    assert!(trial.truth.is_none());
    let sim = load_recording(&mcap).expect("loads");
    assert_eq!(sim.unit, ValueUnit::Severity);
    assert_eq!(trial.measurements.len(), sim.measurements.len());
    for (r, s) in trial.measurements.iter().zip(&sim.measurements) {
        assert_eq!(r.value, -90.0 + 40.0 * s.value, "kept in dBm as recorded");
    }

    let e = error_of(&rover, &tmp.path().join("o1"));
    assert!(
        e.contains("rover.mcap") && e.contains("--truth") && e.contains("dBm"),
        "{e}"
    );

    let mut args = ReplayArgs::new(vec![rover.clone()], tmp.path().join("o2"));
    args.truth = Some(survey.clone());
    let r = &replay(&args).expect("replays")[0];
    assert_eq!(r.unit, ValueUnit::Dbm);
    assert!(r.sigma > 1.0, "σ in dB, not severity: {}", r.sigma);
    let unit_column = |out: &Path| -> Vec<String> {
        csv_rows(&out.join("replay.csv"))
            .iter()
            .map(|row| row.last().expect("cells").clone())
            .collect()
    };
    assert!(
        unit_column(&tmp.path().join("o2"))
            .iter()
            .all(|u| u == "dBm")
    );
    assert!(tmp.path().join("o2/replay.png").is_file());

    let mut args = ReplayArgs::new(vec![mcap.clone()], tmp.path().join("o3"));
    args.no_figure = true;
    assert_eq!(replay(&args).expect("replays")[0].unit, ValueUnit::Severity);
    assert!(
        unit_column(&tmp.path().join("o3"))
            .iter()
            .all(|u| u == "severity")
    );

    let mut args = ReplayArgs::new(vec![mcap, rover], tmp.path().join("o4"));
    args.truth = Some(survey);
    let e = format!("{:#}", replay(&args).expect_err("mixed units"));
    assert!(e.contains("severity") && e.contains("dBm"), "{e}");
}
