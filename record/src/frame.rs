//! What a run shows while it happens: the [`Scene`] (once) and one [`StepFrame`] per step.
//!
//! These are the only types the recorder, the recording reader and the live view exchange, so
//! a page fed live and a page fed from an MCAP file see the same thing. They are plain data
//! (serde), built by whoever drives the run (`swarmrank run`, `launch`, the rover bridge).

use serde::{Deserialize, Serialize};

use crate::time_origin::TimeBase;

/// Bumped when a field changes meaning; a recording of another version is refused.
pub const FRAME_FORMAT: u32 = 1;

/// What the measured values are: a simulated run's severity, or a rover's RSSI.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum ValueUnit {
    /// The simulation's severity of the hidden emitter, in [0, 1] (no physical unit).
    #[default]
    #[serde(rename = "severity")]
    Severity,
    /// Received signal strength in dBm (a rover's XBee RSSI, as in its `measurements.csv`).
    #[serde(rename = "dBm")]
    Dbm,
}

impl ValueUnit {
    /// How a value is labelled (`severity`, `dBm`).
    pub fn label(self) -> &'static str {
        match self {
            ValueUnit::Severity => "severity",
            ValueUnit::Dbm => "dBm",
        }
    }

    /// The unit of a squared difference (an MSE): `severity²`, `dBm²` (as trial outputs
    /// have always labelled it).
    pub fn squared(self) -> &'static str {
        match self {
            ValueUnit::Severity => "severity²",
            ValueUnit::Dbm => "dBm²",
        }
    }

    /// The unit of a difference or a standard deviation: `severity`, `dB`.
    pub fn difference(self) -> &'static str {
        match self {
            ValueUnit::Severity => "severity",
            ValueUnit::Dbm => "dB",
        }
    }
}

/// Everything that does not change during a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    pub format: u32,
    /// The map's name (e.g. `cumberland`).
    pub map: String,
    pub seed: u64,
    pub robots: u32,
    /// The step limit of the run.
    pub steps: u64,
    /// Recording time of one step (log times are `step × step_period_ns` after the time
    /// origin).
    pub step_period_ns: u64,
    /// What log time 0 is (`--time-origin`): fixed (step 0; the default of simulations, left
    /// out of the JSON so their scene is as before) or the wall clock at the start.
    #[serde(default, skip_serializing_if = "TimeBase::is_fixed")]
    pub time_base: TimeBase,
    /// The unit of the measured values, the truth and the estimates. Recordings made before
    /// the field existed are all of simulated runs: severity.
    #[serde(default)]
    pub unit: ValueUnit,
    /// Estimator names in frame order (`simple`, `weighted`, `gbp`).
    pub estimators: Vec<String>,
    /// Patrol nodes in id order, positions in metres (map frame), with the true severity.
    pub nodes: Vec<SceneNode>,
    /// Patrol graph edges as node id pairs.
    pub edges: Vec<[u32; 2]>,
    /// The occupancy image, when the map has one.
    pub image: Option<MapImage>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneNode {
    pub id: u32,
    pub x: f64,
    pub y: f64,
    /// NaN when unknown (a rover has no ground truth); JSON writes NaN as `null`, read back
    /// as NaN.
    #[serde(deserialize_with = "nan_or_f64")]
    pub truth: f64,
}

/// A number, or `null` (how serde_json writes NaN) as NaN.
fn nan_or_f64<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// The map image: `width × height` grey samples (255 = free), top row first, with the map
/// frame's resolution and the position of the lower-left pixel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapImage {
    pub width: u32,
    pub height: u32,
    pub resolution_m: f64,
    pub origin_x: f64,
    pub origin_y: f64,
    #[serde(with = "base64_bytes")]
    pub pixels: Vec<u8>,
}

/// One closed step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct StepFrame {
    pub step: u64,
    /// Every robot's position (empty on steps without a trace).
    pub robots: Vec<RobotPose>,
    /// The measurements taken in this step.
    pub visits: Vec<VisitFrame>,
    /// Per estimator, in [`Scene::estimators`] order: the collective estimate and ranking,
    /// and each live robot's own estimates (empty on steps the recording skips).
    pub estimates: Vec<EstimatorFrame>,
    /// Consensus and error figures (series steps only).
    pub metrics: Vec<MetricsFrame>,
    /// Faults and process events at this step.
    pub events: Vec<EventFrame>,
    /// A rover's raw RSSI readings since the last frame (none in a simulation: left out of
    /// the JSON there).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub readings: Vec<ReadingFrame>,
}

/// One raw RSSI reading of a rover's radio, before any fusion: what the visits' values are
/// the dwell means of.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReadingFrame {
    /// When it was taken, in the recording's steps (on a rover a step is 1 ms of the
    /// bridge's clock): its message's log time. At most the frame's step.
    pub at_step: u64,
    pub robot: u32,
    /// Received signal strength, dBm.
    pub dbm: f64,
    /// The node the rover was at or dwelling at, if any.
    pub node: Option<u32>,
    /// The rover's last position (map frame, m), if it had one.
    pub x: Option<f64>,
    pub y: Option<f64>,
    /// The radio's beacon packet it belongs to (counts packets seen).
    pub packet: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobotPose {
    pub robot: u32,
    pub x: f64,
    pub y: f64,
    pub target: u32,
    pub alive: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VisitFrame {
    pub robot: u32,
    pub node: u32,
    pub value: f64,
    pub truth: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstimatorFrame {
    pub estimator: String,
    /// The mean of the live robots' estimates per node (what the run's figures rank).
    pub collective: NodeValues,
    /// Node ids by collective mean, highest first (ties: lower id first); known nodes only.
    pub ranking: Vec<u32>,
    /// Nodes no live robot knows.
    pub unknown: Vec<u32>,
    pub robots: Vec<RobotValues>,
}

/// Mean and variance per node; `None` where the node is unknown.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct NodeValues {
    pub mean: Vec<Option<f64>>,
    pub var: Vec<Option<f64>>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotValues {
    pub robot: u32,
    pub values: NodeValues,
}

/// One estimator's figures at a series step (series.csv's columns).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricsFrame {
    pub estimator: String,
    pub max_std: Option<f64>,
    pub unknown_entries: u64,
    pub mse_sum: f64,
    pub spearman: Option<f64>,
    pub kendall: Option<f64>,
    pub topk_precision: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EventLevel {
    Info,
    Warning,
    Error,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventFrame {
    pub level: EventLevel,
    /// Where it came from: `fault` (the plan) or `process` (the supervisor).
    pub source: String,
    pub text: String,
}

impl StepFrame {
    /// Whether the frame carries nothing but its step number.
    pub fn is_empty(&self) -> bool {
        self.robots.is_empty()
            && self.visits.is_empty()
            && self.estimates.is_empty()
            && self.metrics.is_empty()
            && self.events.is_empty()
            && self.readings.is_empty()
    }
}

/// Map image pixels as base64 in JSON (a third of the size of a number array).
mod base64_bytes {
    use base64::Engine;
    use base64::engine::general_purpose::STANDARD;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(bytes: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&STANDARD.encode(bytes))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
        let text = String::deserialize(d)?;
        STANDARD.decode(text).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::SceneNode;

    #[test]
    fn an_unknown_truth_survives_json() {
        let n = SceneNode {
            id: 3,
            x: 1.0,
            y: 2.0,
            truth: f64::NAN,
        };
        let text = serde_json::to_string(&n).unwrap();
        let back: SceneNode = serde_json::from_str(&text).unwrap();
        assert!(back.truth.is_nan() && back.id == 3);
    }
}
