//! "ROS back out": what the swarm believes, published through rosbridge for people and RViz.
//! Pure: [`RosOut::poll`] decides from the time and the agent's latest telemetry what to
//! publish; the binary does the sending.
//!
//! ```toml
//! [ros_out]
//! enabled = true                              # on by default: the bridge always has a rosbridge
//! rate_hz = 1.0                               # at most this many publishes per topic, 0 < r <= 10
//! estimator = "gbp"                           # or "simple" / "weighted"
//! ranking_topic = "/swarmrank/ranking"        # std_msgs/String, a JSON document
//! markers_topic = "/swarmrank/estimates_markers"   # visualization_msgs/MarkerArray
//! frame_id = "map"                            # the frame of the patrol map's coordinates
//! ```
//!
//! * The estimates are the ones the agent already reports in its telemetry (every step reply
//!   and every `Telemetry` frame): no second estimate format. Before the first telemetry
//!   nothing is published; a telemetry blob that does not decode, has the wrong node count or
//!   carries a non-finite number is dropped and counted.
//! * The latest telemetry is re-published at the rate even when unchanged, so a viewer that
//!   joins late sees the swarm's belief within one period (rosbridge topics are not latched).
//! * The rate is bounded without catch-up: over any `T` seconds at most `rate_hz · T + 1`
//!   publishes per topic.
//! * Ranking: node ids by estimated mean, highest first, ties to the lower id (the
//!   convention of `swarmrank estimate`'s ranks); Unknown nodes are listed apart.
//! * Markers: one sphere per node at its map position, coloured on a blue → yellow → red ramp
//!   between the lowest and highest known mean (grey: Unknown), and a text label per node
//!   with its rank. Ids are the node ids (spheres and labels in their own namespaces), so
//!   every publish replaces the last. They expire after [`LIFETIME_PERIODS`] periods, so a
//!   stopped bridge does not leave a stale belief on screen.

use serde::{Deserialize, Serialize};
use serde_json::Value;
use swarmrank_agent::estimate::Estimate;
use swarmrank_agent::machine::EstimatorKind;
use swarmrank_agent::map::PatrolGraph;
use swarmrank_protocol::frames::Telemetry;

use super::config::{ConfigError, invalid, topic_ok};
use crate::rosbridge::msg::{RosDistro, RosTime};
use crate::rosbridge::viz::{
    self, Color, Header, MarkerArray, SPHERE, Stamp, StringMsg, TEXT_VIEW_FACING, UNKNOWN_GREY,
    Vector3,
};

/// The highest `ros_out.rate_hz` accepted: visualisation needs no more, and a MarkerArray of
/// a large map at a high rate would load the rover's Wi-Fi for nothing.
pub const MAX_RATE_HZ: f64 = 10.0;
/// Markers live this many publish periods without a refresh.
pub const LIFETIME_PERIODS: f64 = 5.0;
/// Sphere diameter, m.
pub const SPHERE_M: f64 = 0.4;
/// Label text height, m.
pub const TEXT_M: f64 = 0.25;
/// Namespaces of the two marker kinds (ids are node ids inside each).
pub const NS_NODES: &str = "swarmrank_estimates";
pub const NS_LABELS: &str = "swarmrank_ranks";

/// Which of the agent's estimators is published.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum EstimatorChoice {
    #[default]
    Gbp,
    Simple,
    Weighted,
}

impl EstimatorChoice {
    pub fn kind(self) -> EstimatorKind {
        match self {
            EstimatorChoice::Gbp => EstimatorKind::Gbp,
            EstimatorChoice::Simple => EstimatorKind::Simple,
            EstimatorChoice::Weighted => EstimatorKind::Weighted,
        }
    }
}

/// `[ros_out]` (module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RosOutSection {
    pub enabled: bool,
    pub rate_hz: f64,
    pub estimator: EstimatorChoice,
    pub ranking_topic: String,
    pub markers_topic: String,
    pub frame_id: String,
}

