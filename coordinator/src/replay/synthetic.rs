//! Synthetic trials: a trial folder as the rovers would record it, made from a patrol map, the
//! simulated RSSI field of `swarmrank-sim-world` and a simple patrol, so `swarmrank replay` is
//! tested without hardware (`swarmrank synth-trial`, hidden).
//!
//! * Every robot follows the shared CGG walk (`swarmrank_agent::patrol::CggWalk`) from its own
//!   evenly spread start, driving in a straight line from node to node at `speed_mps` and
//!   parking `park_s` at each walk node.
//! * The RSSI receiver of each robot (fading, wobble, receiver error, 1 dB quantisation,
//!   sensitivity cut) is sampled at `rssi_hz` at the robot's position; poses go out at
//!   `pose_hz`.
//! * Readings and poses go through the bridge's own [`ArrivalDetector`] and
//!   [`TrialRecorder`](swarmrank_hardware::trial::TrialRecorder), so arrivals and measurements are made exactly as on a rover.
//! * `ground_truth.csv` is the field's noiseless mean at each node (path loss + shadowing):
//!   the survey a real trial would need.
//!
//! * With `pose_sigma_m > 0` each robot has a localisation error (sim-world's AR(1) pose
//!   error, time constant `pose_tau_s`): it drives its path by its believed pose, so RSSI is
//!   sampled at the believed position minus the error, and the arrival detector gets the
//!   believed pose with variance `pose_sigma_m²` (as AMCL's covariance would give it).
//!
//!   The true errors (believed minus true position) go to `pose_errors.csv` (robot, t_ms,
//!   ex_m, ey_m at every pose tick), the simulation's truth a joint model's offsets are
//!   scored against; a rover's trial has no such file.
//!
//! Deterministic for a seed: the field uses `Stream::RssiField`, each robot's receiver its
//! `Stream::RssiReceiver`, its pose error `Stream::PoseError`; the motion has no randomness.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::Serialize;
use swarmrank_agent::map::{PatrolGraph, files};
use swarmrank_agent::patrol::CggWalk;
use swarmrank_hardware::bridge::{ArrivalDetector, ArrivalParams};
use swarmrank_hardware::trial::{
    FolderRecorder, GroundTruth, RecorderOptions, RssiOrigin, TrialMeta, create_trial_folder,
    files as trial_files, write_ground_truth,
};
use swarmrank_sim_world::field::{RssiField, RssiFieldParams, RssiReceiver};
use swarmrank_sim_world::pose_error::{PoseErrorParams, PoseErrors};

/// Generator settings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SynthParams {
    pub map: String,
    pub robots: u32,
    pub seed: u64,
    pub duration_s: f64,
    pub speed_mps: f64,
    pub park_s: f64,
    pub rssi_hz: f64,
    pub pose_hz: f64,
    pub arrival: ArrivalParams,
    pub field: RssiFieldParams,
    /// One folder per robot (`rover-K/`, as real rovers record) instead of one folder.
    pub per_rover: bool,
    /// Wall clock of `t_s = 0` written to `trial.toml`.
    pub start_unix_ms: u64,
    /// Per-axis std (m) of the localisation error (0: none).
    #[serde(skip_serializing_if = "is_zero")]
    pub pose_sigma_m: f64,
    /// Its correlation time, seconds.
    #[serde(skip_serializing_if = "is_default_tau")]
    pub pose_tau_s: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}
fn is_default_tau(v: &f64) -> bool {
    *v == DEFAULT_POSE_TAU_S
}

/// Correlation time of the localisation error when not given, seconds.
pub const DEFAULT_POSE_TAU_S: f64 = 10.0;

/// The true pose errors of a synthetic trial with a pose error (see the module header).
pub const POSE_ERRORS: &str = "pose_errors.csv";

