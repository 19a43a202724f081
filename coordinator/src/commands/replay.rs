//! `swarmrank replay TRIAL...`: the three estimators and the exact solve replayed on recorded
//! trials against a survey's ground truth (or on a run's MCAP recording against the
//! simulation's truth, [`crate::replay::recording`]), with `replay.csv`, `replay_series.csv` and the
//! Figure-5-style `replay.png` (definitions in [`crate::replay`]). Also the hidden
//! `swarmrank synth-trial`, which writes a synthetic trial folder for tests and demos.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use swarmrank_agent::map::files;
use swarmrank_hardware::trial::{TrialReader, read_ground_truth};
use swarmrank_record::ValueUnit;

use crate::config::{Attribution, EstimatorSettings, GbpIterations, KappaSetting};
use crate::replay::synthetic::{DEFAULT_POSE_TAU_S, SynthParams, generate};
use crate::replay::{ReplayParams, TrialReplay, output, recording, replay_trial};
use swarmrank_agent::estimate::FieldNames;
use swarmrank_agent::estimate::settings::DEFAULT_DAMPING;

#[derive(clap::Args, Debug, Clone)]
pub struct ReplayArgs {
    /// Trial folders (with trial.toml), folders of per-rover trial folders (merged), or MCAP
    /// recordings of `swarmrank run|launch --mcap` (a `.mcap` file, or any file).
    #[arg(required = true)]
    pub trials: Vec<PathBuf>,
    /// Ground truth: CSV `node,rssi_dbm[,std,samples]` (mean RSSI per node from a survey).
    /// Default: each trial's own ground_truth.csv. For a simulated run's recording it is not
    /// used: its scene holds the simulation's truth, the field its measurements were drawn
    /// from, which a survey can only estimate. A rover's recording (RSSI in dBm, no truth)
    /// needs it.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Output folder for replay.csv, replay_series.csv and replay.png.
    #[arg(long, default_value = "out/replay")]
    pub out: PathBuf,
    /// Patrol map (embedded name or path); default: each trial's `map` in trial.toml. A
    /// recording always uses its scene's map (its node ids are that map's).
    #[arg(long)]
    pub map: Option<String>,
    /// κ in w = κ / d (d in m), in dBm⁻²·m: `auto` (the default: learned with σ as the
    /// measurements arrive, as an agent learns it), a number, or `variogram` (estimated from
    /// each trial's final data, i.e. hindsight). A fixed κ = 1 in dBm² is a much stronger prior
    /// than the paper's κ = 1 on [0, 1] severities.
    #[arg(long, default_value = "auto")]
    pub smoothness_kappa: KappaSetting,
    /// Measurement σ in dB (precision 1/σ²); default: each trial's pooled std of repeat
    /// visits of one node by one robot (1 if there are none).
    #[arg(long)]
    pub measurement_sigma: Option<f64>,
    /// GBP iterations after each measurement, or `until-converged`.
    #[arg(long, default_value_t = GbpIterations::default())]
    pub gbp_iterations: GbpIterations,
    /// GBP message damping in [0, 1): the share of a message's previous value kept at each
    /// update (0: none).
    #[arg(long, default_value_t = DEFAULT_DAMPING)]
    pub damping: f64,
    /// k of the top-k precision.
    #[arg(long, default_value_t = 5)]
    pub top_k: usize,
    /// Convergence: Spearman ρ within this of its final value from then on.
    #[arg(long, default_value_t = 0.05)]
    pub convergence_band: f64,
    /// Skip the PNG.
    #[arg(long)]
    pub no_figure: bool,
    /// How readings recorded with a pose variance (`pose_var_m2`) enter the model:
    /// pose-aware (default), naive, or joint (every reading's pose offset a variable of the
    /// model, tied along its robot's trajectory; writes offsets.csv).
    #[arg(long, default_value = "pose-aware")]
    pub attribution: Attribution,
    /// Correlation time (s) of the rovers' localisation error: the AR(1) that ties a robot's
    /// consecutive pose offsets under `--attribution joint` (default: the synthetic trials').
    #[arg(long, default_value_t = DEFAULT_POSE_TAU_S)]
    pub pose_tau_s: f64,
    /// Replay a trial whose recorder never finished (trial.toml without `[counts]`: a rover
    /// stopped mid-trial) from what it flushed; refused otherwise.
    #[arg(long)]
    pub allow_unfinished: bool,
}

