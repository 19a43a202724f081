//! The rover's run as MCAP (`recording.mcap` in the trial folder): the same [`Scene`] and
//! [`StepFrame`]s that `swarmrank run --mcap` writes, so `swarmrank view` and Foxglove read a
//! rover's trial like a simulated run.
//!
//! * **Time.** The bridge runs on wall time and its agent's steps (`agent.tick_hz`) are too
//!   coarse to order what happens within a step, so a frame's `step` is **milliseconds since
//!   the bridge started**, on the bridge's monotonic clock (the one readings, poses and the
//!   trial CSVs use), and [`STEP_PERIOD_NS`] is one millisecond. By default the scene's time
//!   origin is the wall clock at that start (`--time-origin wall-clock`): log times are Unix
//!   times, and the recording lines up with a rosbag2 recording of the same rover; with the
//!   fixed origin a recording made from the same inputs at the same bridge times is the same
//!   file. Two frames in the same millisecond get consecutive steps (at most a few ms late).
//! * **Raw readings.** Every RSSI reading of the radio goes into the frame after it, with its
//!   own time, the node the rover was at or dwelling at and its last position: the recording
//!   has the readings the visits' dwell means were made of (`/rssi`).
//! * **Scene.** No ground truth on a rover (no survey file is configured in the bridge):
//!   every node's truth is NaN, and so is every visit's.
//! * **Estimates.** The "collective" of each estimator is this robot's own belief (its agent's
//!   telemetry): a rover's bridge knows no other robot's estimates.
//! * **Failures.** An I/O error stops the recording (logged at warn, counted) and never the
//!   robot: the patrol matters more than its film.
//! * **Off the control loop.** Frames are encoded, compressed and written on the recorder's
//!   own low-priority thread ([`ThreadedRecorder`], as `swarmrank launch --mcap` records): a
//!   slow card never holds up the loop. A frame that finds the writer's queue full is
//!   dropped and counted ([`BridgeRecorder::frames_dropped`]), rather than wait.
//! * **The report.** The bridge's summary (the JSON line it prints at the end) goes into the
//!   recording after the last frame, as run.json does for `swarmrank run --mcap`.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use swarmrank_agent::estimate::Estimate;
use swarmrank_agent::machine::EstimatorKind;
use swarmrank_agent::map::MapBundle;
use swarmrank_protocol::frames::Telemetry;
use swarmrank_record::{
    EventFrame, EventLevel, QUEUE_FRAMES, ReadingFrame, RecordError, RecordStats, RobotPose, Scene,
    SceneParams, StepFrame, ThreadedRecorder, ValueUnit, VisitFrame, WriterPriority,
    estimator_frame, scene_of_map,
};

use super::arrival::Observation;
use crate::serial::tracker::RssiReading;

/// One recording step is one millisecond of the bridge's monotonic clock (module docs).
pub const STEP_PERIOD_NS: u64 = 1_000_000;
/// The recording's name in the trial folder.
pub const RECORDING_FILE: &str = "recording.mcap";

/// The scene of a rover's run: map, patrol graph (truth NaN), team size, the swarm's seed.
pub fn bridge_scene(bundle: &MapBundle, team: usize, seed: u64) -> Scene {
    let params = SceneParams {
        seed,
        robots: team.max(1),
        // A rover patrols until it is stopped: no step limit.
        steps: 0,
        step_period_ns: STEP_PERIOD_NS,
        // The bridge records the RSSI (dBm) of each dwell, as its measurements.csv does.
        unit: ValueUnit::Dbm,
    };
    scene_of_map(bundle, |_| f64::NAN, params)
}

/// Collects what happened since the last frame and turns it into one [`StepFrame`]. Pure:
/// the caller passes the clock, so a test drives it with fake times.
#[derive(Debug, Clone)]
pub struct FrameBuilder {
    robot: u32,
    nodes: usize,
    pose: Option<(f64, f64)>,
    pose_new: bool,
    target: Option<u32>,
    visits: Vec<VisitFrame>,
    readings: Vec<ReadingFrame>,
    events: Vec<EventFrame>,
    /// The telemetry last put in a frame (agent step and bytes): unchanged is not repeated.
    last_telemetry: Option<(u64, Vec<u8>)>,
    last_step: Option<u64>,
    /// Telemetry blobs that did not decode or did not fit the map.
    pub telemetry_refused: u64,
}

impl FrameBuilder {
    pub fn new(robot: u32, nodes: usize) -> Self {
        FrameBuilder {
            robot,
            nodes,
            pose: None,
            pose_new: false,
            target: None,
            visits: Vec::new(),
            readings: Vec::new(),
            events: Vec::new(),
            last_telemetry: None,
            last_step: None,
            telemetry_refused: 0,
        }
    }

