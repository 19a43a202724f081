//! The arrival detector, pure: from the rover's pose stream, its RSSI readings and the patrol
//! graph, it produces the observations the world process publishes for a simulated robot —
//! the robot's position, its arrival at a node, and a measurement at that node.
//!
//! * The rover **arrives** at node `n` when it has been within `radius_m` of `n` continuously
//!   for `dwell_ms` (the nearest node wins when radii overlap). Once inside, it stays "at" `n`
//!   until it is farther than `radius_m + leave_margin_m` (hysteresis, so pose jitter at the
//!   edge does not restart the dwell). After leaving it can arrive at `n` again.
//! * The **measurement** is the mean of the RSSI readings taken during the dwell window
//!   `[entered, declared]`, emitted together with the arrival. With no reading in the window
//!   (radio silent, beacon out of range) the arrival is still reported, with no measurement,
//!   and counted in [`ArrivalStats::arrivals_without_rssi`].
//! * The arrival is declared by the first pose at or after `entered + dwell_ms`: a pose stream
//!   at 10 Hz declares it at most 100 ms late. Readings are matched by their own time stamps,
//!   which must be on the same clock as the poses (see `SerialConfig::epoch`).
//!
//! Every input carries its time in ms; the detector never reads a clock.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};
use swarmrank_agent::map::{NodeId, PatrolGraph};
use thiserror::Error;

use crate::rosbridge::msg::Goal;

/// Detector settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArrivalParams {
    pub radius_m: f64,
    pub dwell_ms: u64,
    pub leave_margin_m: f64,
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum ArrivalError {
    #[error("arrival.radius_m = {0} must be finite and > 0")]
    BadRadius(f64),
    #[error("arrival.leave_margin_m = {0} must be finite and >= 0")]
    BadMargin(f64),
    #[error("the patrol graph has no nodes")]
    EmptyGraph,
}

/// What the bridge publishes to the agent: the same three observations the world process
/// publishes for a simulated robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Observation {
    /// The robot's position (map frame, m).
    Position { t_ms: u64, x: f64, y: f64, yaw: f64 },
    /// The robot reached `node`.
    Arrival { t_ms: u64, node: NodeId },
    /// The signal measured at `node`: mean RSSI (dBm) over the dwell window.
    Measurement {
        t_ms: u64,
        node: NodeId,
        value: f64,
        samples: usize,
        window_start_ms: u64,
        window_end_ms: u64,
        /// Mean per-axis pose variance (m²) of the dwell's poses that carried one (0: none
        /// did, the pose is taken as exact).
        pose_var: f64,
    },
}

/// Counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ArrivalStats {
    pub poses: u64,
    pub readings: u64,
    pub arrivals: u64,
    pub measurements: u64,
    pub arrivals_without_rssi: u64,
    /// Times the rover entered a node's radius but left before the dwell time.
    pub aborted_dwells: u64,
    /// Poses or readings older than the previous one (out of order), ignored.
    pub out_of_order: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum State {
    Away,
    Dwelling { node: NodeId, since_ms: u64 },
    At { node: NodeId },
}

/// The detector.
#[derive(Debug, Clone)]
pub struct ArrivalDetector {
    nodes: Vec<(f64, f64)>,
    params: ArrivalParams,
    state: State,
    readings: VecDeque<(u64, i16)>,
    last_pose_ms: Option<u64>,
    last_reading_ms: Option<u64>,
    /// Σ and count of the pose variances seen since the running dwell began.
    dwell_pose_var: (f64, u32),
    stats: ArrivalStats,
}

impl ArrivalDetector {
    pub fn new(graph: &PatrolGraph, params: ArrivalParams) -> Result<Self, ArrivalError> {
        if !(params.radius_m.is_finite() && params.radius_m > 0.0) {
            return Err(ArrivalError::BadRadius(params.radius_m));
        }
        if !(params.leave_margin_m.is_finite() && params.leave_margin_m >= 0.0) {
            return Err(ArrivalError::BadMargin(params.leave_margin_m));
        }
        if graph.node_count() == 0 {
            return Err(ArrivalError::EmptyGraph);
        }
        Ok(ArrivalDetector {
            nodes: graph.nodes().iter().map(|n| (n.x, n.y)).collect(),
            params,
            state: State::Away,
            readings: VecDeque::new(),
            last_pose_ms: None,
            last_reading_ms: None,
            dwell_pose_var: (0.0, 0),
            stats: ArrivalStats::default(),
        })
    }

