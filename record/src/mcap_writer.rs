//! Writes a run as MCAP: the scene once, then every step's frame, then the report.
//!
//! Log times are the step number × the scene's step period after the scene's time origin
//! ([`crate::time_origin`]): with the fixed origin (a simulation's default) nothing comes from
//! the clock, so the same seed gives the same bytes. Channels are created on first use (their ids follow the
//! order of first use, which is itself deterministic). Chunks are LZ4-compressed unless the
//! caller chooses otherwise ([`ChunkCompression`]: what each costs).
//!
//! What is written at every step, and what less often (the cost of a recording is mostly
//! the number of messages and their bytes, through LZ4 and its checksum):
//! * every frame: each robot's pose (`/robot/N/pose`, Foxglove draws its path from them),
//!   all robots' states in one message (`/robots/state`), the visits, each estimator's
//!   collective estimate with its variance (`/estimates/E`, the swarm's own schema), the
//!   metrics, events and a rover's raw RSSI readings (`/rssi`, each at the time it was
//!   taken) the frame has;
//! * a ranking (`/ranking/E`) when it differs from the last one written for that estimator
//!   (most steps it does not): the reader carries the last one forward;
//! * the two Foxglove scene views derived from the frame (`/robots`, cubes and labels, and
//!   `/nodes/E`, the nodes coloured by estimate) at most once every [`DISPLAY_EVERY`] steps:
//!   at every step they were more than a third of the file and of the writer's time, for
//!   pictures that the poses and estimates at every step already hold.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use foxglove::Encode;

use crate::compression::ChunkCompression;
use crate::error::RecordError;
use crate::foxglove_scene as fx;
use crate::frame::{EstimatorFrame, NodeValues, Scene, StepFrame};
use crate::messages::{self as msg, or_nan};
use crate::sink::{McapSink, MessageMeta, MessageSink};
use crate::topics;

/// What was written, for the run's report and the benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecordStats {
    pub messages: u64,
    /// Message payload bytes before compression.
    pub payload_bytes: u64,
}

/// A topic named by a robot or an estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum TopicKey {
    Pose(u32),
    RobotStates,
    RobotEstimates(u32, u32),
    Collective(u32),
    Ranking(u32),
    Nodes(u32),
    Metrics(u32),
    Robots,
    Visits,
    Readings,
    Log,
}

/// The last ranking written for an estimator.
type RankingKey = (Vec<u32>, Vec<u32>);

/// Turns a run's scene and frames into messages on topics, for one [`MessageSink`].
pub struct Recorder<S: MessageSink> {
    sink: S,
    /// Topic → channel id.
    channels: BTreeMap<String, u16>,
    /// Per-robot and per-estimator topics → channel id, so no topic is formatted per message.
    keyed: HashMap<TopicKey, u16>,
    /// Schema name → schema id.
    schemas: BTreeMap<String, u16>,
    scene: Option<Scene>,
    truth_range: (f64, f64),
    sequence: u32,
    buf: Vec<u8>,
    stats: RecordStats,
    last_log_time: u64,
    display_every: u64,
    /// The steps `/robots` and `/nodes/*` were last written at.
    last_robots: Option<u64>,
    last_nodes: Option<u64>,
    /// Per estimator index: the ranking last written.
    rankings: HashMap<u32, RankingKey>,
    /// The run's configuration, for the metadata record ([`crate::metadata`]).
    config: Option<serde_json::Value>,
    /// The units the messages name, from the scene.
    units: Units,
}

/// The unit strings of the scene's values, as the messages carry them ([`crate::messages`]).
#[derive(Debug, Clone, Default)]
struct Units {
    value: String,
    squared: String,
    difference: String,
}

impl Units {
    fn of(unit: crate::frame::ValueUnit) -> Units {
        Units {
            value: unit.label().into(),
            squared: unit.squared().into(),
            difference: unit.difference().into(),
        }
    }
}

/// The Foxglove scene views (`/robots` and `/nodes/*`) go into the recording at most once
/// every this many steps by default (module docs).
pub const DISPLAY_EVERY: u64 = 10;

/// The recorder of an MCAP file (or any seekable output).
pub type McapRecorder<W> = Recorder<McapSink<W>>;

impl McapRecorder<BufWriter<File>> {
    /// Creates (or replaces) the file at `path`, LZ4-compressed.
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        McapRecorder::create_with(path, ChunkCompression::default())
    }

    /// [`Self::create`] with chunks compressed with `compression`.
    pub fn create_with(path: &Path, compression: ChunkCompression) -> Result<Self, RecordError> {
        let io = |source| RecordError::Io {
            path: PathBuf::from(path),
            source,
        };
        let file = File::create(path).map_err(io)?;
        McapRecorder::with_compression(BufWriter::new(file), compression)
    }
}

