//! What happens at one step: [`FaultAction`]s of a resolved plan, as written to `run.json`
//! and sent to the world process (postcard, so externally tagged — no `deserialize_any`).

use serde::{Deserialize, Serialize};

/// How a faulty sensor distorts a reading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorFault {
    /// The reading is this value, whatever the truth.
    Stuck(f64),
    /// The reading is the normal noisy reading plus this offset.
    Bias(f64),
    /// The reading is truth + factor · (the normal noise).
    NoiseFactor(f64),
    /// A share `rate` of the readings (drawn per reading) gets `± sigmas · σ` on top of the
    /// normal noisy reading (sign drawn too): multipath outliers. The world draws both from
    /// its own stream, so other readings' noise stays put.
    Outliers { rate: f64, sigmas: f64 },
}

impl SensorFault {
    /// The faulty reading, given the true value and the noise the healthy sensor would add
    /// (`σ·z`, already drawn: the fault never changes how many draws a reading takes).
    pub fn distort(self, truth: f64, noise: f64) -> f64 {
        match self {
            SensorFault::Stuck(v) => v,
            SensorFault::Bias(b) => truth + noise + b,
            SensorFault::NoiseFactor(f) => truth + f * noise,
            // The outlier offset is the world's to draw (see `World`); the rest is healthy.
            SensorFault::Outliers { .. } => truth + noise,
        }
    }
}

/// One change of the run's conditions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultAction {
    /// The agent process dies (state dropped); its robot stops where it is.
    Kill {
        agent: usize,
    },
    /// A killed agent comes back (replays its journal, re-syncs); its robot moves again.
    Restart {
        agent: usize,
    },
    /// The process is stopped (SIGSTOP); its robot keeps driving to its current target.
    Pause {
        agent: usize,
    },
    /// The process is continued (SIGCONT).
    Resume {
        agent: usize,
    },
    /// `groups` cannot hear each other (agents in no group hear nobody) until
    /// `PartitionHeal` with the same `id`.
    PartitionStart {
        id: u32,
        groups: Vec<Vec<usize>>,
    },
    PartitionHeal {
        id: u32,
    },
    /// The channel's loss probability from now on.
    SetLoss {
        loss: f64,
    },
    /// The channel's range in metres from now on (`None`: global).
    SetRange {
        range_m: Option<f64>,
    },
    /// The agent's sensor distorts its readings from now on.
    SensorFault {
        agent: usize,
        fault: SensorFault,
    },
    /// The agent's sensor is healthy again.
    SensorClear {
        agent: usize,
    },
}

impl FaultAction {
    /// The agent the action is about, for per-agent kinds.
    pub fn agent(&self) -> Option<usize> {
        match *self {
            FaultAction::Kill { agent }
            | FaultAction::Restart { agent }
            | FaultAction::Pause { agent }
            | FaultAction::Resume { agent }
            | FaultAction::SensorFault { agent, .. }
            | FaultAction::SensorClear { agent } => Some(agent),
            _ => None,
        }
    }
}

/// One action at one step, with the index of the `[[faults]]` entry it came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultEvent {
    pub step: u64,
    pub action: FaultAction,
    /// Index into the specs the plan was resolved from.
    pub spec: usize,
}

impl std::fmt::Display for SensorFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            SensorFault::Stuck(v) => write!(f, "stuck at {v}"),
            SensorFault::Bias(b) => write!(f, "biased by {b:+}"),
            SensorFault::NoiseFactor(k) => write!(f, "noise ×{k}"),
            SensorFault::Outliers { rate, sigmas } => {
                write!(f, "outliers at rate {rate} of ±{sigmas}σ")
            }
        }
    }
}

/// One line for people (the recording's log, the live view's fault timeline).
impl std::fmt::Display for FaultAction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FaultAction::Kill { agent } => write!(f, "kill agent {agent}"),
            FaultAction::Restart { agent } => write!(f, "restart agent {agent}"),
            FaultAction::Pause { agent } => write!(f, "pause agent {agent}"),
            FaultAction::Resume { agent } => write!(f, "resume agent {agent}"),
            FaultAction::PartitionStart { id, groups } => {
                write!(f, "partition {id} starts: {groups:?}")
            }
            FaultAction::PartitionHeal { id } => write!(f, "partition {id} heals"),
            FaultAction::SetLoss { loss } => write!(f, "loss set to {loss}"),
            FaultAction::SetRange { range_m: Some(r) } => write!(f, "range set to {r} m"),
            FaultAction::SetRange { range_m: None } => write!(f, "range set to global"),
            FaultAction::SensorFault { agent, fault } => {
                write!(f, "sensor of agent {agent} {fault}")
            }
            FaultAction::SensorClear { agent } => write!(f, "sensor of agent {agent} healthy"),
        }
    }
}

#[cfg(test)]
mod display_tests {
    use super::*;

    #[test]
    fn actions_read_as_sentences() {
        let kill = FaultAction::Kill { agent: 2 };
        assert_eq!(kill.to_string(), "kill agent 2");
        let p = FaultAction::PartitionStart {
            id: 1,
            groups: vec![vec![0, 1], vec![2]],
        };
        assert_eq!(p.to_string(), "partition 1 starts: [[0, 1], [2]]");
        let s = FaultAction::SensorFault {
            agent: 3,
            fault: SensorFault::Bias(0.3),
        };
        assert_eq!(s.to_string(), "sensor of agent 3 biased by +0.3");
        let r = FaultAction::SetRange { range_m: None };
        assert_eq!(r.to_string(), "range set to global");
    }
}