    pub fn stats(&self) -> &ArrivalStats {
        &self.stats
    }

    /// The node the rover is at (arrival declared and not yet left).
    pub fn at_node(&self) -> Option<NodeId> {
        match self.state {
            State::At { node } => Some(node),
            _ => None,
        }
    }

    /// The node whose dwell is running, if any.
    pub fn dwelling_at(&self) -> Option<NodeId> {
        match self.state {
            State::Dwelling { node, .. } => Some(node),
            _ => None,
        }
    }

    fn dist(&self, node: NodeId, x: f64, y: f64) -> f64 {
        let (nx, ny) = self.nodes[node];
        (x - nx).hypot(y - ny)
    }

    /// The nearest node within `radius_m` (ties: lowest id).
    fn node_within_radius(&self, x: f64, y: f64) -> Option<NodeId> {
        let mut best: Option<(f64, NodeId)> = None;
        for id in 0..self.nodes.len() {
            let d = self.dist(id, x, y);
            if d <= self.params.radius_m && best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, id));
            }
        }
        best.map(|(_, id)| id)
    }

    /// An RSSI reading (dBm) taken at `t_ms`.
    pub fn on_rssi(&mut self, t_ms: u64, dbm: i16) {
        if self.last_reading_ms.is_some_and(|l| t_ms < l) {
            self.stats.out_of_order += 1;
            return;
        }
        self.last_reading_ms = Some(t_ms);
        self.stats.readings += 1;
        self.readings.push_back((t_ms, dbm));
        // Keep what a dwell starting now or running could still need.
        let keep_from = match self.state {
            State::Dwelling { since_ms, .. } => since_ms,
            _ => t_ms.saturating_sub(self.params.dwell_ms),
        };
        while self.readings.front().is_some_and(|&(t, _)| t < keep_from) {
            self.readings.pop_front();
        }
    }

    /// A pose at `t_ms`; returns the observations it triggers (always a position first).
    pub fn on_pose(&mut self, t_ms: u64, x: f64, y: f64, yaw: f64) -> Vec<Observation> {
        self.on_pose_with_variance(t_ms, x, y, yaw, None)
    }

    /// [`ArrivalDetector::on_pose`] with the pose's per-axis variance (m²), when the
    /// localiser gave one: the dwell's mean goes out with its measurement.
    pub fn on_pose_with_variance(
        &mut self,
        t_ms: u64,
        x: f64,
        y: f64,
        yaw: f64,
        pose_var: Option<f64>,
    ) -> Vec<Observation> {
        if self.last_pose_ms.is_some_and(|l| t_ms < l) || !(x.is_finite() && y.is_finite()) {
            self.stats.out_of_order += 1;
            return Vec::new();
        }
        self.last_pose_ms = Some(t_ms);
        self.stats.poses += 1;
        let mut out = vec![Observation::Position { t_ms, x, y, yaw }];
        let leave = self.params.radius_m + self.params.leave_margin_m;
        // Leaving the current node (dwelling or arrived).
        match self.state {
            State::Dwelling { node, .. } if self.dist(node, x, y) > leave => {
                self.stats.aborted_dwells += 1;
                self.state = State::Away;
            }
            State::At { node } if self.dist(node, x, y) > leave => self.state = State::Away,
            _ => {}
        }
        if self.state == State::Away
            && let Some(node) = self.node_within_radius(x, y)
        {
            self.state = State::Dwelling {
                node,
                since_ms: t_ms,
            };
            self.dwell_pose_var = (0.0, 0);
        }
        if let (State::Dwelling { .. }, Some(v)) = (self.state, pose_var)
            && v.is_finite()
            && v >= 0.0
        {
            self.dwell_pose_var.0 += v;
            self.dwell_pose_var.1 += 1;
        }
        if let State::Dwelling { node, since_ms } = self.state
            && t_ms >= since_ms + self.params.dwell_ms
        {
            self.state = State::At { node };
            self.stats.arrivals += 1;
            out.push(Observation::Arrival { t_ms, node });
            let window: Vec<i16> = self
                .readings
                .iter()
                .filter(|&&(t, _)| t >= since_ms && t <= t_ms)
                .map(|&(_, d)| d)
                .collect();
            if window.is_empty() {
                self.stats.arrivals_without_rssi += 1;
            } else {
                self.stats.measurements += 1;
                let value = window.iter().map(|&d| f64::from(d)).sum::<f64>() / window.len() as f64;
                out.push(Observation::Measurement {
                    t_ms,
                    node,
                    value,
                    samples: window.len(),
                    window_start_ms: since_ms,
                    window_end_ms: t_ms,
                    pose_var: match self.dwell_pose_var {
                        (_, 0) => 0.0,
                        (sum, n) => sum / f64::from(n),
                    },
                });
            }
        }
        out
    }
}