impl Default for RosOutSection {
    fn default() -> Self {
        RosOutSection {
            enabled: true,
            rate_hz: 1.0,
            estimator: EstimatorChoice::Gbp,
            ranking_topic: "/swarmrank/ranking".into(),
            markers_topic: "/swarmrank/estimates_markers".into(),
            frame_id: "map".into(),
        }
    }
}

/// Checks `[ros_out]` (also when disabled, so a typo shows before it is switched on).
/// `in_topics` are the topics the bridge already uses (pose, goal): publishing there would
/// clash with their types.
pub fn validate_ros_out(s: &RosOutSection, in_topics: &[&str]) -> Result<(), ConfigError> {
    if !(s.rate_hz.is_finite() && s.rate_hz > 0.0 && s.rate_hz <= MAX_RATE_HZ) {
        return Err(invalid(
            "ros_out.rate_hz",
            s.rate_hz,
            format!("must be a number > 0 and <= {MAX_RATE_HZ} (1-2 recommended)"),
        ));
    }
    topic_ok("ros_out.ranking_topic", &s.ranking_topic)?;
    topic_ok("ros_out.markers_topic", &s.markers_topic)?;
    if s.markers_topic == s.ranking_topic {
        return Err(invalid(
            "ros_out.markers_topic",
            format!("{:?}", s.markers_topic),
            "must differ from ros_out.ranking_topic (the two carry different types)",
        ));
    }
    for (field, t) in [
        ("ros_out.ranking_topic", &s.ranking_topic),
        ("ros_out.markers_topic", &s.markers_topic),
    ] {
        if in_topics.contains(&t.as_str()) {
            return Err(invalid(
                field,
                format!("{t:?}"),
                "is the pose or goal topic of [rosbridge]",
            ));
        }
    }
    if s.frame_id.trim().is_empty() {
        return Err(invalid(
            "ros_out.frame_id",
            "\"\"",
            "must name the map's frame, normally map",
        ));
    }
    Ok(())
}

/// At most one event per period, no catch-up: a late poll does not earn a burst.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RateGate {
    period_ms: u64,
    next_ms: Option<u64>,
}

impl RateGate {
    /// The period is rounded *up* to whole ms, so the rate is never exceeded.
    pub fn new(rate_hz: f64) -> RateGate {
        let period = (1000.0 / rate_hz.clamp(1e-3, 1000.0)).ceil() as u64;
        RateGate {
            period_ms: period.max(1),
            next_ms: None,
        }
    }

    pub fn period_ms(&self) -> u64 {
        self.period_ms
    }

    pub fn ready(&self, now_ms: u64) -> bool {
        self.next_ms.is_none_or(|n| now_ms >= n)
    }

    /// Takes the slot at `now_ms`; the next opens one period later.
    pub fn fire(&mut self, now_ms: u64) {
        self.next_ms = Some(now_ms.saturating_add(self.period_ms));
    }
}

/// Known nodes by mean, highest first (ties to the lower id), and the Unknown nodes.
pub fn rank_order(est: &[Estimate]) -> (Vec<usize>, Vec<usize>) {
    let mut known: Vec<(usize, f64)> = Vec::new();
    let mut unknown = Vec::new();
    for (i, e) in est.iter().enumerate() {
        match e.mean() {
            Some(m) => known.push((i, m)),
            None => unknown.push(i),
        }
    }
    known.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    (known.into_iter().map(|(i, _)| i).collect(), unknown)
}

/// One node of the ranking document.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeDoc {
    pub node: usize,
    pub x: f64,
    pub y: f64,
    /// `None` (JSON null) for an Unknown node.
    pub mean: Option<f64>,
    pub var: Option<f64>,
}

/// The JSON document in the ranking topic's `data`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RankingDoc {
    /// The robot whose estimates these are; absent for the swarm's collective estimate
    /// (`swarmrank run`/`launch --rosbridge`).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub robot: Option<u32>,
    /// The agent step of the telemetry (the run's step for the collective).
    pub step: u64,
    /// Seconds since the bridge (or the run) started.
    pub t_s: f64,
    pub estimator: String,
    /// Known node ids, highest estimate first.
    pub ranking: Vec<usize>,
    pub unknown: Vec<usize>,
    pub nodes: Vec<NodeDoc>,
}