impl Default for SynthParams {
    fn default() -> Self {
        SynthParams {
            map: "lobby".into(),
            robots: 4,
            seed: 1,
            duration_s: 600.0,
            speed_mps: 0.3,
            park_s: 2.0,
            rssi_hz: 20.0,
            pose_hz: 10.0,
            arrival: ArrivalParams {
                radius_m: 0.5,
                dwell_ms: 2000,
                leave_margin_m: 0.2,
            },
            field: RssiFieldParams::default(),
            per_rover: false,
            start_unix_ms: 1_700_000_000_000,
            pose_sigma_m: 0.0,
            pose_tau_s: DEFAULT_POSE_TAU_S,
        }
    }
}

/// What was written.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthOutcome {
    pub dir: PathBuf,
    pub truth: Vec<f64>,
    pub measurements: u64,
    pub readings: u64,
}

#[derive(Debug, Clone, Copy)]
enum Phase {
    Parked { until_s: f64 },
    Moving { to: usize, travelled: f64 },
}

struct Rover {
    id: u32,
    /// Index into the walk's cycle of the node last reached.
    index: usize,
    pos: (f64, f64),
    phase: Phase,
    receiver: RssiReceiver,
    detector: ArrivalDetector,
}

fn xy(graph: &PatrolGraph, node: usize) -> (f64, f64) {
    let n = graph.node(node);
    (n.x, n.y)
}

