//! The configuration of one swarm run.
//!
//! Every field has a default so that an empty file (or no file) is the paper's default
//! condition: cumberland, 8 agents, SEBS, 10 000 steps. Unknown keys are refused rather than
//! ignored: a typo in an experiment file must not silently run the default condition.

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use std::path::Path;
use swarmrank_agent::estimate::FieldNames;
pub use swarmrank_agent::estimate::{
    Attribution, EstimatorSettings, FusionMode, GbpIterations, KappaSetting, MeasurementPrecision,
    RobustName,
};
use swarmrank_sim_world::channel::CommsConfig;
use swarmrank_sim_world::faults::{FaultPlan, FaultSpec};
pub use swarmrank_sim_world::pose_error::PoseErrorParams;
use swarmrank_sim_world::world_core::DEFAULT_SETTLE_MAX_STEPS;

/// The automatic anti-entropy period in steps (an agent arrives every ~10–30 steps on
/// cumberland, so this is a digest every few arrivals).
pub const AUTO_ANTI_ENTROPY_EVERY: u64 = 50;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Embedded map name or a path to a `.graph` file / map folder.
    pub map: String,
    pub agents: usize,
    /// Patrol strategy: cgg, sebs, rand, cr.
    pub patrol: String,
    pub seed: u64,
    /// Step limit.
    pub steps: u64,
    /// Grid cell size in metres (`None`: the grid world's documented default).
    pub cell_size: Option<f64>,
    pub start: StartPlacement,
    pub noise: NoiseSpec,
    pub field: FieldConfig,
    pub estimators: EstimatorConfig,
    pub consensus: ConsensusConfig,
    /// The channel between agents (default: the paper's global, lossless, next-step channel).
    pub comms: CommsConfig,
    /// SEBS's G2 threshold in steps of idleness per step of edge cost; `None` = automatic.
    pub sebs_g2: Option<f64>,
    /// Write a trace row every this many steps (positions of all agents).
    pub trace_every: u64,
    /// The fault plan (`[[faults]]`, or `--fault` flags): kills, restarts, pauses,
    /// partitions, channel and sensor changes at given steps, or drawn from the seed.
    /// Left out of the serialised config when empty, so plans without faults keep their
    /// run identity.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<FaultSpec>,
    /// After the patrol, at most this many settle steps (robots stay put; messages and
    /// anti-entropy go on until every surviving table holds every measurement; 0: none).
    /// Changes no figure of the run, only the ledger check, so it is left out of the
    /// serialised config at its default (run identities stay).
    #[serde(skip_serializing_if = "is_default_settle")]
    pub settle_max_steps: u64,
    /// The robots' localisation error (`[pose]`: `sigma_m`, `tau_steps`; default none). Left
    /// out of the serialised config at its default, so runs without it keep their identity.
    #[serde(skip_serializing_if = "PoseErrorParams::is_default")]
    pub pose: PoseErrorParams,
}

fn is_default_settle(v: &u64) -> bool {
    *v == DEFAULT_SETTLE_MAX_STEPS
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            map: "cumberland".into(),
            agents: 8,
            patrol: "sebs".into(),
            seed: 1,
            steps: 10_000,
            cell_size: None,
            start: StartPlacement::Auto,
            noise: NoiseSpec::default(),
            field: FieldConfig::default(),
            estimators: EstimatorConfig::default(),
            consensus: ConsensusConfig::default(),
            comms: CommsConfig::default(),
            sebs_g2: None,
            trace_every: 1,
            faults: Vec::new(),
            settle_max_steps: DEFAULT_SETTLE_MAX_STEPS,
            pose: PoseErrorParams::default(),
        }
    }
}

/// Where robots start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StartPlacement {
    /// CGG: evenly along the walk; other strategies: patrolling_sim's `initial_poses.txt` when
    /// it has the map and team size, else spread over the graph.
    Auto,
    /// Evenly spread (along the CGG walk, or by farthest-point sampling of nodes).
    Even,
    /// patrolling_sim's `initial_poses.txt` (error if the table has no entry).
    Poses,
}