/// Why a telemetry blob was not published.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TelemetryRefused {
    #[error("telemetry does not decode: {0}")]
    Decode(String),
    #[error("telemetry has {got} estimates for a map of {want} nodes")]
    NodeCount { got: usize, want: usize },
    #[error("telemetry estimate of node {0} is not finite")]
    NotFinite(usize),
}

/// The estimates of `kind` in `bytes`, checked against the map's node count.
pub fn decode_estimates(
    bytes: &[u8],
    kind: EstimatorKind,
    nodes: usize,
) -> Result<Vec<Estimate>, TelemetryRefused> {
    let t = Telemetry::decode(bytes).map_err(|e| TelemetryRefused::Decode(e.to_string()))?;
    let est = t.estimates(kind).to_vec();
    if est.len() != nodes {
        return Err(TelemetryRefused::NodeCount {
            got: est.len(),
            want: nodes,
        });
    }
    for (i, e) in est.iter().enumerate() {
        if let Estimate::Known { mean, var } = e
            && !(mean.is_finite() && var.is_finite())
        {
            return Err(TelemetryRefused::NotFinite(i));
        }
    }
    Ok(est)
}

/// What to send: a `publish` of `msg` on `topic`.
#[derive(Debug, Clone, PartialEq)]
pub struct Publication {
    pub topic: String,
    pub msg: Value,
}

/// Counters of the publisher.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct RosOutStats {
    /// Publish rounds (each is one message per topic).
    pub rounds: u64,
    /// Telemetry blobs refused ([`TelemetryRefused`]).
    pub telemetry_dropped: u64,
}

/// The publisher (module docs).
#[derive(Debug, Clone)]
pub struct RosOut {
    cfg: RosOutSection,
    distro: RosDistro,
    robot: u32,
    nodes: Vec<(f64, f64)>,
    gate: RateGate,
    stats: RosOutStats,
}

impl RosOut {
    pub fn new(cfg: &RosOutSection, distro: RosDistro, graph: &PatrolGraph, robot: u32) -> Self {
        RosOut {
            gate: RateGate::new(cfg.rate_hz),
            cfg: cfg.clone(),
            distro,
            robot,
            nodes: graph.nodes().iter().map(|n| (n.x, n.y)).collect(),
            stats: RosOutStats::default(),
        }
    }

    pub fn stats(&self) -> RosOutStats {
        self.stats
    }

    /// The topics to advertise, with their types (none when disabled).
    pub fn advertisements(&self) -> Vec<(String, String)> {
        if !self.cfg.enabled {
            return Vec::new();
        }
        vec![
            (
                self.cfg.ranking_topic.clone(),
                viz::string_type(self.distro),
            ),
            (
                self.cfg.markers_topic.clone(),
                viz::marker_array_type(self.distro),
            ),
        ]
    }

    /// What to publish at `now_ms` (bridge clock) given the latest telemetry `(step, bytes)`;
    /// `stamp` is the wall-clock time for the markers' headers. Empty unless enabled, due and
    /// holding telemetry that reads.
    pub fn poll(
        &mut self,
        now_ms: u64,
        stamp: RosTime,
        telemetry: Option<(u64, &[u8])>,
    ) -> Vec<Publication> {
        if !self.cfg.enabled || !self.gate.ready(now_ms) {
            return Vec::new();
        }
        let Some((step, bytes)) = telemetry else {
            return Vec::new();
        };
        // The slot is taken even when the blob is refused: a broken blob costs one decode a
        // period, not one per loop.
        self.gate.fire(now_ms);
        let kind = self.cfg.estimator.kind();
        let est = match decode_estimates(bytes, kind, self.nodes.len()) {
            Ok(e) => e,
            Err(e) => {
                self.stats.telemetry_dropped += 1;
                tracing::warn!("ros_out: {e}; not published");
                return Vec::new();
            }
        };
        let doc = self.document(step, now_ms, &est);
        let markers = self.markers(&doc, stamp);
        let data = serde_json::to_string(&doc).unwrap_or_default();
        self.stats.rounds += 1;
        vec![
            Publication {
                topic: self.cfg.ranking_topic.clone(),
                msg: serde_json::to_value(StringMsg { data }).unwrap_or(Value::Null),
            },
            Publication {
                topic: self.cfg.markers_topic.clone(),
                msg: serde_json::to_value(markers).unwrap_or(Value::Null),
            },
        ]
    }

