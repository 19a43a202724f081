//! The settings a command-line flag or a sweep axis may set on top of a run config, in one
//! list: each [`Override`] says what it changes ([`Override::apply`]) and how a sweep
//! condition is labelled by it ([`Override::label`]). `swarmrank run|launch` turn their flags
//! into overrides, `swarmrank sweep` its axes; neither knows a rule of its own (such as "a
//! mis-ordering level clears σ").

use swarmrank_sim_world::faults::FaultSpec;

use super::run_config::{
    Attribution, FusionMode, GbpIterations, KappaSetting, MeasurementPrecision, RobustName,
    RunConfig, StartPlacement,
};

/// One setting and its value. Variants are named after the TOML key they set.
#[derive(Debug, Clone, PartialEq)]
pub enum Override {
    /// A named fault set added to the config's own (a sweep's `[scenarios]` entry).
    Scenario(String, Vec<FaultSpec>),
    Map(String),
    Patrol(String),
    Agents(usize),
    /// `noise.misorder` (clears `noise.sigma`: one noise level at a time).
    Misorder(f64),
    /// `noise.sigma` (clears `noise.misorder`).
    Sigma(f64),
    SmoothnessKappa(KappaSetting),
    Robust(RobustName),
    Fusion(FusionMode),
    GbpIterations(GbpIterations),
    /// `consensus.epsilon`.
    Epsilon(f64),
    MeasurementPrecision(MeasurementPrecision),
    /// `pose.sigma_m`.
    PoseSigmaM(f64),
    Attribution(Attribution),
    /// `comms.loss`.
    Loss(f64),
    /// `comms.range_m` (`None`: global).
    Range(Option<f64>),
    Seed(u64),
    Steps(u64),
    CellSize(f64),
    Start(StartPlacement),
    RobustThreshold(f64),
    /// `pose.tau_steps`.
    PoseTauSteps(f64),
    /// `consensus.stop_at_consensus`.
    StopAtConsensus(bool),
    SettleMaxSteps(u64),
}

impl Override {
    /// Sets the value on `c`.
    pub fn apply(&self, c: &mut RunConfig) {
        let e = &mut c.estimators;
        match self {
            Override::Scenario(_, faults) => c.faults.extend(faults.iter().cloned()),
            Override::Map(v) => c.map = v.clone(),
            Override::Patrol(v) => c.patrol = v.clone(),
            Override::Agents(v) => c.agents = *v,
            Override::Misorder(v) => {
                c.noise.misorder = Some(*v);
                c.noise.sigma = None;
            }
            Override::Sigma(v) => {
                c.noise.sigma = Some(*v);
                c.noise.misorder = None;
            }
            Override::SmoothnessKappa(v) => e.smoothness_kappa = *v,
            Override::Robust(v) => e.robust = *v,
            Override::Fusion(v) => e.fusion = *v,
            Override::GbpIterations(v) => e.gbp_iterations = *v,
            Override::Epsilon(v) => c.consensus.epsilon = *v,
            Override::MeasurementPrecision(v) => e.measurement_precision = *v,
            Override::PoseSigmaM(v) => c.pose.sigma_m = *v,
            Override::Attribution(v) => e.attribution = *v,
            Override::Loss(v) => c.comms.loss = *v,
            Override::Range(v) => c.comms.range_m = *v,
            Override::Seed(v) => c.seed = *v,
            Override::Steps(v) => c.steps = *v,
            Override::CellSize(v) => c.cell_size = Some(*v),
            Override::Start(v) => c.start = *v,
            Override::RobustThreshold(v) => e.robust_threshold = *v,
            Override::PoseTauSteps(v) => c.pose.tau_steps = *v,
            Override::StopAtConsensus(v) => c.consensus.stop_at_consensus = *v,
            Override::SettleMaxSteps(v) => c.settle_max_steps = *v,
        }
    }

    /// The condition label a sweep gives this value: its name in runs.csv and result keys
    /// (`kappa=450`, `precision=inverse-variance`) and the value as written there.
    pub fn label(&self) -> (&'static str, String) {
        let num = |v: f64| v.to_string();
        match self {
            Override::Scenario(name, _) => ("scenario", name.clone()),
            Override::Map(v) => ("map", v.clone()),
            Override::Patrol(v) => ("patrol", v.clone()),
            Override::Agents(v) => ("agents", v.to_string()),
            Override::Misorder(v) => ("misorder", num(*v)),
            Override::Sigma(v) => ("sigma", num(*v)),
            Override::SmoothnessKappa(v) => ("kappa", v.label()),
            Override::Robust(v) => ("robust", v.as_str().to_owned()),
            Override::Fusion(v) => ("fusion", v.as_str().to_owned()),
            Override::GbpIterations(v) => ("gbp_iterations", v.label()),
            Override::Epsilon(v) => ("epsilon", num(*v)),
            Override::MeasurementPrecision(v) => ("precision", v.label()),
            Override::PoseSigmaM(v) => ("pose_sigma_m", num(*v)),
            Override::Attribution(v) => ("attribution", v.as_str().to_owned()),
            Override::Loss(v) => ("loss", num(*v)),
            Override::Range(v) => ("range", v.map_or_else(|| "global".to_owned(), num)),
            Override::Seed(v) => ("seed", v.to_string()),
            Override::Steps(v) => ("steps", v.to_string()),
            Override::CellSize(v) => ("cell_size", num(*v)),
            Override::Start(v) => ("start", format!("{v:?}").to_ascii_lowercase()),
            Override::RobustThreshold(v) => ("robust_threshold", num(*v)),
            Override::PoseTauSteps(v) => ("pose_tau_steps", num(*v)),
            Override::StopAtConsensus(v) => ("stop_at_consensus", v.to_string()),
            Override::SettleMaxSteps(v) => ("settle_max_steps", v.to_string()),
        }
    }
}

/// `c` with every override applied in order.
pub fn apply_all(c: &mut RunConfig, overrides: &[Override]) {
    for o in overrides {
        o.apply(c);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_noise_level_clears_the_other() {
        let mut c = RunConfig::default();
        apply_all(&mut c, &[Override::Sigma(0.1)]);
        assert_eq!((c.noise.misorder, c.noise.sigma), (None, Some(0.1)));
        apply_all(&mut c, &[Override::Misorder(0.2)]);
        assert_eq!((c.noise.misorder, c.noise.sigma), (Some(0.2), None));
    }

    #[test]
    fn labels_are_the_sweep_columns() {
        assert_eq!(
            Override::SmoothnessKappa(KappaSetting::Fixed(450.0)).label(),
            ("kappa", "450".to_owned())
        );
        assert_eq!(Override::Range(None).label(), ("range", "global".into()));
        assert_eq!(
            Override::MeasurementPrecision(MeasurementPrecision::InverseVariance).label(),
            ("precision", "inverse-variance".into())
        );
    }
}
