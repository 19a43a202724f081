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