impl ReplayArgs {
    /// Defaults for `trials` (as clap would fill them).
    pub fn new(trials: Vec<PathBuf>, out: PathBuf) -> Self {
        ReplayArgs {
            trials,
            truth: None,
            out,
            map: None,
            smoothness_kappa: KappaSetting::Auto,
            measurement_sigma: None,
            gbp_iterations: GbpIterations::default(),
            damping: DEFAULT_DAMPING,
            top_k: 5,
            convergence_band: 0.05,
            no_figure: false,
            attribution: Attribution::default(),
            pose_tau_s: DEFAULT_POSE_TAU_S,
            allow_unfinished: false,
        }
    }

    /// The estimator settings these flags give.
    pub fn estimators(&self) -> EstimatorSettings {
        EstimatorSettings {
            smoothness_kappa: self.smoothness_kappa,
            damping: self.damping,
            gbp_iterations: self.gbp_iterations,
            attribution: self.attribution,
            ..EstimatorSettings::default()
        }
    }

    fn params(&self) -> ReplayParams {
        ReplayParams {
            estimators: self.estimators(),
            sigma: self.measurement_sigma,
            top_k: self.top_k,
            band: self.convergence_band,
            pose_tau_s: self.pose_tau_s,
        }
    }

    /// Refuses bad flags and a trial given twice before anything is read.
    fn validate(&self) -> Result<()> {
        self.estimators()
            .validate(FieldNames::Flags, false, true)
            .map_err(|e| anyhow::anyhow!(e))?;
        if !(self.pose_tau_s.is_finite() && self.pose_tau_s > 0.0) {
            bail!(
                "--pose-tau-s must be a finite number of seconds > 0, got {}",
                self.pose_tau_s
            );
        }
        let mut seen = std::collections::BTreeMap::new();
        for t in &self.trials {
            let key = std::fs::canonicalize(t).unwrap_or_else(|_| t.clone());
            if let Some(first) = seen.insert(key, t) {
                bail!(
                    "trial {} is given twice (also as {}): its measurements would count twice",
                    t.display(),
                    first.display()
                );
            }
        }
        Ok(())
    }
}

/// Replays one trial folder or recording.
fn replay_one(path: &Path, args: &ReplayArgs) -> Result<TrialReplay> {
    if recording::is_recording(path) {
        replay_recording(path, args)
    } else {
        replay_folder(path, args)
    }
}

/// Replays a run's MCAP recording against its scene's truth.
fn replay_recording(path: &Path, args: &ReplayArgs) -> Result<TrialReplay> {
    let rec = recording::load_recording(path)?;
    if !rec.finished {
        if !args.allow_unfinished {
            bail!(
                "{}: the recording has no run.json (the run stopped before it finished), so it \
                 holds only what was written; pass --allow-unfinished to replay it anyway",
                path.display()
            );
        }
        tracing::warn!("{}: replaying an unfinished recording", path.display());
    }
    if let Some(map) = args.map.as_deref().filter(|m| *m != rec.bundle.name) {
        tracing::warn!(
            "{}: --map {map} ignored: the recording's node ids are of its map `{}`",
            path.display(),
            rec.bundle.name
        );
    }
    let truth = recording_truth(path, &rec, args)?;
    let mut r = replay_trial(
        &rec.name,
        &rec.bundle.graph,
        &rec.measurements,
        &truth,
        &args.params(),
    )?;
    r.unit = rec.unit;
    Ok(r)
}