/// Sensor noise, as a mis-ordering level (calibrated to σ) or σ directly.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// Fraction of node pairs mis-ordered by noise, 0 ≤ misorder < 0.5.
    pub misorder: Option<f64>,
    /// Standard deviation of the additive Gaussian noise (severity units).
    pub sigma: Option<f64>,
}

impl Default for NoiseSpec {
    fn default() -> Self {
        NoiseSpec {
            misorder: Some(0.35),
            sigma: None,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FieldConfig {
    pub alpha: f64,
    pub beta: f64,
    /// Signal centre in metres; `None` draws it from the seed.
    #[serde(deserialize_with = "centre_xy")]
    pub centre: Option<[f64; 2]>,
}

/// `[x, y]` exactly (a plain array would take the first two of three numbers silently).
fn centre_xy<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<[f64; 2]>, D::Error> {
    let v: Option<Vec<f64>> = Option::deserialize(d)?;
    match v.as_deref() {
        None => Ok(None),
        Some(&[x, y]) if x.is_finite() && y.is_finite() => Ok(Some([x, y])),
        Some(other) => Err(serde::de::Error::custom(format!(
            "expected [x, y] in metres (two finite numbers), got {other:?}"
        ))),
    }
}

impl Default for FieldConfig {
    fn default() -> Self {
        FieldConfig {
            alpha: 5.0,
            beta: 5.0,
            centre: None,
        }
    }
}

/// Named groups of settings (`--preset`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Preset {
    /// The paper's literal model: κ = 1 fixed, plain Gaussian factors.
    Paper,
}

impl Preset {
    pub fn apply(self, e: &mut EstimatorConfig) {
        match self {
            Preset::Paper => {
                e.smoothness_kappa = KappaSetting::Fixed(1.0);
                e.robust = RobustName::None;
            }
        }
    }
}

/// `[estimators]`: the agent crate's estimator settings, their one home
/// ([`swarmrank_agent::estimate::settings`]).
pub type EstimatorConfig = EstimatorSettings;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConsensusConfig {
    /// Across-agent standard deviation below which a node counts as agreed (severity units).
    pub epsilon: f64,
    /// Consensus must hold for this many consecutive steps.
    pub hold: u64,
    /// End the run once every estimator has reached consensus.
    pub stop_at_consensus: bool,
    /// Metrics time series every this many steps (0 = off).
    pub series_every: u64,
    /// k of the top-k precision.
    pub top_k: usize,
    /// When the figures of runs.csv are taken: at each estimator's consensus (the paper), or at
    /// the end of the run for every estimator (equal-time comparison).
    pub evaluate_at: EvaluateAt,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum EvaluateAt {
    #[default]
    Consensus,
    End,
}

impl Default for ConsensusConfig {
    fn default() -> Self {
        ConsensusConfig {
            epsilon: 0.01,
            hold: 1,
            stop_at_consensus: true,
            series_every: 100,
            top_k: 5,
            evaluate_at: EvaluateAt::Consensus,
        }
    }
}

impl RunConfig {
    /// Reads a TOML file; errors name the file and, from the TOML parser, line and key.
    pub fn from_toml_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config file {}", path.display()))?;
        Self::from_toml_str(&text).with_context(|| format!("in config file {}", path.display()))
    }

    pub fn from_toml_str(text: &str) -> Result<Self> {
        let cfg: RunConfig = toml::from_str(text).map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(cfg)
    }

    /// Refuses out-of-range values before anything starts; the message names the field.
    pub fn validate(&self) -> Result<()> {
        if self.agents == 0 {
            bail!("`agents` must be at least 1");
        }
        if self.agents > u16::MAX as usize {
            bail!(
                "`agents` = {} is more than the wire protocol can address",
                self.agents
            );
        }
        if self.steps == 0 {
            bail!("`steps` must be at least 1");
        }
        if let Some(c) = self.cell_size
            && !(c.is_finite() && c > 0.0)
        {
            bail!("`cell_size` must be a positive number of metres, got {c}");
        }
        match (self.noise.misorder, self.noise.sigma) {
            (Some(_), Some(_)) => bail!("give either `noise.misorder` or `noise.sigma`, not both"),
            (None, None) => bail!("give `noise.misorder` or `noise.sigma`"),
            (Some(m), None) if !(0.0..0.5).contains(&m) => {
                bail!("`noise.misorder` must be a fraction in [0, 0.5), got {m} (0.35 means 35 %)")
            }
            (None, Some(s)) if !(s.is_finite() && s >= 0.0) => {
                bail!("`noise.sigma` must be ≥ 0, got {s}")
            }
            _ => {}
        }
        if !(self.field.alpha > 0.0 && self.field.beta > 0.0) {
            bail!("`field.alpha` and `field.beta` must be positive");
        }
        self.pose.validate()?;
        self.estimators
            .validate(
                FieldNames::Table("estimators"),
                self.pose.sigma_m > 0.0,
                false,
            )
            .map_err(|e| anyhow::anyhow!(e))?;
        let eps = self.consensus.epsilon;
        if !(eps.is_finite() && eps > 0.0) {
            bail!("`consensus.epsilon` must be a finite positive number, got {eps}");
        }
        if self.consensus.top_k == 0 {
            bail!("`consensus.top_k` must be at least 1");
        }
        self.comms
            .validate(self.agents)
            .map_err(|e| anyhow::anyhow!(e))?;
        if self.trace_every == 0 {
            bail!("`trace_every` must be at least 1");
        }
        if let Some(g) = self.sebs_g2
            && !(g.is_finite() && g > 0.0)
        {
            bail!("`sebs_g2` must be positive, got {g}");
        }
        self.fault_plan()?;
        Ok(())
    }

    /// The resolved fault plan (random families drawn from the seed); errors name the entry.
    pub fn fault_plan(&self) -> Result<FaultPlan> {
        FaultPlan::resolve(&self.faults, self.agents, self.steps, self.seed)
            .map_err(|e| anyhow::anyhow!("in `[[faults]]` (or --fault): {e}"))
    }

    /// The anti-entropy period the agents use (see `estimators.anti_entropy_every`).
    pub fn anti_entropy_period(&self) -> u64 {
        match self.estimators.anti_entropy_every {
            Some(p) => p,
            None if self.comms.is_ideal() && self.faults.is_empty() => 0,
            None => AUTO_ANTI_ENTROPY_EVERY,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_file_is_the_default() {
        assert_eq!(RunConfig::from_toml_str("").unwrap(), RunConfig::default());
        RunConfig::default().validate().unwrap();
    }

    #[test]
    fn nested_tables_and_named_values_parse() {
        let cfg = RunConfig::from_toml_str(
            "map = \"grid\"\nagents = 4\n[noise]\nsigma = 0.1\n[estimators]\ngbp_iterations = \"until-converged\"\nmeasurement_precision = 1.0\n",
        )
        .unwrap();
        assert_eq!(cfg.map, "grid");
        assert_eq!(cfg.noise.sigma, Some(0.1));
        assert_eq!(cfg.noise.misorder, None);
        assert_eq!(cfg.estimators.gbp_iterations, GbpIterations::UntilConverged);
        assert_eq!(
            cfg.estimators.measurement_precision,
            MeasurementPrecision::Constant(1.0)
        );
    }

    #[test]
    fn unknown_key_names_line_and_key() {
        let err = RunConfig::from_toml_str("agents = 8\nagnets = 3\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("agnets"), "{err}");
        assert!(err.contains("line 2"), "{err}");
    }

    #[test]
    fn wrong_type_names_the_field() {
        let err = RunConfig::from_toml_str("[consensus]\nepsilon = \"small\"\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("epsilon"), "{err}");
    }

    #[test]
    fn out_of_range_values_are_refused() {
        let mut c = RunConfig::default();
        c.noise.misorder = Some(0.5);
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("noise.misorder")
        );
        let mut c = RunConfig::default();
        c.estimators.damping = 1.0;
        assert!(c.validate().unwrap_err().to_string().contains("damping"));
        let c = RunConfig {
            agents: 0,
            ..RunConfig::default()
        };
        assert!(c.validate().is_err());
    }
}
