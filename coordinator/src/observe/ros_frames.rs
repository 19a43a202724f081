//! What `run` and `launch --rosbridge` publish, decided from the run's frames (pure: the time
//! and the wall-clock stamp are inputs; [`super::ros_observer`] does the sending).
//!
//! Per publish round, in this order (ROS 2 type names; ROS 1's with `--ros-types ros1`):
//! * `/swarmrank/ranking`, `std_msgs/String`: the collective ranking as the rover bridge's
//!   JSON document ([`RankingDoc`], without `robot`: it is the swarm's estimate);
//! * `/swarmrank/estimates_markers`, `visualization_msgs/MarkerArray`: the rover bridge's
//!   markers of that document (a sphere per node coloured by its estimate, a rank label);
//! * `/swarmrank/robots`, `geometry_msgs/PoseArray`: every robot's pose, index = robot id;
//! * `/tf`, `tf2_msgs/TFMessage`: `map` → `robot_K` for every live robot;
//! * `/swarmrank/robot_K/path`, `nav_msgs/Path`: robot K's last [`PATH_POSES`] positions.
//!
//! The estimates are the GBP estimator's collective (what the run's figures rank). Headings
//! are the direction of a robot's last move. Rounds come at most `rate_hz` times a second of
//! wall time (the rover bridge's [`RateGate`]: no catch-up), and once more at the end for the
//! last step, so a viewer always ends on the run's final state.

use std::collections::VecDeque;

use serde_json::Value;
use swarmrank_agent::machine::EstimatorKind;
use swarmrank_hardware::bridge::ros_out::{
    LIFETIME_PERIODS, NodeDoc, RankingDoc, RateGate, ranking_markers,
};
use swarmrank_hardware::bridge::{Publication, RosOutSection};
use swarmrank_hardware::rosbridge::msg::{RosDistro, RosTime};
use swarmrank_hardware::rosbridge::nav::{
    self, Path, PoseArray, PoseStamped, TfMessage, Transform, TransformStamped, planar_pose,
};
use swarmrank_hardware::rosbridge::viz::{self, Header, StringMsg};
use swarmrank_record::{Scene, StepFrame};

/// Positions kept per robot path (the oldest go first).
pub const PATH_POSES: usize = 500;
/// The fixed frame of the map's coordinates.
pub const MAP_FRAME: &str = "map";
pub const ROBOTS_TOPIC: &str = "/swarmrank/robots";
pub const TF_TOPIC: &str = "/tf";

/// Robot `k`'s frame and path topic.
pub fn robot_frame(k: u32) -> String {
    format!("robot_{k}")
}

pub fn path_topic(k: u32) -> String {
    format!("/swarmrank/robot_{k}/path")
}

/// The publisher's state (module docs).
pub struct RosFrames {
    distro: RosDistro,
    rate_hz: f64,
    gate: RateGate,
    /// Node positions, id order.
    nodes: Vec<(f64, f64)>,
    /// Per robot: its recent positions and heading.
    tracks: Vec<Track>,
    /// The step of the last round published.
    published: Option<u64>,
    ranking_topic: String,
    markers_topic: String,
}

#[derive(Default)]
struct Track {
    points: VecDeque<(f64, f64)>,
    yaw: f64,
}

impl Track {
    fn moved_to(&mut self, x: f64, y: f64) {
        if let Some(&(px, py)) = self.points.back() {
            if (px, py) == (x, y) {
                return;
            }
            self.yaw = (y - py).atan2(x - px);
        }
        if self.points.len() == PATH_POSES {
            self.points.pop_front();
        }
        self.points.push_back((x, y));
    }
}

impl RosFrames {
    pub fn new(scene: &Scene, distro: RosDistro, rate_hz: f64) -> RosFrames {
        let topics = RosOutSection::default();
        RosFrames {
            distro,
            rate_hz,
            gate: RateGate::new(rate_hz),
            nodes: scene.nodes.iter().map(|n| (n.x, n.y)).collect(),
            tracks: (0..scene.robots).map(|_| Track::default()).collect(),
            published: None,
            ranking_topic: topics.ranking_topic,
            markers_topic: topics.markers_topic,
        }
    }

