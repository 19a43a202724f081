//! `swarmrank sweep EXPERIMENT.toml`: the paper's experiment (or any other grid) in parallel.
//!
//! Figures follow the axes: Figure 3 (metrics against mis-ordering) unless the experiment
//! varies only the channel, and `comms-loss.png` / `comms-range.png` when `loss` / `range`
//! take more than one value.

use anyhow::Result;
use std::path::PathBuf;

use crate::config::EvaluateAt;
use crate::output::{lock_folder, write_whole};
use crate::sweep::axis_figure::{FigureAxis, draw_axis_figure};
use crate::sweep::summary::{draw_figure3, write_summary_csv};
use crate::sweep::{Experiment, SweepOptions, run_sweep, summarise};

#[derive(clap::Args, Debug)]
pub struct SweepArgs {
    /// Experiment file (see experiments/paper.toml).
    pub experiment: PathBuf,
    /// Output directory; runs already completed there are skipped (resume).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Leave the exact solve out of the figures.
    #[arg(long)]
    pub no_exact: bool,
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
    let exp = Experiment::from_file(&args.experiment)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(&exp.name));
    let started = std::time::Instant::now();
    // The folder is updated in place (each part whole; see `run_sweep`): one sweep at a time.
    let _lock = lock_folder(&out)?;
    let outcome = run_sweep(
        &exp,
        &SweepOptions {
            out: out.clone(),
            jobs: args.jobs,
        },
    )?;
    let summary = summarise(&outcome.rows);
    write_whole(&out.join("summary.csv"), |p| write_summary_csv(p, &summary))?;
    let mut figures = Vec::new();
    let figure_axes = FigureAxis::varying(&summary);
    let noise_axis = exp.axes.misorder.len().max(exp.axes.sigma.len());
    if figure_axes.is_empty() || noise_axis > 1 {
        write_whole(&out.join("figure3.png"), |p| {
            draw_figure3(p, &summary, !args.no_exact)
        })?;
        figures.push("figure3.png");
    }
    let note = evaluation_note(&exp);
    for axis in figure_axes {
        write_whole(&out.join(axis.file_name()), |p| {
            draw_axis_figure(p, &summary, axis, !args.no_exact, &note)
        })?;
        figures.push(axis.file_name());
    }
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