/// A recording's ground truth: the simulation's own (its scene's), or for a rover's
/// recording, which has none, the survey `--truth` (RSSI in dBm, as its values are).
fn recording_truth(
    path: &Path,
    rec: &recording::RecordedTrial,
    args: &ReplayArgs,
) -> Result<Vec<f64>> {
    match (&rec.truth, &args.truth) {
        (Some(truth), given) => {
            if given.is_some() {
                tracing::warn!(
                    "{}: --truth ignored: the recording holds the simulation's own truth",
                    path.display()
                );
            }
            Ok(truth.clone())
        }
        (None, Some(survey)) => {
            if rec.unit != ValueUnit::Dbm {
                bail!(
                    "{}: its values are {} but a survey (--truth) is RSSI in dBm",
                    path.display(),
                    rec.unit.label()
                );
            }
            Ok(read_ground_truth(survey, rec.bundle.graph.node_count())?.rssi_dbm)
        }
        (None, None) => bail!(
            "{}: the recording has no ground truth (a rover's: its values are RSSI in {}); \
             give --truth FILE (node,rssi_dbm per node from a survey)",
            path.display(),
            rec.unit.label()
        ),
    }
}

/// Replays one trial folder.
fn replay_folder(dir: &Path, args: &ReplayArgs) -> Result<TrialReplay> {
    let meta = TrialReader::read_meta_any(dir)?;
    let map_name = args.map.clone().unwrap_or(meta.map.clone());
    let bundle = files::resolve(&map_name)
        .with_context(|| format!("{}: loading map `{map_name}`", dir.display()))?;
    let graph = &bundle.graph;
    let trial = TrialReader::new()
        .node_count(graph.node_count())
        .measurements_only(true)
        .load_any(dir)?;
    if let Some(first) = trial.unfinished.first() {
        if !args.allow_unfinished {
            bail!(
                "{}: the recording never finished (its trial.toml has no [counts]: the rover \
                 stopped mid-trial), so its files hold only what was flushed; pass \
                 --allow-unfinished to replay them anyway",
                first.display()
            );
        }
        tracing::warn!(
            "{}: replaying {} unfinished recording(s) from what they flushed",
            dir.display(),
            trial.unfinished.len()
        );
    }
    let truth_path = match (&args.truth, trial.ground_truth_path()) {
        (Some(p), _) => p.clone(),
        (None, Some(p)) => p,
        (None, None) => bail!(
            "{}: no ground truth; give --truth FILE (node,rssi_dbm per node from a survey)",
            dir.display()
        ),
    };
    let truth = read_ground_truth(&truth_path, graph.node_count())?;
    replay_trial(
        &trial.name(),
        graph,
        &trial.measurements,
        &truth.rssi_dbm,
        &args.params(),
    )
}