    /// Every topic with its type, to advertise.
    pub fn topics(&self) -> Vec<(String, String)> {
        let d = self.distro;
        let mut t = vec![
            (self.ranking_topic.clone(), viz::string_type(d)),
            (self.markers_topic.clone(), viz::marker_array_type(d)),
            (ROBOTS_TOPIC.to_owned(), nav::pose_array_type(d)),
            (TF_TOPIC.to_owned(), nav::tf_message_type(d)),
        ];
        t.extend((0..self.tracks.len() as u32).map(|k| (path_topic(k), nav::path_type(d))));
        t
    }

    /// A closed step at `now_ms` (ms since the run started): its positions join the paths;
    /// a round of messages when one is due.
    pub fn step(&mut self, frame: &StepFrame, now_ms: u64, stamp: RosTime) -> Vec<Publication> {
        for r in &frame.robots {
            if let Some(t) = self.tracks.get_mut(r.robot as usize) {
                t.moved_to(r.x, r.y);
            }
        }
        if !self.gate.ready(now_ms) {
            return Vec::new();
        }
        self.gate.fire(now_ms);
        self.round(frame, now_ms, stamp)
    }

    /// The last step's round, unless it went out already.
    pub fn last(&mut self, frame: &StepFrame, now_ms: u64, stamp: RosTime) -> Vec<Publication> {
        if self.published == Some(frame.step) {
            return Vec::new();
        }
        self.round(frame, now_ms, stamp)
    }

    fn round(&mut self, frame: &StepFrame, now_ms: u64, stamp: RosTime) -> Vec<Publication> {
        self.published = Some(frame.step);
        let header = Header::new(MAP_FRAME, stamp, self.distro);
        let mut out = Vec::new();
        let gbp = EstimatorKind::Gbp.as_str();
        if let Some(e) = frame.estimates.iter().find(|e| e.estimator == gbp) {
            let doc = RankingDoc {
                robot: None,
                step: frame.step,
                t_s: now_ms as f64 / 1000.0,
                estimator: gbp.to_owned(),
                ranking: e.ranking.iter().map(|&n| n as usize).collect(),
                unknown: e.unknown.iter().map(|&n| n as usize).collect(),
                nodes: self.node_docs(&e.collective.mean, &e.collective.var),
            };
            let markers = ranking_markers(&doc, &header, LIFETIME_PERIODS / self.rate_hz);
            let data = serde_json::to_string(&doc).unwrap_or_default();
            out.push(publication(&self.ranking_topic, &StringMsg { data }));
            out.push(publication(&self.markers_topic, &markers));
        }
        let mut robots: Vec<_> = frame.robots.iter().collect();
        robots.sort_by_key(|r| r.robot);
        let pose_of = |robot: u32, x: f64, y: f64| {
            let yaw = self.tracks.get(robot as usize).map_or(0.0, |t| t.yaw);
            planar_pose(x, y, yaw)
        };
        let poses = robots.iter().map(|r| pose_of(r.robot, r.x, r.y)).collect();
        let array = PoseArray {
            header: header.clone(),
            poses,
        };
        out.push(publication(ROBOTS_TOPIC, &array));
        let transforms = robots
            .iter()
            .filter(|r| r.alive)
            .map(|r| TransformStamped {
                header: header.clone(),
                child_frame_id: robot_frame(r.robot),
                transform: Transform::of_pose(&pose_of(r.robot, r.x, r.y)),
            })
            .collect();
        out.push(publication(TF_TOPIC, &TfMessage { transforms }));
        for (k, t) in self.tracks.iter().enumerate() {
            let poses = t
                .points
                .iter()
                .map(|&(x, y)| PoseStamped {
                    header: header.clone(),
                    pose: planar_pose(x, y, 0.0),
                })
                .collect();
            let path = Path {
                header: header.clone(),
                poses,
            };
            out.push(publication(&path_topic(k as u32), &path));
        }
        out
    }

    fn node_docs(&self, mean: &[Option<f64>], var: &[Option<f64>]) -> Vec<NodeDoc> {
        self.nodes
            .iter()
            .enumerate()
            .map(|(node, &(x, y))| NodeDoc {
                node,
                x,
                y,
                mean: mean.get(node).copied().flatten(),
                var: var.get(node).copied().flatten(),
            })
            .collect()
    }
}

fn publication(topic: &str, msg: &impl serde::Serialize) -> Publication {
    Publication {
        topic: topic.to_owned(),
        msg: serde_json::to_value(msg).unwrap_or(Value::Null),
    }
}

#[cfg(test)]
#[path = "ros_frames_tests.rs"]
mod tests;
