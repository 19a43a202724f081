//! What each agent learned about its model, as the run report shows it: κ and σ over time
//! (`calibration.csv`, run.json's `calibration`) and each live agent's final model
//! (run.json's `models`), plus the per-agent view the exact oracle solves.
//!
//! The in-process swarm builds [`AgentModelView`]s from its agents, the launcher from their
//! telemetry; everything downstream is the same code.

use serde::Serialize;
use swarmrank_agent::estimate::GbpParams;
use swarmrank_agent::machine::Agent;
use swarmrank_protocol::frames::Telemetry;

/// One live agent's model at one step.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentModelView {
    pub agent: usize,
    /// The parameters its GBP solves with (κ learned or fixed).
    pub params: GbpParams,
    pub sigma: f64,
    /// Its model's unary factors `(P, S)`: the exact solve of these with `params` is the
    /// oracle of its GBP.
    pub unaries: Vec<(f64, f64)>,
    /// Each robot's reliability as this agent sees it (empty without a robust kernel).
    pub reliability: Vec<f64>,
}

impl AgentModelView {
    pub fn of_agent(agent: usize, a: &Agent) -> Self {
        let fit = a.fit();
        AgentModelView {
            agent,
            params: fit.params(),
            sigma: a.sigma(),
            unaries: a.model_unaries(),
            reliability: fit.reported_reliability().to_vec(),
        }
    }

    /// From telemetry; `base` gives the parameters telemetry does not carry (damping, edge
    /// model), which every agent of a run shares.
    pub fn of_telemetry(agent: usize, t: &Telemetry, base: GbpParams) -> Self {
        AgentModelView {
            agent,
            params: GbpParams {
                kappa: t.kappa,
                ..base
            },
            sigma: t.sigma,
            unaries: t.unaries.clone(),
            reliability: t.reliability.clone(),
        }
    }

    /// The least reliable robot and its reliability, if a robust kernel runs.
    fn least_reliable(&self) -> Option<(usize, f64)> {
        self.reliability
            .iter()
            .copied()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }
}

/// One agent's κ and σ at one series step.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CalibrationPoint {
    pub step: u64,
    pub agent: usize,
    pub kappa: f64,
    pub sigma: f64,
    /// With a robust kernel: the robot this agent trusts least, and how much.
    pub least_reliable: Option<usize>,
    pub min_reliability: Option<f64>,
}

impl CalibrationPoint {
    pub fn new(step: u64, m: &AgentModelView) -> Self {
        let least = m.least_reliable();
        CalibrationPoint {
            step,
            agent: m.agent,
            kappa: m.params.kappa,
            sigma: m.sigma,
            least_reliable: least.map(|l| l.0),
            min_reliability: least.map(|l| l.1),
        }
    }
}

/// One live agent's model at the end, for run.json.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct AgentModel {
    pub agent: usize,
    pub kappa: f64,
    pub sigma: f64,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub reliability: Vec<f64>,
}

impl From<&AgentModelView> for AgentModel {
    fn from(m: &AgentModelView) -> Self {
        AgentModel {
            agent: m.agent,
            kappa: m.params.kappa,
            sigma: m.sigma,
            reliability: m.reliability.clone(),
        }
    }
}
