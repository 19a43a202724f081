//! Runs an experiment's conditions × seeds on a rayon pool.
//!
//! Determinism: every run is a pure function of (condition, seed), and results are written to
//! one part file per run and collected in condition/seed order, so the outputs are identical
//! whatever the number of threads. Resumable: a run whose part file exists is not run again;
//! part files are written to a temporary name and renamed, so a killed sweep never leaves a
//! half-written part that would be mistaken for a finished run.

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use super::experiment::{Condition, Experiment};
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

fn part_path(parts: &Path, key: &str) -> PathBuf {
    parts.join(format!("{key}.csv"))
}

/// The run's fusion figures, written before its part (so a part implies its fusion file).
fn fusion_part_path(parts: &Path, key: &str) -> PathBuf {
    parts.join(format!("{key}.fusion.csv"))
}

/// σ per (map, mis-ordering level), calibrated once for the whole sweep.
fn calibrate(conditions: &[Condition]) -> Result<BTreeMap<(String, u64, u64, u64), f64>> {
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

pub fn run_sweep(exp: &Experiment, opts: &SweepOptions) -> Result<SweepOutcome> {
    let parts = opts.out.join("parts");
    std::fs::create_dir_all(&parts).with_context(|| format!("creating {}", parts.display()))?;
    let conditions = exp.conditions();
    let sigmas = calibrate(&conditions)?;
    let jobs: Vec<(usize, u64)> = (0..conditions.len())
        .flat_map(|c| exp.seeds().map(move |s| (c, s)))
        .collect();
    let pending: Vec<(usize, u64)> = jobs
        .iter()
        .copied()
        .filter(|&(c, s)| !part_path(&parts, &conditions[c].key(s)).exists())
        .collect();
    let skipped = jobs.len() - pending.len();
    let bar = if std::io::stderr().is_terminal() {
        let b = ProgressBar::new(pending.len() as u64);
        b.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} runs {elapsed_precise} eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b
    } else {
        ProgressBar::hidden()
    };
    let pool = {
        let mut b = rayon::ThreadPoolBuilder::new();
        if let Some(j) = opts.jobs {
            b = b.num_threads(j.max(1));
        }
        b.build().context("starting the worker pool")?
    };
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
            let report = swarm.run_to_end(&mut NoTrace, |_| {})?;
            let rows = runs_rows(&cfg, &setup, &report);
            let fusion_path = fusion_part_path(&parts, &key);
            let fusion_tmp = fusion_path.with_extension("csv.tmp");
            FusionColumns::of(&cfg, Some(&report.fusion)).write(&fusion_tmp)?;
            std::fs::rename(&fusion_tmp, &fusion_path)
                .with_context(|| format!("saving {}", fusion_path.display()))?;
            let final_path = part_path(&parts, &key);
            let tmp = final_path.with_extension("csv.tmp");
            write_runs_csv(&tmp, &rows)?;
            std::fs::rename(&tmp, &final_path)
                .with_context(|| format!("saving {}", final_path.display()))?;
            bar.inc(1);
            Ok(())
        })
    })?;
    bar.finish_and_clear();
    let mut rows = Vec::new();
    for &(c, s) in &jobs {
        let p = part_path(&parts, &conditions[c].key(s));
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
        let fusion = FusionColumns::read(&fusion_part_path(&parts, &key))?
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
    write_whole(&opts.out.join("runs.csv"), |p| {
        write_sweep_runs_csv(p, &rows)
    })?;
    Ok(SweepOutcome {
        rows,
        ran: pending.len(),
        skipped,
    })
}
