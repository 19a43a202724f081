//! `swarmrank estimate`: the three estimators and the exact solve on recorded measurements —
//! how a user analyses a real trial.
//!
//! All measurements go into one statistics table (one row per robot, as the swarm would hold
//! once every message arrived), in file order (by step when given). GBP replays them one at a
//! time with the chosen schedule, like an agent that heard every measurement. The loop is
//! [`crate::replay::EstimatorSet`], shared with `swarmrank replay`.

use anyhow::{Context, Result};
use std::path::PathBuf;
use swarmrank_agent::estimate::settings::DEFAULT_DAMPING;
use swarmrank_agent::estimate::{Estimate, FieldNames, GbpParams};
use swarmrank_agent::map::files;

use crate::config::{EstimatorSettings, GbpIterations, KappaSetting};
use crate::measurements::{pooled_sigma, read_measurements};
use crate::replay::{EstimatorSet, hindsight_variogram, replay_fit, resolve_sigma};

#[derive(clap::Args, Debug)]
pub struct EstimateArgs {
    /// Embedded map name or path to a .graph file / map folder.
    #[arg(long)]
    pub map: String,
    /// CSV with columns robot, node, value (and optionally step).
    #[arg(long)]
    pub measurements: PathBuf,
    /// κ in w = κ / d (d in m): `auto` (the default: learned with σ as the measurements are
    /// added, as an agent learns it), a number, or `variogram` (from the final data).
    #[arg(long, default_value = "auto")]
    pub smoothness_kappa: KappaSetting,
    /// Sensor noise σ giving each measurement precision 1/σ²; default: the pooled std of repeat
    /// measurements of one node by one robot (1 if there are none).
    #[arg(long)]
    pub measurement_sigma: Option<f64>,
    /// GBP iterations after each measurement, or `until-converged`.
    #[arg(long, default_value_t = GbpIterations::default())]
    pub gbp_iterations: GbpIterations,
    /// GBP message damping in [0, 1): the share of a message's previous value kept at each
    /// update (0: none).
    #[arg(long, default_value_t = DEFAULT_DAMPING)]
    pub damping: f64,
}

impl EstimateArgs {
    /// The estimator settings these flags give (readings attributed as every command's
    /// default does).
    pub fn estimators(&self) -> EstimatorSettings {
        EstimatorSettings {
            smoothness_kappa: self.smoothness_kappa,
            damping: self.damping,
            gbp_iterations: self.gbp_iterations,
            ..EstimatorSettings::default()
        }
    }
}

/// The per-node table `estimate` prints.
pub struct EstimateTable {
    /// σ and κ the model ended with (learned ones with `auto`).
    pub sigma: f64,
    pub kappa: f64,
    /// Variogram estimate of κ from the same data (a suggestion for --smoothness-kappa).
    pub kappa_variogram: Option<f64>,
    pub columns: [Vec<Estimate>; 4],
}

pub fn estimate(args: &EstimateArgs) -> Result<EstimateTable> {
    let settings = args.estimators();
    settings
        .validate(FieldNames::Flags, false, true)
        .map_err(|e| anyhow::anyhow!(e))?;
    if args.measurement_sigma.is_some() {
        // Before any work: the flag's σ is refused as itself, not as the file's.
        resolve_sigma(args.measurement_sigma, None)?;
    }
    let bundle =
        files::resolve(&args.map).with_context(|| format!("loading map `{}`", args.map))?;
    let graph = &bundle.graph;
    let ms = read_measurements(&args.measurements, graph.node_count())?;
    let sigma = resolve_sigma(args.measurement_sigma, pooled_sigma(&ms))
        .with_context(|| format!("{}", args.measurements.display()))?;
    let robots = ms.iter().map(|m| m.robot + 1).max().unwrap_or(1);
    let hindsight = match args.smoothness_kappa {
        KappaSetting::Variogram => hindsight_variogram(graph, robots, &ms, sigma)?
            .ok_or_else(|| {
                anyhow::anyhow!(
                    "{}: κ cannot be estimated by the variogram (no edge with both ends measured, \
                     or the data vary no more than σ explains); give --smoothness-kappa a number",
                    args.measurements.display()
                )
            })?
            .kappa,
        _ => 0.0,
    };
    let (kappa, fit) = replay_fit(&settings, hindsight);
    let params = GbpParams {
        kappa,
        ..settings.gbp_params()
    };
    let mut set = EstimatorSet::new(graph, robots, params, fit, args.gbp_iterations, sigma)?;
    for m in &ms {
        set.add(m.robot, m.node, m.reading())?;
    }
    let kappa_variogram =
        swarmrank_agent::estimate::variogram_kappa(graph, &set.model_unaries()).map(|k| k.kappa);
    Ok(EstimateTable {
        sigma: set.sigma(),
        kappa: set.params().kappa,
        kappa_variogram,
        columns: set.current()?,
    })
}

/// Rank 1 = highest estimate; Unknown nodes get no rank; ties by node id.
pub fn ranks(est: &[Estimate]) -> Vec<Option<usize>> {
    let mut known: Vec<(usize, f64)> = est
        .iter()
        .enumerate()
        .filter_map(|(i, e)| Some((i, e.mean()?)))
        .collect();
    known.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let mut out = vec![None; est.len()];
    for (r, (i, _)) in known.into_iter().enumerate() {
        out[i] = Some(r + 1);
    }
    out
}

pub fn run(args: EstimateArgs) -> Result<()> {
    let t = estimate(&args)?;
    eprintln!(
        "measurement σ = {:.5} (precision {:.3})",
        t.sigma,
        1.0 / (t.sigma * t.sigma)
    );
    match t.kappa_variogram {
        Some(k) => eprintln!(
            "variogram κ̂ = {k:.1} (κ used: {:.1}, {:?}); try --smoothness-kappa {k:.0}",
            t.kappa, args.smoothness_kappa
        ),
        None => eprintln!("variogram κ̂: not estimable from these data"),
    }
    let ranks: Vec<Vec<Option<usize>>> = t.columns.iter().map(|c| ranks(c)).collect();
    let mut w = csv::Writer::from_writer(std::io::stdout());
    w.write_record([
        "node",
        "simple",
        "weighted",
        "gbp",
        "exact",
        "rank_simple",
        "rank_weighted",
        "rank_gbp",
        "rank_exact",
    ])?;
    let n = t.columns[0].len();
    for i in 0..n {
        let mut rec = vec![i.to_string()];
        rec.extend(
            t.columns
                .iter()
                .map(|c| c[i].mean().map_or(String::new(), |m| format!("{m}"))),
        );
        rec.extend(
            ranks
                .iter()
                .map(|r| r[i].map_or(String::new(), |r| r.to_string())),
        );
        w.write_record(&rec)?;
    }
    w.flush()?;
    Ok(())
}