    /// Positions and measurements of the arrival detector (the measurements the trial's
    /// `measurements.csv` gets: the caller passes the same ones).
    pub fn on_observations(&mut self, obs: &[Observation]) {
        for o in obs {
            match *o {
                Observation::Position { x, y, .. } => {
                    self.pose = Some((x, y));
                    self.pose_new = true;
                }
                Observation::Measurement { node, value, .. } => self.visits.push(VisitFrame {
                    robot: self.robot,
                    node: u32::try_from(node).unwrap_or(u32::MAX),
                    value,
                    truth: f64::NAN,
                }),
                Observation::Arrival { .. } => {}
            }
        }
    }

    /// A raw reading of the radio, taken while the rover was at (or dwelling at) `node`, if
    /// any; its position is the last one given.
    pub fn on_reading(&mut self, r: &RssiReading, node: Option<usize>) {
        self.readings.push(ReadingFrame {
            at_step: r.t_ms,
            robot: self.robot,
            dbm: f64::from(r.dbm),
            node: node.and_then(|n| u32::try_from(n).ok()),
            x: self.pose.map(|p| p.0),
            y: self.pose.map(|p| p.1),
            packet: r.packet,
        });
    }

    /// The navigation target, for the pose's `target`.
    pub fn set_target(&mut self, target: Option<usize>) {
        self.target = target.and_then(|t| u32::try_from(t).ok());
    }

    /// A bridge event (agent restart, rosbridge reconnect), source `process`.
    pub fn event(&mut self, level: EventLevel, text: impl Into<String>) {
        self.events.push(EventFrame {
            level,
            source: "process".into(),
            text: text.into(),
        });
    }

    /// Forgets what was collected (the recording stopped: nothing may pile up).
    pub fn discard(&mut self) {
        self.visits.clear();
        self.readings.clear();
        self.events.clear();
        self.pose_new = false;
    }

    /// The frame at `now_ms` (bridge clock) with the latest telemetry, or `None` when nothing
    /// new happened since the last one.
    pub fn frame(&mut self, now_ms: u64, telemetry: Option<(u64, &[u8])>) -> Option<StepFrame> {
        let fresh = telemetry.filter(|(s, b)| {
            self.last_telemetry
                .as_ref()
                .is_none_or(|(ls, lb)| ls != s || lb.as_slice() != *b)
        });
        let quiet = self.visits.is_empty() && self.readings.is_empty() && self.events.is_empty();
        if fresh.is_none() && !self.pose_new && quiet {
            return None;
        }
        let step = self.last_step.map_or(now_ms, |l| now_ms.max(l + 1));
        self.last_step = Some(step);
        let mut f = StepFrame {
            step,
            visits: std::mem::take(&mut self.visits),
            readings: std::mem::take(&mut self.readings),
            events: std::mem::take(&mut self.events),
            ..StepFrame::default()
        };
        if self.pose_new
            && let Some((x, y)) = self.pose
        {
            self.pose_new = false;
            f.robots.push(RobotPose {
                robot: self.robot,
                x,
                y,
                target: self.target.unwrap_or(u32::MAX),
                alive: true,
            });
        }
        if let Some((s, bytes)) = fresh {
            self.last_telemetry = Some((s, bytes.to_vec()));
            match own_estimates(bytes, self.nodes) {
                Some(t) => f.estimates = estimator_frames(self.robot, &t),
                None => self.telemetry_refused += 1,
            }
        }
        Some(f)
    }
}

/// The telemetry, when it decodes and every estimator has one estimate per node.
fn own_estimates(bytes: &[u8], nodes: usize) -> Option<Telemetry> {
    let t = Telemetry::decode(bytes).ok()?;
    EstimatorKind::ALL
        .iter()
        .all(|k| t.estimates(*k).len() == nodes)
        .then_some(t)
}

/// One frame per estimator; on a rover the collective is the robot's own belief.
fn estimator_frames(robot: u32, t: &Telemetry) -> Vec<swarmrank_record::EstimatorFrame> {
    EstimatorKind::ALL
        .iter()
        .map(|k| {
            let own: &[Estimate] = t.estimates(*k);
            estimator_frame(k.as_str(), own, Some(&[(robot, own)]))
        })
        .collect()
}

/// The MCAP file: written as `FILE.partial`, renamed to `FILE` by [`BridgeRecorder::finish`].
/// After an error it records nothing more; the error is kept for the caller to log once.
pub struct BridgeRecorder {
    path: PathBuf,
    rec: Option<ThreadedRecorder>,
    /// Errors met (at most one stops the recording; finishing may add one).
    pub errors: u64,
    /// Frames dropped because the writer's queue was full.
    pub frames_dropped: u64,
    failure: Option<RecordError>,
}