/// Replays every trial and writes the outputs; returns the replays.
pub fn replay(args: &ReplayArgs) -> Result<Vec<TrialReplay>> {
    args.validate()?;
    let mut replays = Vec::with_capacity(args.trials.len());
    for dir in &args.trials {
        replays
            .push(replay_one(dir, args).with_context(|| format!("replaying {}", dir.display()))?);
    }
    let mut names = std::collections::BTreeSet::new();
    for r in &mut replays {
        // Keep trial names unique in the outputs.
        let base = r.trial.clone();
        let mut k = 2;
        while !names.insert(r.trial.clone()) {
            r.trial = format!("{base}#{k}");
            k += 1;
        }
    }
    let unit = replays.first().map_or(ValueUnit::Dbm, |r| r.unit);
    if let Some(other) = replays.iter().find(|r| r.unit != unit) {
        bail!(
            "{} is in {} and {} in {}: one replay compares trials of one unit",
            replays[0].trial,
            unit.label(),
            other.trial,
            other.unit.label()
        );
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    output::write_replay_csv(&args.out.join("replay.csv"), &replays, args.top_k)?;
    output::write_series_csv(&args.out.join("replay_series.csv"), &replays)?;
    if replays.iter().any(|r| !r.offsets.is_empty()) {
        output::write_offsets_csv(&args.out.join("offsets.csv"), &replays)?;
    }
    if !args.no_figure {
        let kappa = match args.smoothness_kappa {
            KappaSetting::Fixed(k) => format!("κ = {k}"),
            KappaSetting::Variogram => "κ: variogram per trial".into(),
            KappaSetting::Auto => "κ, σ: learned online".into(),
        };
        let footer = format!(
            "{} trial(s); {kappa}; GBP iterations {}; convergence band {}",
            replays.len(),
            args.gbp_iterations.label(),
            args.convergence_band
        );
        output::draw_replay_figure(&args.out.join("replay.png"), &replays, &footer)?;
    }
    Ok(replays)
}

fn fmt(v: Option<f64>, prec: usize) -> String {
    v.map_or("–".into(), |x| format!("{x:.prec$}"))
}

pub fn run(args: ReplayArgs) -> Result<()> {
    let replays = replay(&args)?;
    for r in &replays {
        println!(
            "{}: {} measurements ({}) from {} robot(s), σ = {:.3} {}, κ = {}{}",
            r.trial,
            r.measurements,
            r.unit.label(),
            r.robots,
            r.sigma,
            r.unit.difference(),
            r.kappa,
            r.kappa_edges
                .map_or(String::new(), |e| format!(" (variogram, {e} edges)"))
        );
        if r.gbp_cap_hits > 0 {
            eprintln!(
                "warning: {}: until-converged GBP stopped at its iteration cap after {} measurement(s)",
                r.trial, r.gbp_cap_hits
            );
        }
        let mse = format!("MSE {}", r.unit.squared());
        println!(
            "  {:<9} {:>10} {:>9} {:>9} {:>7} {:>14} {:>6}",
            "estimator", mse, "spearman", "kendall", "top-k", "convergence s", "known"
        );
        for e in &r.estimators {
            println!(
                "  {:<9} {:>10} {:>9} {:>9} {:>7} {:>14} {:>6}",
                e.name,
                fmt(e.last.mse, 3),
                fmt(e.last.spearman, 3),
                fmt(e.last.kendall_tau_b, 3),
                fmt(e.last.top_k_precision, 2),
                fmt(e.convergence_s, 1),
                format!("{}/{}", e.last.known, e.last.known + e.last.unknown),
            );
        }
    }
    eprintln!("wrote {}", args.out.join("replay.csv").display());
    Ok(())
}

#[derive(clap::Args, Debug, Clone)]
pub struct SynthTrialArgs {
    /// Folder to create (must not hold a trial yet).
    #[arg(long)]
    pub out: PathBuf,
    /// Patrol map (embedded name or path).
    #[arg(long, default_value = "lobby")]
    pub map: String,
    /// Number of simulated rovers.
    #[arg(long, default_value_t = 4)]
    pub robots: u32,
    /// Seed of the field, the patrol and the readings.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Length of the trial in seconds.
    #[arg(long, default_value_t = 600.0)]
    pub duration_s: f64,
    /// One folder per robot (rover-K/), as real rovers record.
    #[arg(long)]
    pub per_rover: bool,
    /// Per-axis std (m) of each rover's localisation error: it reads RSSI where it really is
    /// and reports its believed pose (with this variance) to the arrival detector.
    #[arg(long, default_value_t = 0.0)]
    pub pose_sigma_m: f64,
    /// Correlation time of the localisation error, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub pose_tau_s: f64,
}

pub fn run_synth(args: SynthTrialArgs) -> Result<()> {
    let p = SynthParams {
        map: args.map,
        robots: args.robots,
        seed: args.seed,
        duration_s: args.duration_s,
        per_rover: args.per_rover,
        pose_sigma_m: args.pose_sigma_m,
        pose_tau_s: args.pose_tau_s,
        ..SynthParams::default()
    };
    let o = generate(&args.out, &p)?;
    println!(
        "{}: {} readings, {} measurements, ground_truth.csv with {} nodes",
        o.dir.display(),
        o.readings,
        o.measurements,
        o.truth.len()
    );
    Ok(())
}