impl<W: Write + Seek> McapRecorder<W> {
    pub fn new(out: W) -> Result<Self, RecordError> {
        McapRecorder::with_compression(out, ChunkCompression::default())
    }

    /// A recorder whose chunks are compressed with `compression`.
    pub fn with_compression(out: W, compression: ChunkCompression) -> Result<Self, RecordError> {
        Ok(Recorder::to_sink(McapSink::new(out, compression)?))
    }
}

impl<S: MessageSink> Recorder<S> {
    /// A recorder that puts its messages into `sink`.
    pub fn to_sink(sink: S) -> Self {
        Recorder {
            sink,
            channels: BTreeMap::new(),
            keyed: HashMap::new(),
            schemas: BTreeMap::new(),
            scene: None,
            truth_range: (0.0, 1.0),
            sequence: 0,
            buf: Vec::new(),
            stats: RecordStats::default(),
            last_log_time: 0,
            display_every: DISPLAY_EVERY,
            last_robots: None,
            last_nodes: None,
            rankings: HashMap::new(),
            config: None,
            units: Units::default(),
        }
    }

    /// Puts the run's configuration (JSON) into the metadata record the scene writes.
    pub fn with_config(mut self, config: serde_json::Value) -> Self {
        self.config = Some(config);
        self
    }

    /// Writes the scene views at most every `n` steps (at least 1).
    pub fn with_display_every(mut self, n: u64) -> Self {
        self.display_every = n.max(1);
        self
    }

    /// Whether a view last written at `last` is due again at `step`.
    fn due(&self, last: Option<u64>, step: u64) -> bool {
        last.is_none_or(|l| step >= l.saturating_add(self.display_every))
    }

    pub fn stats(&self) -> RecordStats {
        self.stats
    }

    fn log_time(&self, step: u64) -> u64 {
        match &self.scene {
            Some(s) => s.time_base.log_time(step, s.step_period_ns),
            None => step,
        }
    }

