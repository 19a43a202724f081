//! Runs an experiment's conditions × seeds on a rayon pool: all of them, or one shard's
//! (`--shard K/N`: every N-th of the same enumeration, [`jobs`]), and collects the part files
//! into `runs.csv` (for a whole sweep, or for the merge of its shards).
//!
//! Determinism: every run is a pure function of (condition, seed), and results are written to
//! one part file per run and collected in condition/seed order, so the outputs are identical
//! whatever the number of threads. Resumable: a run whose part file exists is not run again;
//! part files are written to a temporary name and renamed, so a killed sweep never leaves a
//! half-written part that would be mistaken for a finished run.

use anyhow::{Context, Result, bail};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::experiment::{Condition, Experiment};
use super::progress::SweepProgress;
use super::shard::Shard;
use super::shard_manifest::{ShardManifest, experiment_sha256};
use super::sweep_row::{
    ChannelColumns, FusionColumns, PoseColumns, ScenarioColumn, SweepRow, write_sweep_runs_csv,
};
use crate::output::{RunsRow, runs_rows, write_runs_csv, write_whole};
use crate::run::setup::{resolve_with_sigma, sigma_for_misorder};
use crate::run::{NoTrace, Swarm};

pub struct SweepOptions {
    pub out: PathBuf,
    /// Worker threads (`None`: rayon's default, one per core).
    pub jobs: Option<usize>,
}

pub struct SweepOutcome {
    /// Every run × estimator, in condition and seed order.
    pub rows: Vec<SweepRow>,
    pub ran: usize,
    pub skipped: usize,
}

/// The run's fusion figures, written before its part (so a part implies its fusion file).
pub fn fusion_part_path(parts: &Path, key: &str) -> PathBuf {
    parts.join(format!("{key}.fusion.csv"))
}

/// σ per (map, mis-ordering level), calibrated once for the whole sweep.
/// σ per (map, mis-ordering, α, β bits): the calibration of the conditions that need one.
type Sigmas = BTreeMap<(String, u64, u64, u64), f64>;

fn calibrate<'a>(conditions: impl IntoIterator<Item = &'a Condition>) -> Result<Sigmas> {
    let mut out = BTreeMap::new();
    let mut nodes: BTreeMap<String, usize> = BTreeMap::new();
    for c in conditions {
        let cfg = &c.config;
        let Some(m) = cfg.noise.misorder else {
            continue;
        };
        if cfg.noise.sigma.is_some() {
            continue;
        }
        let n = match nodes.get(&cfg.map) {
            Some(&n) => n,
            None => {
                let n = swarmrank_agent::map::files::resolve(&cfg.map)
                    .with_context(|| format!("loading map `{}`", cfg.map))?
                    .graph
                    .node_count();
                nodes.insert(cfg.map.clone(), n);
                n
            }
        };
        let key = (
            cfg.map.clone(),
            m.to_bits(),
            cfg.field.alpha.to_bits(),
            cfg.field.beta.to_bits(),
        );
        if let std::collections::btree_map::Entry::Vacant(e) = out.entry(key) {
            e.insert(sigma_for_misorder(n, cfg.field.alpha, cfg.field.beta, m)?);
        }
    }
    Ok(out)
}

/// The sweep's fixed enumeration: (condition index, seed) for every condition in the
/// experiment's order, seeds in order within each. Outputs are collected in this order, shards
/// take every N-th item of it, and the merge checks shards against it.
pub fn jobs(exp: &Experiment, conditions: usize) -> Vec<(usize, u64)> {
    (0..conditions)
        .flat_map(|c| exp.seeds().map(move |s| (c, s)))
        .collect()
}

/// The part file names (condition-seed keys) of `jobs`, in order.
pub fn job_keys(conditions: &[Condition], jobs: &[(usize, u64)]) -> Vec<String> {
    jobs.iter().map(|&(c, s)| conditions[c].key(s)).collect()
}