impl BridgeRecorder {
    /// Starts `path` with its scene. An error here is one like any other: the robot runs
    /// without a recording.
    pub fn start(path: &Path, scene: &Scene) -> Self {
        Self::with_queue(path, scene, QUEUE_FRAMES)
    }

    /// [`Self::start`] with a writer queue of `queue` frames.
    pub fn with_queue(path: &Path, scene: &Scene, queue: usize) -> Self {
        let mut r = BridgeRecorder {
            path: path.to_path_buf(),
            rec: None,
            errors: 0,
            frames_dropped: 0,
            failure: None,
        };
        let started = ThreadedRecorder::create(path, queue, WriterPriority::Low)
            .and_then(|mut rec| rec.scene(scene).map(|_| rec));
        match started {
            Ok(rec) => r.rec = Some(rec),
            Err(e) => r.fail(e),
        }
        r
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether it still records.
    pub fn recording(&self) -> bool {
        self.rec.is_some()
    }

    fn fail(&mut self, e: RecordError) {
        tracing::warn!("recording {} stopped: {e}", self.path.display());
        self.errors += 1;
        self.rec = None;
        self.failure = Some(e);
    }

    /// The error that stopped the recording, once (for the caller's log line).
    pub fn take_failure(&mut self) -> Option<RecordError> {
        self.failure.take()
    }

    /// Queues the frame for the writer; never waits (module docs).
    pub fn step(&mut self, f: StepFrame) {
        let Some(rec) = &mut self.rec else {
            return;
        };
        match rec.try_step(Arc::new(f)) {
            Ok(true) => {}
            Ok(false) => self.frames_dropped += 1,
            Err(e) => self.fail(e),
        }
    }

    /// Writes `report` after the last frame, closes the file and moves it to its name; what
    /// was written. A recording stopped by an error stays `.partial` (it is not whole).
    pub fn finish(&mut self, report: Option<&serde_json::Value>) -> Option<RecordStats> {
        let rec = self.rec.take()?;
        match rec.finish(report) {
            Ok(s) => Some(s),
            Err(e) => {
                self.fail(e);
                None
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarmrank_agent::machine::AgentCounters;
    use swarmrank_agent::map::embedded;
    use swarmrank_protocol::frames::TelemetryRef;

    fn blob(n: usize, known: usize) -> Vec<u8> {
        let mut gbp = vec![Estimate::Unknown; n];
        gbp[known] = Estimate::Known {
            mean: -55.0,
            var: 2.0,
        };
        TelemetryRef {
            simple: &gbp,
            weighted: &gbp,
            gbp: &gbp,
            unaries: &vec![(0.0, 0.0); n],
            kappa: 1.0,
            sigma: 2.0,
            reliability: &[],
            counters: AgentCounters::default(),
        }
        .encode_into(Vec::new())
    }

    fn measurement(node: usize, value: f64) -> Observation {
        Observation::Measurement {
            t_ms: 5,
            node,
            value,
            samples: 3,
            window_start_ms: 0,
            window_end_ms: 5,
            pose_var: 0.0,
        }
    }

    /// Fake telemetry and fake times in, the frames a recording gets out: pose, visits with
    /// NaN truth, the robot's own belief as the collective, nothing when nothing changed.
    #[test]
    fn frames_carry_pose_visits_and_own_estimates_at_the_bridge_clock() {
        let bundle = embedded::load("lobby").unwrap();
        let n = bundle.graph.node_count();
        let scene = bridge_scene(&bundle, 3, 9);
        assert_eq!((scene.robots, scene.steps, scene.seed), (3, 0, 9));
        assert_eq!(scene.nodes.len(), n);
        assert!(scene.nodes.iter().all(|s| s.truth.is_nan()));
        let mut b = FrameBuilder::new(2, n);
        assert!(b.frame(10, None).is_none(), "nothing happened");
        b.on_observations(&[
            Observation::Position {
                t_ms: 1,
                x: 1.5,
                y: 2.5,
                yaw: 0.0,
            },
            Observation::Arrival { t_ms: 5, node: 4 },
            measurement(4, -61.25),
        ]);
        b.set_target(Some(6));
        b.event(EventLevel::Warning, "agent 7 exited");
        let raw = |t_ms, dbm, packet| RssiReading { t_ms, dbm, packet };
        b.on_reading(&raw(6, -61, 1), Some(4));
        b.on_reading(&raw(7, -62, 2), None);
        let t = blob(n, 4);
        let f = b.frame(20, Some((3, &t))).unwrap();
        assert_eq!(f.step, 20);
        assert_eq!(f.robots.len(), 1);
        assert_eq!(
            (f.robots[0].robot, f.robots[0].x, f.robots[0].target),
            (2, 1.5, 6)
        );
        assert_eq!(f.visits.len(), 1);
        assert_eq!((f.visits[0].node, f.visits[0].value), (4, -61.25));
        assert!(f.visits[0].truth.is_nan());
        // The raw readings, each with its time, node and the last position.
        let reading = |at_step, dbm, node, packet| ReadingFrame {
            at_step,
            robot: 2,
            dbm,
            node,
            x: Some(1.5),
            y: Some(2.5),
            packet,
        };
        assert_eq!(
            f.readings,
            [reading(6, -61.0, Some(4), 1), reading(7, -62.0, None, 2)]
        );
        assert_eq!(f.events[0].source, "process");
        let names: Vec<&str> = f.estimates.iter().map(|e| e.estimator.as_str()).collect();
        assert_eq!(names, ["simple", "weighted", "gbp"]);
        for e in &f.estimates {
            assert_eq!(e.collective.mean.len(), n);
            assert_eq!(e.ranking, vec![4]);
            assert_eq!(e.robots.len(), 1);
            assert_eq!(e.robots[0].robot, 2);
            assert_eq!(e.robots[0].values, e.collective);
        }
        // The same telemetry again, nothing else: no frame.
        assert!(b.frame(30, Some((3, &t))).is_none());
        // Two frames in one millisecond get consecutive steps.
        b.on_observations(&[measurement(5, -70.0)]);
        assert_eq!(b.frame(30, Some((3, &t))).unwrap().step, 30);
        b.on_observations(&[measurement(6, -71.0)]);
        let f = b.frame(30, None).unwrap();
        assert_eq!(f.step, 31);
        assert!(f.robots.is_empty() && f.estimates.is_empty());
        // Telemetry that does not fit the map is counted, not recorded.
        let wrong = blob(n + 1, 0);
        let f = b.frame(40, Some((4, &wrong))).unwrap();
        assert!(f.estimates.is_empty());
        assert_eq!(b.telemetry_refused, 1);
    }

    /// The file is `.partial` until finished; a recording that cannot be written is an error
    /// counted, not a panic.
    #[test]
    fn the_recording_is_renamed_when_finished_and_a_bad_path_is_counted() {
        let bundle = embedded::load("lobby").unwrap();
        let scene = bridge_scene(&bundle, 1, 0);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(RECORDING_FILE);
        let mut r = BridgeRecorder::start(&path, &scene);
        assert!(r.recording() && !path.exists());
        let mut b = FrameBuilder::new(0, scene.nodes.len());
        b.on_observations(&[measurement(1, -50.0)]);
        r.step(b.frame(7, None).unwrap());
        let report = serde_json::json!({"robot": 0, "readings": 1});
        assert!(r.finish(Some(&report)).is_some());
        assert_eq!(r.errors, 0);
        let back = swarmrank_record::read_recording(&path).unwrap();
        assert_eq!(back.frames.len(), 1);
        assert_eq!(back.frames[0].step, 7);
        assert_eq!(back.scene.step_period_ns, STEP_PERIOD_NS);
        assert_eq!(back.scene.unit, ValueUnit::Dbm);
        assert_eq!(
            back.report,
            Some(report),
            "the summary is the recording's report"
        );
        let mut bad = BridgeRecorder::start(&dir.path().join("no/such/dir/r.mcap"), &scene);
        assert!(!bad.recording());
        assert!(bad.take_failure().is_some());
        bad.step(StepFrame::default());
        assert!(bad.finish(None).is_none());
        assert_eq!(bad.errors, 1);
    }

    /// A full writer queue drops frames rather than wait; every frame is either in the file or
    /// counted as dropped.
    #[test]
    fn frames_the_writer_cannot_take_are_counted_not_waited_for() {
        let bundle = embedded::load("lobby").unwrap();
        let scene = bridge_scene(&bundle, 1, 0);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(RECORDING_FILE);
        let mut r = BridgeRecorder::with_queue(&path, &scene, 1);
        let mut b = FrameBuilder::new(0, scene.nodes.len());
        for t in 0..300 {
            b.on_observations(&[measurement(1, -50.0)]);
            r.step(b.frame(t, None).unwrap());
        }
        assert!(r.finish(None).is_some());
        let back = swarmrank_record::read_recording(&path).unwrap();
        assert_eq!(back.frames.len() as u64 + r.frames_dropped, 300);
    }
}