    fn channel(
        &mut self,
        topic: &str,
        schema: Option<foxglove::Schema>,
        encoding: &str,
    ) -> Result<u16, RecordError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let schema_id = match schema {
            None => 0,
            Some(s) => match self.schemas.get(&s.name) {
                Some(&id) => id,
                None => {
                    let id = self.sink.add_schema(&s.name, &s.encoding, &s.data)?;
                    self.schemas.insert(s.name, id);
                    id
                }
            },
        };
        let id = self.sink.add_channel(schema_id, topic, encoding)?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    fn put(&mut self, channel_id: u16, log_time: u64) -> Result<(), RecordError> {
        let meta = MessageMeta {
            channel: channel_id,
            sequence: self.sequence,
            log_time,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.stats.messages += 1;
        self.stats.payload_bytes += self.buf.len() as u64;
        self.last_log_time = self.last_log_time.max(log_time);
        self.sink.message(&meta, &self.buf)?;
        Ok(())
    }

    /// One protobuf message (a Foxglove schema or one of ours) on a topic written once.
    fn write<T: Encode>(&mut self, topic: &str, log_time: u64, m: &T) -> Result<(), RecordError> {
        let id = self.channel(topic, T::get_schema(), &T::get_message_encoding())?;
        self.put_encoded(id, log_time, |b| m.encode(b).map_err(|e| e.to_string()))
    }

    /// `encode` into the reused buffer, then [`Self::put`] on channel `id`.
    fn put_encoded(
        &mut self,
        id: u16,
        log_time: u64,
        encode: impl FnOnce(&mut Vec<u8>) -> Result<(), String>,
    ) -> Result<(), RecordError> {
        self.buf.clear();
        encode(&mut self.buf).map_err(RecordError::Encode)?;
        self.put(id, log_time)
    }

    /// [`Self::write_keyed`] for swarmrank's own messages ([`crate::messages`]): the channel's
    /// schema is the foxglove derive's, the bytes are prost's. Both derives agree field by
    /// field (tested there); prost writes repeated numbers packed, which proto3 (the schema's
    /// syntax) makes the default and every reader accepts, where the foxglove derive tags each
    /// element: the estimates' arrays are a third of the bytes and most of the encoding time.
    fn write_own<T: Encode + prost::Message>(
        &mut self,
        key: TopicKey,
        topic: impl FnOnce() -> String,
        log_time: u64,
        m: &T,
    ) -> Result<(), RecordError> {
        let id = self.keyed_channel::<T>(key, topic)?;
        self.put_encoded(id, log_time, |b| {
            prost::Message::encode(m, b).map_err(|e| e.to_string())
        })
    }

    /// The channel of a keyed topic, made the first time.
    fn keyed_channel<T: Encode>(
        &mut self,
        key: TopicKey,
        topic: impl FnOnce() -> String,
    ) -> Result<u16, RecordError> {
        if let Some(&id) = self.keyed.get(&key) {
            return Ok(id);
        }
        let id = self.channel(&topic(), T::get_schema(), &T::get_message_encoding())?;
        self.keyed.insert(key, id);
        Ok(id)
    }

    /// [`Self::write`] on a keyed topic, whose name `topic` makes only the first time.
    fn write_keyed<T: Encode>(
        &mut self,
        key: TopicKey,
        topic: impl FnOnce() -> String,
        log_time: u64,
        m: &T,
    ) -> Result<(), RecordError> {
        let id = self.keyed_channel::<T>(key, topic)?;
        self.put_encoded(id, log_time, |b| m.encode(b).map_err(|e| e.to_string()))
    }

    /// One JSON message (the scene and the report: read once, by people too).
    fn write_json<T: serde::Serialize>(
        &mut self,
        topic: &str,
        log_time: u64,
        m: &T,
    ) -> Result<(), RecordError> {
        let id = self.channel(topic, None, "json")?;
        self.put_encoded(id, log_time, |b| {
            serde_json::to_writer(b, m).map_err(|e| e.to_string())
        })
    }

    /// The scene, the map and the graph, at step 0 (log time 0 with the fixed origin). Must
    /// come first.
    pub fn scene(&mut self, scene: &Scene) -> Result<(), RecordError> {
        self.scene = Some(scene.clone());
        self.units = Units::of(scene.unit);
        self.truth_range = fx::truth_range(scene);
        let t = self.log_time(0);
        self.write_json(topics::SCENE, t, scene)?;
        let meta = crate::metadata::recording_metadata(scene, self.config.as_ref());
        self.sink.metadata(crate::metadata::METADATA_NAME, &meta)?;
        if let Some(image) = &scene.image {
            self.write(topics::MAP, t, &fx::map_grid(image, t))?;
        }
        self.write(topics::GRAPH, t, &fx::graph_scene(scene, t))
    }

    pub fn step(&mut self, f: &StepFrame) -> Result<(), RecordError> {
        let t = self.log_time(f.step);
        if !f.robots.is_empty() && self.due(self.last_robots, f.step) {
            self.last_robots = Some(f.step);
            let scene = fx::robots_scene(&f.robots, t);
            self.write_keyed(TopicKey::Robots, || topics::ROBOTS.into(), t, &scene)?;
        }
        for r in &f.robots {
            let pose = fx::robot_pose(r, t);
            self.write_keyed(
                TopicKey::Pose(r.robot),
                || topics::robot_pose(r.robot),
                t,
                &pose,
            )?;
        }
        if !f.robots.is_empty() {
            let states = robot_states(f);
            let topic = || topics::ROBOT_STATES.into();
            self.write_own(TopicKey::RobotStates, topic, t, &states)?;
        }
        for v in &f.visits {
            let visit = msg::Visit {
                step: f.step,
                robot: v.robot,
                node: v.node,
                value: v.value,
                truth: v.truth,
                unit: self.units.value.clone(),
            };
            self.write_own(TopicKey::Visits, || topics::VISITS.into(), t, &visit)?;
        }
        for r in &f.readings {
            let reading = msg::RssiReading {
                step: f.step,
                robot: r.robot,
                rssi_dbm: r.dbm,
                at_node: r.node.is_some(),
                node: r.node.unwrap_or(0),
                x_m: or_nan(r.x),
                y_m: or_nan(r.y),
                packet: r.packet,
            };
            let at = self.log_time(r.at_step);
            self.write_own(TopicKey::Readings, || topics::READINGS.into(), at, &reading)?;
        }
        let nodes = !f.estimates.is_empty() && self.due(self.last_nodes, f.step);
        if nodes {
            self.last_nodes = Some(f.step);
        }
        for e in &f.estimates {
            let k = self.estimator_index(&e.estimator);
            self.estimates(f.step, t, k, e, nodes)?;
        }
        for m in &f.metrics {
            let metrics = msg::Metrics {
                step: f.step,
                estimator: m.estimator.clone(),
                max_std: or_nan(m.max_std),
                unknown_entries: m.unknown_entries,
                mse_sum: m.mse_sum,
                spearman: or_nan(m.spearman),
                kendall: or_nan(m.kendall),
                topk_precision: or_nan(m.topk_precision),
                max_std_unit: self.units.difference.clone(),
                mse_sum_unit: self.units.squared.clone(),
            };
            let k = self.estimator_index(&m.estimator);
            self.write_own(
                TopicKey::Metrics(k),
                || topics::metrics(&m.estimator),
                t,
                &metrics,
            )?;
        }
        for e in &f.events {
            let log = fx::log_message(e, t);
            self.write_keyed(TopicKey::Log, || topics::LOG.into(), t, &log)?;
        }
        Ok(())
    }

    /// The estimator's index in the scene (topics are keyed by it); unknown names get one
    /// past the scene's.
    fn estimator_index(&self, name: &str) -> u32 {
        let list = self
            .scene
            .as_ref()
            .map_or(&[][..], |s| s.estimators.as_slice());
        let i = list.iter().position(|e| e == name).unwrap_or(list.len());
        u32::try_from(i).unwrap_or(u32::MAX)
    }

    fn estimates(
        &mut self,
        step: u64,
        t: u64,
        k: u32,
        e: &EstimatorFrame,
        nodes: bool,
    ) -> Result<(), RecordError> {
        let name = e.estimator.as_str();
        let coll = msg::SwarmEstimates {
            step,
            estimator: name.to_string(),
            mean: nan_for_unknown(&e.collective.mean),
            var: nan_for_unknown(&e.collective.var),
            unit: self.units.value.clone(),
            var_unit: self.units.squared.clone(),
        };
        self.write_own(
            TopicKey::Collective(k),
            || topics::collective(name),
            t,
            &coll,
        )?;
        let same = self
            .rankings
            .get(&k)
            .is_some_and(|(r, u)| *r == e.ranking && *u == e.unknown);
        if !same {
            let ranking = msg::Ranking {
                step,
                estimator: name.to_string(),
                nodes: e.ranking.clone(),
                unknown: e.unknown.clone(),
            };
            self.write_own(TopicKey::Ranking(k), || topics::ranking(name), t, &ranking)?;
            self.rankings.insert(k, (ranking.nodes, ranking.unknown));
        }
        if nodes && let Some(scene) = &self.scene {
            let update = fx::estimate_scene(scene, e, self.truth_range, t);
            self.write_keyed(TopicKey::Nodes(k), || topics::nodes(name), t, &update)?;
        }
        for r in &e.robots {
            let m = node_estimates(step, r.robot, name, &r.values, &self.units);
            let topic = || topics::robot_estimates(r.robot, name);
            self.write_own(TopicKey::RobotEstimates(r.robot, k), topic, t, &m)?;
        }
        Ok(())
    }

    /// The run's report (run.json's content) after the last step, then the file's summary.
    pub fn finish(self, report: Option<&serde_json::Value>) -> Result<RecordStats, RecordError> {
        self.finish_into(report).map(|(stats, _)| stats)
    }

    /// [`Self::finish`], giving the output back (for in-memory recordings).
    pub fn finish_into(
        mut self,
        report: Option<&serde_json::Value>,
    ) -> Result<(RecordStats, S::Output), RecordError> {
        if let Some(report) = report {
            let t = self.last_log_time;
            self.write_json(topics::REPORT, t, report)?;
        }
        let out = self.sink.finish()?;
        Ok((self.stats, out))
    }
}

fn node_estimates(
    step: u64,
    robot: u32,
    estimator: &str,
    v: &NodeValues,
    units: &Units,
) -> msg::NodeEstimates {
    msg::NodeEstimates {
        step,
        robot,
        estimator: estimator.to_string(),
        mean: nan_for_unknown(&v.mean),
        var: nan_for_unknown(&v.var),
        unit: units.value.clone(),
        var_unit: units.squared.clone(),
    }
}

fn nan_for_unknown(v: &[Option<f64>]) -> Vec<f64> {
    v.iter().map(|m| or_nan(*m)).collect()
}

/// All robots of a frame in one message.
fn robot_states(f: &StepFrame) -> msg::RobotStates {
    let r = &f.robots;
    msg::RobotStates {
        step: f.step,
        robot: r.iter().map(|p| p.robot).collect(),
        x_m: r.iter().map(|p| p.x).collect(),
        y_m: r.iter().map(|p| p.y).collect(),
        target: r.iter().map(|p| p.target).collect(),
        alive: r.iter().map(|p| p.alive).collect(),
    }
}