    /// The ranking document of `est`.
    pub fn document(&self, step: u64, now_ms: u64, est: &[Estimate]) -> RankingDoc {
        let (ranking, unknown) = rank_order(est);
        let nodes = est
            .iter()
            .enumerate()
            .map(|(node, e)| {
                let (x, y) = self.nodes.get(node).copied().unwrap_or((0.0, 0.0));
                let (mean, var) = match *e {
                    Estimate::Known { mean, var } => (Some(mean), Some(var)),
                    Estimate::Unknown => (None, None),
                };
                NodeDoc {
                    node,
                    x,
                    y,
                    mean,
                    var,
                }
            })
            .collect();
        RankingDoc {
            robot: Some(self.robot),
            step,
            t_s: now_ms as f64 / 1000.0,
            estimator: self.cfg.estimator.kind().as_str().to_owned(),
            ranking,
            unknown,
            nodes,
        }
    }

    /// The MarkerArray of a document: a sphere and a label per node.
    pub fn markers(&self, doc: &RankingDoc, stamp: RosTime) -> MarkerArray {
        let header = Header::new(&self.cfg.frame_id, stamp, self.distro);
        ranking_markers(doc, &header, LIFETIME_PERIODS / self.cfg.rate_hz)
    }
}

/// The MarkerArray of a ranking document (module docs), in `header`'s frame, stamp and
/// distro; each marker lives `lifetime_s` without a refresh.
pub fn ranking_markers(doc: &RankingDoc, header: &Header, lifetime_s: f64) -> MarkerArray {
    let distro = match header.stamp {
        Stamp::Ros1 { .. } => RosDistro::Ros1,
        Stamp::Ros2 { .. } => RosDistro::Ros2,
    };
    let lifetime = Stamp::new(
        RosTime {
            sec: lifetime_s.trunc() as i64,
            nanosec: (lifetime_s.fract() * 1e9) as u32,
        },
        distro,
    );
    let means: Vec<f64> = doc.nodes.iter().filter_map(|n| n.mean).collect();
    let lo = means.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = means.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut rank = vec![None; doc.nodes.len()];
    for (r, &n) in doc.ranking.iter().enumerate() {
        if let Some(slot) = rank.get_mut(n) {
            *slot = Some(r + 1);
        }
    }
    let mut markers = Vec::with_capacity(2 * doc.nodes.len());
    for n in &doc.nodes {
        let id = n.node as i32;
        let at = |z| Vector3 { x: n.x, y: n.y, z };
        let mut sphere = viz::marker(header, NS_NODES, id, SPHERE, at(SPHERE_M / 2.0));
        sphere.scale = Vector3 {
            x: SPHERE_M,
            y: SPHERE_M,
            z: SPHERE_M,
        };
        sphere.color = n
            .mean
            .map_or(UNKNOWN_GREY, |m| viz::ramp(ramp_position(m, lo, hi)));
        sphere.lifetime = lifetime;
        let mut label = viz::marker(header, NS_LABELS, id, TEXT_VIEW_FACING, at(SPHERE_M));
        label.scale.z = TEXT_M;
        label.text = match rank.get(n.node).copied().flatten() {
            Some(r) => format!("{} #{r}", n.node),
            None => format!("{} ?", n.node),
        };
        label.color = Color {
            r: 1.0,
            g: 1.0,
            b: 1.0,
            a: 1.0,
        };
        label.lifetime = lifetime;
        markers.push(sphere);
        markers.push(label);
    }
    MarkerArray { markers }
}

/// Where `m` sits between the lowest and highest known mean (the middle when they are equal).
pub fn ramp_position(m: f64, lo: f64, hi: f64) -> f64 {
    if hi > lo { (m - lo) / (hi - lo) } else { 0.5 }
}

#[cfg(test)]
#[path = "ros_out_tests.rs"]
mod tests;
