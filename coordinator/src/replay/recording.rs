//! A run's MCAP recording (`swarmrank run|launch --mcap FILE`) as a replayable trial, so
//! `swarmrank replay` scores a simulated run with the same loop as a rover trial.
//!
//! What is taken from the recording, and nothing else:
//! * the measurements: every visit of every frame, in step order, then recording order
//!   within a step (the order of `visits.csv`); `t_s = step × step_period_ns / 10⁹`, so time
//!   ties are exactly the visits of one step;
//! * the map: the scene's map name, resolved as `--map` would resolve it (embedded name or
//!   path); its node count must be the scene's;
//! * the ground truth: the scene's per-node `truth`, the simulation's own field, from which
//!   the measurements were drawn (no survey needed). A rover's recording has none (every
//!   truth NaN): its replay needs a survey (`--truth`), as a rover's trial folder does;
//! * the unit of the values (the scene's `unit`): a simulated run's severity, or a rover's
//!   RSSI in dBm, kept as recorded (never converted) and named in the replay's output;
//! * the team size: the scene's `robots` bounds the robot ids.
//!
//! Estimates, metrics and poses in the recording are not read: the replay recomputes them.

use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use swarmrank_agent::map::{MapBundle, files};
use swarmrank_hardware::trial::MeasurementRow;
use swarmrank_record::{Recording, Scene, ValueUnit, read_recording};

/// A recording turned into what [`super::replay_trial`] consumes.
#[derive(Debug)]
pub struct RecordedTrial {
    /// The file stem (`run` for `out/run.mcap`).
    pub name: String,
    pub bundle: MapBundle,
    /// In time order; `line` is the matching `visits.csv` line (1 = header).
    pub measurements: Vec<MeasurementRow>,
    /// The scene's true value per node, in node id order; `None` when it has none (a rover's
    /// recording: the truth is a survey's, given separately).
    pub truth: Option<Vec<f64>>,
    /// What the values are (severity, or RSSI in dBm).
    pub unit: ValueUnit,
    /// The scene's team size.
    pub robots: u32,
    /// Whether the recording holds run.json (written when the run finished).
    pub finished: bool,
}

/// Whether `path` names a recording rather than a trial folder: a `.mcap` name or any
/// regular file (a trial is always a folder, so a file is refused as a recording, with the
/// reader's reason, rather than as a folder without trial.toml).
pub fn is_recording(path: &Path) -> bool {
    let mcap = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"));
    mcap || path.is_file()
}

/// Reads `path` and converts it; every error names the file.
pub fn load_recording(path: &Path) -> Result<RecordedTrial> {
    let rec = read_recording(path).map_err(|e| {
        anyhow!(
            "{}: not a readable swarmrank recording: {e}",
            path.display()
        )
    })?;
    convert(path, rec).with_context(|| format!("{}: cannot replay the recording", path.display()))
}

/// The conversion proper (errors get the file name from [`load_recording`]).
fn convert(path: &Path, rec: Recording) -> Result<RecordedTrial> {
    let scene = &rec.scene;
    let bundle =
        files::resolve(&scene.map).with_context(|| format!("loading its map `{}`", scene.map))?;
    let n = bundle.graph.node_count();
    if scene.nodes.len() != n {
        bail!(
            "its scene has {} nodes, the map `{}` here has {n}: recorded with another version \
             of the map",
            scene.nodes.len(),
            scene.map
        );
    }
    let truth = scene_truth(scene)?;
    let measurements = measurements(&rec, n)?;
    let name = path.file_stem().map_or_else(
        || path.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    );
    Ok(RecordedTrial {
        name,
        bundle,
        measurements,
        truth,
        unit: scene.unit,
        robots: scene.robots,
        finished: rec.report.is_some(),
    })
}

/// The scene's truth per node (`None`: no node has one); the nodes must be `0..n` in order,
/// as the recorder writes them.
fn scene_truth(scene: &Scene) -> Result<Option<Vec<f64>>> {
    if scene.nodes.iter().all(|n| n.truth.is_nan()) {
        return Ok(None);
    }
    scene
        .nodes
        .iter()
        .enumerate()
        .map(|(i, node)| {
            if node.id as usize != i {
                bail!(
                    "scene node {i} has id {}: nodes must be in id order",
                    node.id
                );
            }
            if !node.truth.is_finite() {
                bail!("scene node {i} has a non-finite truth {}", node.truth);
            }
            Ok(node.truth)
        })
        .collect::<Result<Vec<f64>>>()
        .map(Some)
}

/// Every visit as a measurement row, with robot and node ids checked against the scene.
fn measurements(rec: &Recording, nodes: usize) -> Result<Vec<MeasurementRow>> {
    let scene = &rec.scene;
    if scene.step_period_ns == 0 {
        bail!("its scene has step_period_ns = 0: steps cannot be turned into times");
    }
    let period_s = scene.step_period_ns as f64 / 1e9;
    let mut out = Vec::new();
    for frame in &rec.frames {
        for v in &frame.visits {
            let k = out.len();
            if v.robot >= scene.robots {
                bail!(
                    "visit {k} (step {}) is by robot {}, the scene has {} robots",
                    frame.step,
                    v.robot,
                    scene.robots
                );
            }
            if v.node as usize >= nodes {
                bail!(
                    "visit {k} (step {}) is at node {}, the map `{}` has nodes 0..{nodes}",
                    frame.step,
                    v.node,
                    scene.map
                );
            }
            if !v.value.is_finite() {
                bail!("visit {k} (step {}) has a non-finite value", frame.step);
            }
            out.push(MeasurementRow {
                t_s: frame.step as f64 * period_s,
                step: Some(frame.step),
                robot: v.robot,
                node: v.node as usize,
                value: v.value,
                samples: None,
                window_start_s: None,
                window_end_s: None,
                pose_var: None,
                line: k as u64 + 2,
            });
        }
    }
    Ok(out)
}
