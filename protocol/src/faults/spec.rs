//! What users write: one [`FaultSpec`] per `[[faults]]` entry of a run's TOML (or per
//! `--fault` flag, see [`super::flag`]).
//!
//! The enum is tagged by `kind`; every kind's fields live in their own struct with
//! `deny_unknown_fields`, so a typo such as `agnet = 3` is refused with serde's
//! "unknown field `agnet`, expected ..." instead of being ignored. (serde cannot combine
//! `deny_unknown_fields` with an internally tagged enum's struct variants, but it can with
//! newtype variants around such structs.) Steps are the run's step numbers: the events of
//! step T take effect at the beginning of step T, see [`super::plan`].

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// One declared fault (or random family of faults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum FaultSpec {
    /// `{ kind = "kill", agent = 3, at = 500 }`: the agent process dies; its state is
    /// dropped and its robot stops where it is.
    Kill(AgentAt),
    /// `{ kind = "restart", agent = 3, at = 900 }`: a killed agent comes back.
    Restart(AgentAt),
    /// `{ kind = "pause", agent = 2, from = 100, until = 400 }`: the process is stopped
    /// (SIGSTOP) at `from` and continued at `until`; its robot keeps driving meanwhile.
    Pause(AgentWindow),
    /// `{ kind = "partition", groups = [[0,1],[2,3]], from = 10, until = 20 }`: groups cannot
    /// hear each other; agents in no group hear nobody.
    Partition(PartitionSpec),
    /// `{ kind = "loss", at = 300, value = 0.5 }`: the channel's loss from that step on.
    Loss(LossSpec),
    /// `{ kind = "range", at = 300, value = 10.0 }` or `value = "global"`: the channel's
    /// range from that step on.
    Range(RangeSpec),
    /// `{ kind = "sensor", agent = 1, from = 0, until = 500, stuck = 0.9 }` (or `bias = b`,
    /// `noise_factor = f`, or `outliers = rate` with `outlier_sigmas = k` (default 4);
    /// exactly one of the four).
    Sensor(SensorSpec),
    /// `{ kind = "random-kill", count = 3, from = 500, until = 1500, restart_after = 300 }`.
    RandomKill(RandomKillSpec),
    /// `{ kind = "random-pause", count = 2, from = 100, until = 900, duration = 200 }`.
    RandomPause(RandomPauseSpec),
}

impl FaultSpec {
    /// The `kind` string, for messages.
    pub fn kind(&self) -> &'static str {
        match self {
            FaultSpec::Kill(_) => "kill",
            FaultSpec::Restart(_) => "restart",
            FaultSpec::Pause(_) => "pause",
            FaultSpec::Partition(_) => "partition",
            FaultSpec::Loss(_) => "loss",
            FaultSpec::Range(_) => "range",
            FaultSpec::Sensor(_) => "sensor",
            FaultSpec::RandomKill(_) => "random-kill",
            FaultSpec::RandomPause(_) => "random-pause",
        }
    }
}

/// One agent, one step (kill, restart).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentAt {
    pub agent: usize,
    pub at: u64,
}

/// One agent over steps `from..until` (start inclusive, end exclusive).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentWindow {
    pub agent: usize,
    pub from: u64,
    pub until: u64,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartitionSpec {
    pub groups: Vec<Vec<usize>>,
    pub from: u64,
    pub until: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossSpec {
    pub at: u64,
    /// Probability in [0, 1] that one message to one receiver is lost.
    pub value: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RangeSpec {
    pub at: u64,
    /// Range in metres; `None` is written `value = "global"` (no range limit).
    #[serde(rename = "value", with = "range_value")]
    pub range_m: Option<f64>,
}

/// A sensor fault on one agent over `from..until`. `from` may be 0: the fault then also
/// applies to the start measurements.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorSpec {
    pub agent: usize,
    pub from: u64,
    pub until: u64,
    /// Every reading is this value.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stuck: Option<f64>,
    /// Every reading is the noisy reading plus this offset.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bias: Option<f64>,
    /// Every reading's noise is scaled by this factor (> 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_factor: Option<f64>,
    /// This share of the readings (in (0, 1]) is off by `± outlier_sigmas · σ`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outliers: Option<f64>,
    /// Size of an outlier in sensor σ (default [`DEFAULT_OUTLIER_SIGMAS`]; only with
    /// `outliers`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outlier_sigmas: Option<f64>,
}

/// An outlier's size in sensor σ when `outlier_sigmas` is not given.
pub const DEFAULT_OUTLIER_SIGMAS: f64 = 4.0;

/// `count` distinct agents, each killed at a uniform step in `from..until`, and restarted
/// `restart_after` steps later when given.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomKillSpec {
    pub count: usize,
    pub from: u64,
    pub until: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restart_after: Option<u64>,
}

/// `count` distinct agents, each paused at a uniform step in `from..until` for `duration`
/// steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomPauseSpec {
    pub count: usize,
    pub from: u64,
    pub until: u64,
    pub duration: u64,
}

/// `value` of a range fault: a number of metres or the string `"global"`.
mod range_value {
    use super::*;
    use serde::de::{self, Visitor};
    use std::fmt;

    pub fn serialize<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(m) => s.serialize_f64(*m),
            None => s.serialize_str("global"),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Option<f64>;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a range in metres or \"global\"")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Self::Value, E> {
                Ok(Some(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Self::Value, E> {
                Ok(Some(v as f64))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Self::Value, E> {
                Ok(Some(v as f64))
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<Self::Value, E> {
                if v == "global" {
                    Ok(None)
                } else {
                    Err(E::invalid_value(de::Unexpected::Str(v), &self))
                }
            }
        }
        d.deserialize_any(V)
    }
}
