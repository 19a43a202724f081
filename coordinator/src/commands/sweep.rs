//! `swarmrank sweep EXPERIMENT.toml`: the paper's experiment (or any other grid) in parallel.

use anyhow::Result;
use std::path::PathBuf;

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

pub fn run(args: SweepArgs) -> Result<()> {
    let exp = Experiment::from_file(&args.experiment)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(&exp.name));
    let started = std::time::Instant::now();
    let outcome = run_sweep(
        &exp,
        &SweepOptions {
            out: out.clone(),
            jobs: args.jobs,
        },
    )?;
    let summary = summarise(&outcome.rows);
    write_summary_csv(&out.join("summary.csv"), &summary)?;
    draw_figure3(&out.join("figure3.png"), &summary, !args.no_exact)?;
    println!(
        "{}: {} runs done, {} already there, {:.1} s wall; wrote runs.csv, summary.csv, figure3.png in {}",
        exp.name,
        outcome.ran,
        outcome.skipped,
        started.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}