/// The folder of part files in a sweep's (or shard's) output folder.
pub fn parts_dir(out: &Path) -> PathBuf {
    out.join("parts")
}

/// The part file of `key` in a parts folder.
pub fn part_path(parts: &Path, key: &str) -> PathBuf {
    parts.join(format!("{key}.csv"))
}

/// What a shard run did.
pub struct ShardOutcome {
    /// Condition-seeds the shard holds.
    pub runs: usize,
    pub ran: usize,
    pub skipped: usize,
}

/// Runs shard `shard` of the sweep into `opts.out` (its parts, then `shard.json`; see
/// [`super::shard_manifest`]). Resumable like the whole sweep. `text` is the experiment file's
/// text, which names the experiment in the manifest.
pub fn run_shard(
    exp: &Experiment,
    text: &str,
    shard: Shard,
    opts: &SweepOptions,
) -> Result<ShardOutcome> {
    let conditions = exp.conditions();
    let all = jobs(exp, conditions.len());
    if shard.count > all.len() {
        bail!(
            "--shard {shard}: experiment `{}` has {} condition-seeds, so at most {} shards",
            exp.name,
            all.len(),
            all.len()
        );
    }
    if let Some(held) = ShardManifest::read(&opts.out)?
        && (held.experiment_sha256 != experiment_sha256(text) || held.shard() != shard)
    {
        bail!(
            "{} holds shard {} of experiment `{}` (sha256 {}), not shard {shard} of `{}`; \
             choose another --out",
            opts.out.display(),
            held.shard(),
            held.experiment,
            held.experiment_sha256,
            exp.name
        );
    }
    let mine = shard.select(&all);
    let (ran, skipped) = run_parts(&conditions, &mine, &parts_dir(&opts.out), opts.jobs)?;
    ShardManifest::new(&exp.name, text, shard, job_keys(&conditions, &mine)).write(&opts.out)?;
    Ok(ShardOutcome {
        runs: mine.len(),
        ran,
        skipped,
    })
}

pub fn run_sweep(exp: &Experiment, opts: &SweepOptions) -> Result<SweepOutcome> {
    let conditions = exp.conditions();
    let jobs = jobs(exp, conditions.len());
    let parts = parts_dir(&opts.out);
    let (ran, skipped) = run_parts(&conditions, &jobs, &parts, opts.jobs)?;
    let rows = collect(&conditions, &jobs, &parts, &opts.out)?;
    Ok(SweepOutcome { rows, ran, skipped })
}

/// Runs those of `jobs` whose part file is not in `parts` yet; returns (ran, skipped).
pub fn run_parts(
    conditions: &[Condition],
    jobs: &[(usize, u64)],
    parts: &Path,
    threads: Option<usize>,
) -> Result<(usize, usize)> {
    std::fs::create_dir_all(parts).with_context(|| format!("creating {}", parts.display()))?;
    let pending: Vec<(usize, u64)> = jobs
        .iter()
        .copied()
        .filter(|&(c, s)| !part_path(parts, &conditions[c].key(s)).exists())
        .collect();
    let skipped = jobs.len() - pending.len();
    // σ for the conditions these jobs run only: a shard need not calibrate the others'. The
    // jobs are a subsequence of the enumeration, so a condition's jobs are adjacent.
    let mut used: Vec<usize> = jobs.iter().map(|&(c, _)| c).collect();
    used.dedup();
    let sigmas = calibrate(used.iter().map(|&c| &conditions[c]))?;
    let note = match skipped {
        0 => String::new(),
        n => format!("{n} done before (resumed)"),
    };
    let pool = {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(j) = threads {
            b = b.num_threads(j.max(1));
        }
        b.build().context("starting the worker pool")?
    };
    let planned: Vec<u64> = pending
        .iter()
        .map(|&(c, _)| conditions[c].config.steps)
        .collect();
    let progress = SweepProgress::new(&planned, pool.current_num_threads(), note);
    std::thread::scope(|scope| {
        scope.spawn(|| progress.tick());
        // Ends the ticker however the runs end (an error, a panic): the scope joins it.
        let _end = progress.end_on_drop();
        run_pending(&pool, &pending, conditions, &sigmas, parts, &progress)
    })?;
    Ok((pending.len(), skipped))
}

