//! `swarmrank sweep EXPERIMENT.toml`: the paper's experiment (or any other grid) in parallel;
//! `--shard K/N` runs one shard of it, `--merge DIR...` joins the shards.
//!
//! Figures follow the axes: Figure 3 (metrics against mis-ordering) unless the experiment
//! varies only the channel, and `comms-loss.png` / `comms-range.png` when `loss` / `range`
//! take more than one value; when `fusion` varies, `fusion-modes.png` and `fusion-rule.csv`
//! (where mode gbp is at least as accurate as the replica). `--fusion-rule DIR` re-checks
//! that rule from a finished sweep's summary.csv.

use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

use crate::config::EvaluateAt;
use crate::output::{lock_folder, write_whole};
use crate::sweep::axis_figure::{FigureAxis, draw_axis_figure};
use crate::sweep::merge::read_shards;
use crate::sweep::shard_manifest::MANIFEST_FILE;
use crate::sweep::summary::{draw_figure3, write_summary_csv};
use crate::sweep::{
    Experiment, Shard, SweepOptions, SweepRow, merge_shards, run_shard, run_sweep, summarise,
};
use crate::sweep::{fusion_figure, fusion_rule};

#[derive(clap::Args, Debug)]
pub struct SweepArgs {
    /// Experiment file (see experiments/paper.toml); not with --merge.
    #[arg(
        required_unless_present_any = ["merge", "fusion_rule"],
        conflicts_with_all = ["merge", "fusion_rule"]
    )]
    pub experiment: Option<PathBuf>,
    /// Output directory; runs already completed there are skipped (resume). Default
    /// out/NAME (a shard: out/NAME-shard-K-of-N).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Leave the exact solve out of the figures.
    #[arg(long)]
    pub no_exact: bool,
    /// Run only shard K of N: every N-th condition-seed of the sweep's fixed order, starting
    /// with the K-th. K is 0-based (0 … N-1, as Slurm's SLURM_ARRAY_TASK_ID). Writes the
    /// shard's parts and shard.json, no summary: join the shards with --merge.
    #[arg(long, value_name = "K/N", conflicts_with = "merge")]
    pub shard: Option<Shard>,
    /// Join finished shard folders (one per shard, each exactly once) into the runs.csv,
    /// summary.csv and figures the unsharded sweep writes, at --out.
    #[arg(long, value_name = "DIR", num_args = 1..)]
    pub merge: Vec<PathBuf>,
    /// Re-check a finished sweep over fusion modes: print, from DIR/summary.csv, in which
    /// conditions mode gbp is at least as accurate as the replica (the rule of
    /// docs/fusion.md) and how many; runs nothing, writes nothing.
    #[arg(long, value_name = "DIR", conflicts_with = "merge")]
    pub fusion_rule: Option<PathBuf>,
}

/// When the figures were taken, for the channel figures' note.
fn evaluation_note(exp: &Experiment) -> String {
    let steps = exp.base.steps;
    match exp.base.consensus.evaluate_at {
        EvaluateAt::End => format!(
            "MSE and ρ at step {steps} for every estimator; consensus time of censored runs counted as {steps}."
        ),
        EvaluateAt::Consensus => {
            format!("MSE and ρ at each estimator's consensus (or step {steps} when censored).")
        }
    }
}