/// Writes a synthetic trial into `dir` (which must not hold a trial yet).
pub fn generate(dir: &Path, p: &SynthParams) -> Result<SynthOutcome> {
    if p.robots == 0 {
        bail!("a synthetic trial needs at least one robot");
    }
    for (name, v) in [
        ("duration_s", p.duration_s),
        ("speed_mps", p.speed_mps),
        ("rssi_hz", p.rssi_hz),
        ("pose_hz", p.pose_hz),
    ] {
        if !(v.is_finite() && v > 0.0) {
            bail!("synthetic trial: {name} = {v} must be a finite number > 0");
        }
    }
    if !(p.park_s.is_finite() && p.park_s >= 0.0) {
        bail!("synthetic trial: park_s = {} must be >= 0", p.park_s);
    }
    let bundle = files::resolve(&p.map).with_context(|| format!("loading map `{}`", p.map))?;
    let graph = &bundle.graph;
    let field = RssiField::new(graph, &p.field, p.seed).context("building the RSSI field")?;
    let walk = CggWalk::build(graph).context("building the CGG walk")?;
    let cycle = walk.cycle().to_vec();

    // Ticks of the RSSI clock; poses every `pose_every` ticks.
    let tick_ms = (1000.0 / p.rssi_hz).round().max(1.0) as u64;
    let pose_every = ((1000.0 / p.pose_hz) / tick_ms as f64).round().max(1.0) as u64;
    let ticks = (p.duration_s * 1000.0 / tick_ms as f64).floor() as u64;
    let pose_params = PoseErrorParams {
        sigma_m: p.pose_sigma_m,
        tau_steps: p.pose_tau_s * 1000.0 / tick_ms as f64,
    };
    let mut pose_errors = PoseErrors::new(pose_params, p.seed, p.robots as usize)
        .context("synthetic trial: the pose error")?;
    let reported_var = (p.pose_sigma_m > 0.0).then_some(pose_params.variance());

    let mut rovers: Vec<Rover> = walk
        .start_positions(p.robots as usize)
        .into_iter()
        .enumerate()
        .map(|(k, (node, index))| {
            Ok(Rover {
                id: k as u32,
                index,
                pos: xy(graph, node),
                phase: Phase::Parked { until_s: p.park_s },
                receiver: field.receiver(p.seed, k as u32),
                detector: ArrivalDetector::new(graph, p.arrival)?,
            })
        })
        .collect::<Result<_>>()?;

    let meta_for = |robots: Vec<u32>| -> Result<TrialMeta> {
        let mut m = TrialMeta::new(p.map.clone(), robots, p.start_unix_ms)
            .with_generator(p)
            .context("describing the generator in trial.toml")?;
        m.name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        m.notes = format!(
            "synthetic trial: {} robots on a CGG walk of {:.1} m, RSSI field seed {}",
            p.robots,
            walk.length_m(),
            p.seed
        );
        Ok(m)
    };
    let opts = RecorderOptions::default();
    let mut recorders: Vec<FolderRecorder> = if p.per_rover {
        (0..p.robots)
            .map(|k| {
                let mut meta = meta_for(vec![k])?;
                meta.name = format!("rover-{k}");
                Ok(create_trial_folder(
                    &dir.join(format!("rover-{k}")),
                    meta,
                    opts,
                )?)
            })
            .collect::<Result<_>>()?
    } else {
        vec![create_trial_folder(
            dir,
            meta_for((0..p.robots).collect())?,
            opts,
        )?]
    };
    let rec_of = |k: u32| if p.per_rover { k as usize } else { 0 };

    let dt = tick_ms as f64 / 1000.0;
    let mut readings = 0u64;
    let mut true_errors = (p.pose_sigma_m > 0.0).then(|| String::from("robot,t_ms,ex_m,ey_m\n"));
    for tick in 0..=ticks {
        let t_ms = tick * tick_ms;
        let t_s = t_ms as f64 / 1000.0;
        if tick > 0 {
            pose_errors.step();
        }
        for r in &mut rovers {
            // Move.
            match r.phase {
                Phase::Parked { until_s } if t_s >= until_s && cycle.len() > 1 => {
                    r.phase = Phase::Moving {
                        to: (r.index + 1) % cycle.len(),
                        travelled: 0.0,
                    };
                }
                Phase::Moving { to, travelled } => {
                    let from = xy(graph, cycle[r.index]);
                    let goal = xy(graph, cycle[to]);
                    let len = (goal.0 - from.0).hypot(goal.1 - from.1);
                    let travelled = travelled + p.speed_mps * dt;
                    if travelled >= len {
                        r.pos = goal;
                        r.index = to;
                        r.phase = Phase::Parked {
                            until_s: t_s + p.park_s,
                        };
                    } else {
                        let f = travelled / len;
                        r.pos = (
                            from.0 + f * (goal.0 - from.0),
                            from.1 + f * (goal.1 - from.1),
                        );
                        r.phase = Phase::Moving { to, travelled };
                    }
                }
                Phase::Parked { .. } => {}
            }
            let rec = &mut recorders[rec_of(r.id)];
            // Sense, where the robot really is (its believed position minus its error).
            let [ex, ey] = pose_errors.error(r.id as usize);
            let (tx, ty) = (r.pos.0 - ex, r.pos.1 - ey);
            if let Some(dbm) = r.receiver.sample(&field, tx, ty, t_s) {
                readings += 1;
                rec.rssi(t_ms, r.id, f64::from(dbm), RssiOrigin::Sim)?;
                r.detector
                    .on_rssi(t_ms, i16::try_from(dbm).unwrap_or(i16::MIN));
            }
            if tick % pose_every == 0 {
                if let Some(out) = &mut true_errors {
                    out.push_str(&format!("{},{t_ms},{ex},{ey}\n", r.id));
                }
                let yaw = match r.phase {
                    Phase::Moving { to, .. } => {
                        let goal = xy(graph, cycle[to]);
                        (goal.1 - r.pos.1).atan2(goal.0 - r.pos.0)
                    }
                    Phase::Parked { .. } => f64::NAN,
                };
                let seen =
                    r.detector
                        .on_pose_with_variance(t_ms, r.pos.0, r.pos.1, yaw, reported_var);
                for obs in seen {
                    rec.observation(r.id, &obs)?;
                }
            }
        }
    }
    let mut measurements = 0;
    for rec in recorders {
        measurements += rec.counts().measurements;
        rec.finish()?;
    }
    if let Some(out) = true_errors {
        let path = dir.join(POSE_ERRORS);
        std::fs::write(&path, out).with_context(|| format!("writing {}", path.display()))?;
    }
    let truth = field.values().to_vec();
    write_ground_truth(
        &dir.join(trial_files::GROUND_TRUTH),
        &GroundTruth::from_means(truth.clone()),
    )?;
    Ok(SynthOutcome {
        dir: dir.to_owned(),
        truth,
        measurements,
        readings,
    })
}
