//! Channel parameters (the `[comms]` table of a run's TOML).

use serde::{Deserialize, Serialize};

/// Groups of agents that cannot hear each other between `from` and `until` (steps, inclusive
/// start, exclusive end). Agents not listed in any group hear nobody while it holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Partition {
    pub groups: Vec<Vec<usize>>,
    pub from: u64,
    pub until: u64,
}

impl Partition {
    fn group_of(&self, agent: usize) -> Option<usize> {
        self.groups.iter().position(|g| g.contains(&agent))
    }

    /// Whether a message from `a` to `b` is blocked at `step`.
    pub fn blocks(&self, step: u64, a: usize, b: usize) -> bool {
        if step < self.from || step >= self.until {
            return false;
        }
        match (self.group_of(a), self.group_of(b)) {
            (Some(x), Some(y)) => x != y,
            _ => true,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CommsConfig {
    /// Euclidean communication range in metres (`None`: global).
    pub range_m: Option<f64>,
    /// Probability that one message to one receiver is lost.
    pub loss: f64,
    /// Extra steps of latency beyond the one-step delivery.
    pub latency_steps: u32,
    /// Up to this many further steps, drawn uniformly per message and receiver (reorders).
    pub jitter_steps: u32,
    /// Probability that a delivered message arrives a second time one step later.
    pub duplicate: f64,
    /// Bytes one agent may send per step; messages beyond it that step are dropped.
    pub bandwidth_bytes_per_step: Option<u64>,
    pub partitions: Vec<Partition>,
}

impl Default for CommsConfig {
    fn default() -> Self {
        CommsConfig {
            range_m: None,
            loss: 0.0,
            latency_steps: 0,
            jitter_steps: 0,
            duplicate: 0.0,
            bandwidth_bytes_per_step: None,
            partitions: Vec::new(),
        }
    }
}

impl CommsConfig {
    /// The paper's channel: nothing to simulate.
    pub fn is_ideal(&self) -> bool {
        *self == CommsConfig::default()
    }

    /// Refuses out-of-range values; the message names the key.
    pub fn validate(&self, agents: usize) -> Result<(), String> {
        if let Some(r) = self.range_m
            && !(r.is_finite() && r > 0.0)
        {
            return Err(format!(
                "`comms.range_m` must be a positive number of metres, got {r}"
            ));
        }
        for (name, p) in [
            ("comms.loss", self.loss),
            ("comms.duplicate", self.duplicate),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(format!("`{name}` must be a probability in [0, 1], got {p}"));
            }
        }
        if self.bandwidth_bytes_per_step == Some(0) {
            return Err("`comms.bandwidth_bytes_per_step` must be at least 1".into());
        }
        for (i, p) in self.partitions.iter().enumerate() {
            if p.until <= p.from {
                return Err(format!(
                    "`comms.partitions[{i}]`: `until` ({}) must be after `from` ({})",
                    p.until, p.from
                ));
            }
            if let Some(&a) = p.groups.iter().flatten().find(|&&a| a >= agents) {
                return Err(format!(
                    "`comms.partitions[{i}]` names agent {a}, but the team has {agents} agents"
                ));
            }
        }
        Ok(())
    }
}