/// Runs `pending` on `pool`, each run's part file written whole.
fn run_pending(
    pool: &rayon::ThreadPool,
    pending: &[(usize, u64)],
    conditions: &[Condition],
    sigmas: &Sigmas,
    parts: &Path,
    progress: &SweepProgress,
) -> Result<()> {
    pool.install(|| {
        pending.par_iter().try_for_each(|&(c, seed)| -> Result<()> {
            let cond = &conditions[c];
            let mut cfg = cond.config.clone();
            cfg.seed = seed;
            let sigma = cfg
                .noise
                .misorder
                .filter(|_| cfg.noise.sigma.is_none())
                .and_then(|m| {
                    sigmas.get(&(
                        cfg.map.clone(),
                        m.to_bits(),
                        cfg.field.alpha.to_bits(),
                        cfg.field.beta.to_bits(),
                    ))
                })
                .copied();
            let key = cond.key(seed);
            let resolved = resolve_with_sigma(&cfg, sigma).with_context(|| format!("run {key}"))?;
            let setup = resolved.summary();
            let mut swarm = Swarm::new(resolved)?;
            progress.started();
            let report = swarm.run_to_end(&mut NoTrace, |s| progress.at_step(s.step()))?;
            progress.finished(cfg.steps, report.steps_run);
            let rows = runs_rows(&cfg, &setup, &report);
            let fusion_path = fusion_part_path(parts, &key);
            let fusion_tmp = fusion_path.with_extension("csv.tmp");
            FusionColumns::of(&cfg, Some(&report.fusion)).write(&fusion_tmp)?;
            std::fs::rename(&fusion_tmp, &fusion_path)
                .with_context(|| format!("saving {}", fusion_path.display()))?;
            let final_path = part_path(parts, &key);
            let tmp = final_path.with_extension("csv.tmp");
            write_runs_csv(&tmp, &rows)?;
            std::fs::rename(&tmp, &final_path)
                .with_context(|| format!("saving {}", final_path.display()))?;
            Ok(())
        })
    })
}

/// Reads the part files of `jobs` from `parts` in order into the sweep's rows and writes
/// `out/runs.csv` (whole). The one place a sweep's `runs.csv` is made, sharded or not.
pub fn collect(
    conditions: &[Condition],
    jobs: &[(usize, u64)],
    parts: &Path,
    out: &Path,
) -> Result<Vec<SweepRow>> {
    let mut rows = Vec::new();
    for &(c, s) in jobs {
        let p = part_path(parts, &conditions[c].key(s));
        let channel = ChannelColumns::of(&conditions[c].config);
        let pose = PoseColumns::of(&conditions[c].config);
        let scenario = ScenarioColumn {
            scenario: conditions[c]
                .label
                .iter()
                .find(|(axis, _)| axis == "scenario")
                .map(|(_, v)| v.clone())
                .unwrap_or_default(),
        };
        let key = conditions[c].key(s);
        let fusion = FusionColumns::read(&fusion_part_path(parts, &key))?
            .unwrap_or_else(|| FusionColumns::of(&conditions[c].config, None));
        let mut r =
            csv::Reader::from_path(&p).with_context(|| format!("reading {}", p.display()))?;
        for (i, row) in r.deserialize::<RunsRow>().enumerate() {
            rows.push(SweepRow {
                run: row.with_context(|| format!("{} line {}", p.display(), i + 2))?,
                channel,
                pose: pose.clone(),
                scenario: scenario.clone(),
                fusion: fusion.clone(),
            });
        }
    }
    write_whole(&out.join("runs.csv"), |p| write_sweep_runs_csv(p, &rows))?;
    Ok(rows)
}
