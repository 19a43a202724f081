//! `swarmrank calibrate`: the mis-ordering → σ table and the paper's Figure 2.

use anyhow::{Context, Result};
use rayon::prelude::*;
use std::path::PathBuf;
use swarmrank_agent::rng::{Stream, rng_for};
use swarmrank_sim_world::field::{Calibration, MisorderDefinition, PAPER_LEVELS};

use crate::figures::calibration_plot::draw_calibration;
use crate::run::setup::{CALIBRATION_DRAWS, CALIBRATION_SEED};

#[derive(clap::Args, Debug)]
pub struct CalibrateArgs {
    /// Number of nodes (default: the node count of --map).
    #[arg(long)]
    pub nodes: Option<usize>,
    /// Map whose node count is used.
    #[arg(long, default_value = "cumberland")]
    pub map: String,
    /// α of the Beta(α, β) the node values are drawn from.
    #[arg(long, default_value_t = 5.0)]
    pub alpha: f64,
    /// β of the Beta(α, β) the node values are drawn from.
    #[arg(long, default_value_t = 5.0)]
    pub beta: f64,
    /// Monte Carlo field draws.
    #[arg(long, default_value_t = CALIBRATION_DRAWS)]
    pub draws: usize,
    /// `bayes-error` (Φ(−|Δ|/2σ), default) or `reading-swap` (Φ(−|Δ|/(σ√2))).
    #[arg(long, default_value = "bayes-error")]
    pub definition: String,
    /// Directory for calibration.png and calibration.csv.
    #[arg(long, default_value = "out/calibration")]
    pub out: PathBuf,
}

pub fn run(args: CalibrateArgs) -> Result<()> {
    let definition = match args.definition.as_str() {
        "bayes-error" => MisorderDefinition::BayesError,
        "reading-swap" => MisorderDefinition::ReadingSwap,
        other => anyhow::bail!("--definition: expected bayes-error or reading-swap, got `{other}`"),
    };
    let nodes = match args.nodes {
        Some(n) => n,
        // A map's fields are capped as a run caps them (the printout says the size used).
        None => swarmrank_agent::map::files::resolve(&args.map)?
            .graph
            .node_count()
            .min(crate::run::setup::CALIBRATION_MAX_FIELD_NODES),
    };
    let mut rng = rng_for(CALIBRATION_SEED, Stream::Calibration);
    let cal = Calibration::new(
        nodes, args.alpha, args.beta, args.draws, definition, &mut rng,
    )?;
    // Levels and curve points are independent: spread them over the cores.
    let table = PAPER_LEVELS
        .par_iter()
        .map(|&p| cal.sigma_for(p).map(|s| (p, s)))
        .collect::<Result<Vec<_>, _>>()?;
    println!(
        "mis-ordering calibration: {nodes} nodes, Beta({}, {}), {} fields, {:?}",
        args.alpha, args.beta, args.draws, definition
    );
    println!("{:>12} {:>10}", "mis-order %", "sigma");
    for (p, s) in &table {
        println!("{:>12.0} {:>10.5}", p * 100.0, s);
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let max_sigma = table.last().map_or(1.0, |t| t.1) * 1.5;
    // Each point averages over every pair of every Monte Carlo field (1.6 M erfc calls at the
    // defaults), so the curve is drawn from 80 points.
    let sigmas: Vec<f64> = (0..=80).map(|i| max_sigma * f64::from(i) / 80.0).collect();
    let curve: Vec<(f64, f64)> = sigmas
        .par_iter()
        .map(|&s| (s, cal.misorder_at(s)))
        .collect();
    let png = args.out.join("calibration.png");
    draw_calibration(&png, &curve, &table)?;
    let csv_path = args.out.join("calibration.csv");
    let mut w = csv::Writer::from_path(&csv_path)
        .with_context(|| format!("creating {}", csv_path.display()))?;
    w.write_record(["misorder", "sigma"])?;
    for (p, s) in &table {
        w.write_record([p.to_string(), s.to_string()])?;
    }
    w.flush()?;
    println!("wrote {} and {}", png.display(), csv_path.display());
    Ok(())
}