pub fn run(args: SweepArgs) -> Result<()> {
    let started = std::time::Instant::now();
    if let Some(dir) = &args.fusion_rule {
        return fusion_rule::report_folder(dir);
    }
    let Some(path) = &args.experiment else {
        return merge(&args, started);
    };
    let (exp, text) = Experiment::read(path)?;
    let out = args.out.clone().unwrap_or_else(|| {
        let name = args
            .shard
            .map_or_else(|| exp.name.clone(), |s| s.folder_name(&exp.name));
        PathBuf::from("out").join(name)
    });
    // The folder is updated in place (each part whole; see `run_sweep`): one sweep at a time.
    let _lock = lock_folder(&out)?;
    let opts = SweepOptions {
        out: out.clone(),
        jobs: args.jobs,
    };
    if let Some(shard) = args.shard {
        let o = run_shard(&exp, &text, shard, &opts)?;
        println!(
            "{} shard {shard}: {} of its {} runs done, {} already there, {:.1} s wall; wrote \
             parts/ and {MANIFEST_FILE} in {}; join the shards with `swarmrank sweep --merge DIR... --out DIR`",
            exp.name,
            o.ran,
            o.runs,
            o.skipped,
            started.elapsed().as_secs_f64(),
            out.display()
        );
        return Ok(());
    }
    let outcome = run_sweep(&exp, &opts)?;
    let figures = write_summary_and_figures(&exp, &out, &outcome.rows, !args.no_exact)?;
    println!(
        "{}: {} runs done, {} already there, {:.1} s wall; wrote runs.csv, summary.csv, {} in {}",
        exp.name,
        outcome.ran,
        outcome.skipped,
        started.elapsed().as_secs_f64(),
        figures.join(", "),
        out.display()
    );
    Ok(())
}

/// `--merge DIR...`: the shards' runs into one sweep folder (see [`crate::sweep::merge`]).
fn merge(args: &SweepArgs, started: std::time::Instant) -> Result<()> {
    let out = match &args.out {
        Some(o) => o.clone(),
        None => {
            let shards = read_shards(&args.merge)?;
            let name = shards.first().map(|s| s.manifest.experiment.clone());
            let name = name.context("no shard folders to merge")?;
            crate::sweep::experiment::check_name(&name)
                .context("the shards' manifest names the experiment")?;
            PathBuf::from("out").join(name)
        }
    };
    let _lock = lock_folder(&out)?;
    let (exp, outcome) = merge_shards(&args.merge, &out)?;
    let figures = write_summary_and_figures(&exp, &out, &outcome.rows, !args.no_exact)?;
    println!(
        "{}: merged {} shards ({} runs), {:.1} s wall; wrote runs.csv, summary.csv, {} in {}",
        exp.name,
        args.merge.len(),
        outcome.skipped,
        started.elapsed().as_secs_f64(),
        figures.join(", "),
        out.display()
    );
    Ok(())
}

/// `summary.csv` and the figures of a sweep's rows, each written whole; the file names of the
/// figures drawn. One writer for a whole sweep and a merge of shards.
fn write_summary_and_figures(
    exp: &Experiment,
    out: &Path,
    rows: &[SweepRow],
    include_exact: bool,
) -> Result<Vec<&'static str>> {
    let summary = summarise(rows);
    write_whole(&out.join("summary.csv"), |p| write_summary_csv(p, &summary))?;
    let mut figures = Vec::new();
    let figure_axes = FigureAxis::varying(&summary);
    let noise_axis = exp.axes.misorder.len().max(exp.axes.sigma.len());
    if figure_axes.is_empty() || noise_axis > 1 {
        write_whole(&out.join("figure3.png"), |p| {
            draw_figure3(p, &summary, include_exact)
        })?;
        figures.push("figure3.png");
    }
    let note = evaluation_note(exp);
    for axis in figure_axes {
        write_whole(&out.join(axis.file_name()), |p| {
            draw_axis_figure(p, &summary, axis, include_exact, &note)
        })?;
        figures.push(axis.file_name());
    }
    if fusion_figure::varies(&summary) {
        write_whole(&out.join(fusion_figure::FILE_NAME), |p| {
            fusion_figure::draw_fusion_figure(p, &summary, &note)
        })?;
        figures.push(fusion_figure::FILE_NAME);
        let verdicts = fusion_rule::judge(&summary);
        write_whole(&out.join(fusion_rule::FILE_NAME), |p| {
            let f =
                std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?;
            fusion_rule::write_rule_csv(std::io::BufWriter::new(f), &verdicts)
        })?;
        figures.push(fusion_rule::FILE_NAME);
        println!("{}", fusion_rule::count_line(&verdicts));
    }
    Ok(figures)
}