/// The navigation goal for `node`: its position in `frame`, facing along the way from
/// `from` (the rover's position) to the node, or yaw 0 when `from` is unknown or on it.
pub fn goal_for_node(
    graph: &PatrolGraph,
    node: NodeId,
    frame: &str,
    from: Option<(f64, f64)>,
) -> Option<Goal> {
    let n = graph.nodes().get(node)?;
    let yaw = match from {
        Some((x, y)) if (n.x - x).hypot(n.y - y) > 1e-6 => (n.y - y).atan2(n.x - x),
        _ => 0.0,
    };
    Some(Goal {
        frame_id: frame.to_owned(),
        x: n.x,
        y: n.y,
        yaw,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarmrank_agent::map::{MapFrame, Node, embedded};

    fn two_nodes() -> PatrolGraph {
        let frame = MapFrame {
            image_width_px: 1,
            image_height_px: 1,
            resolution: 1.0,
            offset_x: 0.0,
            offset_y: 0.0,
        };
        let nodes = vec![
            Node {
                id: 0,
                x: 0.0,
                y: 0.0,
            },
            Node {
                id: 1,
                x: 4.0,
                y: 0.0,
            },
        ];
        PatrolGraph::new("two", frame, nodes, Vec::new())
    }

    fn params() -> ArrivalParams {
        ArrivalParams {
            radius_m: 0.5,
            dwell_ms: 1000,
            leave_margin_m: 0.2,
        }
    }

    fn kinds(obs: &[Observation]) -> Vec<&'static str> {
        obs.iter()
            .map(|o| match o {
                Observation::Position { .. } => "position",
                Observation::Arrival { .. } => "arrival",
                Observation::Measurement { .. } => "measurement",
            })
            .collect()
    }

    /// Drives the detector with poses at 10 Hz along `path(t_ms)` and readings at 20 Hz of
    /// `rssi(t_ms)`, for `ms` milliseconds; returns every non-position observation.
    fn drive(
        d: &mut ArrivalDetector,
        ms: u64,
        path: impl Fn(u64) -> (f64, f64),
        rssi: impl Fn(u64) -> Option<i16>,
    ) -> Vec<Observation> {
        let mut out = Vec::new();
        for t in (0..=ms).step_by(50) {
            if let Some(r) = rssi(t) {
                d.on_rssi(t, r);
            }
            if t.is_multiple_of(100) {
                let (x, y) = path(t);
                out.extend(
                    d.on_pose(t, x, y, 0.0)
                        .into_iter()
                        .filter(|o| !matches!(o, Observation::Position { .. })),
                );
            }
        }
        out
    }

    #[test]
    fn arrival_after_dwell_with_mean_rssi_of_the_window() {
        let mut d = ArrivalDetector::new(&two_nodes(), params()).unwrap();
        // Approach node 1 from x = 2 at 1 m/s, then park on it.
        let path = |t: u64| ((2.0 + t as f64 / 1000.0).min(4.0), 0.0);
        // RSSI: -70 while driving far away, then -50/-52 alternating near the node.
        let rssi = |t: u64| {
            Some(if t < 1500 {
                -70
            } else if (t / 50).is_multiple_of(2) {
                -50
            } else {
                -52
            })
        };
        let obs = drive(&mut d, 4000, path, rssi);
        assert_eq!(kinds(&obs), vec!["arrival", "measurement"]);
        // Enters the 0.5 m radius at x = 3.5, t = 1500; declared at t = 2500.
        assert_eq!(
            obs[0],
            Observation::Arrival {
                t_ms: 2500,
                node: 1
            }
        );
        let Observation::Measurement {
            value,
            samples,
            window_start_ms,
            window_end_ms,
            node,
            ..
        } = obs[1]
        else {
            panic!()
        };
        assert_eq!((node, window_start_ms, window_end_ms), (1, 1500, 2500));
        assert_eq!(samples, 21); // 1500, 1550, ..., 2500
        assert!((value - -50.952_380_952).abs() < 1e-6, "{value}");
        assert_eq!(d.at_node(), Some(1));
    }

    #[test]
    fn passing_through_without_dwelling_is_not_an_arrival() {
        let mut d = ArrivalDetector::new(&two_nodes(), params()).unwrap();
        // 2 m/s through node 0 from x = -2 to x = 2: inside (enter at 0.5 m, leave beyond
        // 0.7 m) for 0.6 s, less than the 1 s dwell.
        let obs = drive(
            &mut d,
            2000,
            |t| (-2.0 + 2.0 * t as f64 / 1000.0, 0.0),
            |_| Some(-60),
        );
        assert!(obs.is_empty(), "{obs:?}");
        assert_eq!(d.stats().aborted_dwells, 1);
    }

    #[test]
    fn jitter_at_the_edge_does_not_restart_the_dwell_and_leaving_rearms() {
        let mut d = ArrivalDetector::new(&two_nodes(), params()).unwrap();
        // Sits at 0.45-0.65 m from node 0: entered at 0.45, never beyond radius + margin 0.7.
        let path = |t: u64| {
            (
                if (t / 100).is_multiple_of(2) {
                    0.45
                } else {
                    0.65
                },
                0.0,
            )
        };
        let obs = drive(&mut d, 1500, path, |_| Some(-40));
        assert_eq!(kinds(&obs), vec!["arrival", "measurement"]);
        // Leave (to 2 m), come back and dwell again: a second arrival.
        let mut more = Vec::new();
        more.extend(d.on_pose(1600, 2.0, 0.0, 0.0));
        assert_eq!(d.at_node(), None);
        for t in (1700..=2800).step_by(100) {
            d.on_rssi(t, -41);
            more.extend(d.on_pose(t, 0.1, 0.0, 0.0));
        }
        assert_eq!(kinds(&more).iter().filter(|k| **k == "arrival").count(), 1);
        assert_eq!(d.stats().arrivals, 2);
    }

    #[test]
    fn arrival_without_readings_has_no_measurement() {
        let mut d = ArrivalDetector::new(&two_nodes(), params()).unwrap();
        let obs = drive(&mut d, 1500, |_| (4.0, 0.1), |_| None);
        assert_eq!(kinds(&obs), vec!["arrival"]);
        assert_eq!(d.stats().arrivals_without_rssi, 1);
    }

    #[test]
    fn zero_dwell_arrives_on_the_first_pose_and_nearest_node_wins() {
        let frame = MapFrame {
            image_width_px: 1,
            image_height_px: 1,
            resolution: 1.0,
            offset_x: 0.0,
            offset_y: 0.0,
        };
        let nodes = vec![
            Node {
                id: 0,
                x: 0.0,
                y: 0.0,
            },
            Node {
                id: 1,
                x: 0.6,
                y: 0.0,
            },
        ];
        let g = PatrolGraph::new("close", frame, nodes, Vec::new());
        let p = ArrivalParams {
            dwell_ms: 0,
            ..params()
        };
        let mut d = ArrivalDetector::new(&g, p).unwrap();
        d.on_rssi(0, -33);
        let obs = d.on_pose(0, 0.4, 0.0, 0.0);
        assert_eq!(kinds(&obs), vec!["position", "arrival", "measurement"]);
        assert!(matches!(obs[1], Observation::Arrival { node: 1, .. }));
    }

    #[test]
    fn the_measurement_carries_the_dwell_mean_pose_variance() {
        let mut d = ArrivalDetector::new(&two_nodes(), params()).unwrap();
        // Approaching (outside the radius): its variance is not the dwell's.
        d.on_pose_with_variance(0, 2.0, 0.0, 0.0, Some(9.0));
        d.on_rssi(600, -50);
        d.on_pose_with_variance(500, 0.1, 0.0, 0.0, Some(0.25));
        d.on_pose_with_variance(800, 0.1, 0.0, 0.0, None);
        let obs = d.on_pose_with_variance(1500, 0.1, 0.0, 0.0, Some(0.75));
        let pose_var = obs.iter().find_map(|o| match o {
            Observation::Measurement { pose_var, .. } => Some(*pose_var),
            _ => None,
        });
        assert_eq!(pose_var, Some(0.5), "mean of the dwell's 0.25 and 0.75");
        // Poses without a variance: the reading is attributed as exact.
        let mut d = ArrivalDetector::new(&two_nodes(), params()).unwrap();
        d.on_rssi(100, -50);
        d.on_pose(0, 4.0, 0.0, 0.0);
        let obs = d.on_pose(1200, 4.0, 0.0, 0.0);
        assert!(obs.iter().any(|o| matches!(
            o,
            Observation::Measurement { node: 1, pose_var, .. } if *pose_var == 0.0
        )));
    }

    #[test]
    fn out_of_order_and_bad_input() {
        let mut d = ArrivalDetector::new(&two_nodes(), params()).unwrap();
        d.on_pose(100, 1.0, 1.0, 0.0);
        assert!(d.on_pose(50, 1.0, 1.0, 0.0).is_empty());
        assert!(d.on_pose(200, f64::NAN, 1.0, 0.0).is_empty());
        d.on_rssi(100, -40);
        d.on_rssi(90, -40);
        assert_eq!(d.stats().out_of_order, 3);
        assert!(
            ArrivalDetector::new(
                &two_nodes(),
                ArrivalParams {
                    radius_m: 0.0,
                    ..params()
                }
            )
            .is_err()
        );
    }

    #[test]
    fn patrol_of_the_lobby_measures_every_visited_node() {
        // Drive node to node along the lobby's first four nodes at 0.4 m/s, parking 2 s on
        // each; the parked RSSI reading is a function of the node.
        let g = embedded::load("lobby").unwrap().graph;
        let p = ArrivalParams {
            radius_m: 0.3,
            dwell_ms: 1500,
            leave_margin_m: 0.1,
        };
        let mut d = ArrivalDetector::new(&g, p).unwrap();
        let route = [0usize, 1, 2, 3];
        let mut t = 0u64;
        let mut pos = (g.node(0).x, g.node(0).y);
        let mut obs = Vec::new();
        for &target in &route {
            let (tx, ty) = (g.node(target).x, g.node(target).y);
            loop {
                let (dx, dy) = (tx - pos.0, ty - pos.1);
                let dist = dx.hypot(dy);
                let step = 0.04; // 0.4 m/s at 10 Hz
                if dist <= step {
                    pos = (tx, ty);
                    break;
                }
                pos = (pos.0 + dx / dist * step, pos.1 + dy / dist * step);
                t += 100;
                // on the way the signal is 3 dB below the target node's
                d.on_rssi(t, -43 - target as i16);
                obs.extend(d.on_pose(t, pos.0, pos.1, 0.0));
            }
            for _ in 0..20 {
                t += 100;
                d.on_rssi(t - 50, -40 - target as i16);
                d.on_rssi(t, -40 - target as i16);
                obs.extend(d.on_pose(t, pos.0, pos.1, 0.0));
            }
        }
        let measured: Vec<(NodeId, f64)> = obs
            .iter()
            .filter_map(|o| match o {
                Observation::Measurement { node, value, .. } => Some((*node, *value)),
                _ => None,
            })
            .collect();
        let nodes: Vec<NodeId> = measured.iter().map(|m| m.0).collect();
        assert_eq!(nodes, route.to_vec());
        // The dwell window starts on entering the radius, so readings taken on the last
        // 0.3 m of the approach are part of the mean; the parked readings dominate.
        for (n, v) in measured {
            let parked = -40.0 - n as f64;
            assert!(v <= parked && v > parked - 1.5, "node {n}: {v}");
        }
    }

    #[test]
    fn goals_face_the_node() {
        let g = two_nodes();
        let goal = goal_for_node(&g, 1, "map", Some((4.0, -2.0))).unwrap();
        assert_eq!((goal.x, goal.y, goal.frame_id.as_str()), (4.0, 0.0, "map"));
        assert!((goal.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(goal_for_node(&g, 0, "map", None).unwrap().yaw, 0.0);
        assert!(goal_for_node(&g, 9, "map", None).is_none());
    }
}
