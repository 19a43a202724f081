//! Writes a run as MCAP: the scene once, then every step's frame, then the report.
//!
//! Log times are the step number × the scene's step period, never the wall clock, so the
//! same seed gives the same bytes. Channels are created on first use (their ids follow the
//! order of first use, which is itself deterministic). Chunks are LZ4-compressed: zstd
//! shrinks more but costs more time per step than the run itself at lockstep speed.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use foxglove::Encode;

use crate::error::RecordError;
use crate::foxglove_scene as fx;
use crate::frame::{EstimatorFrame, NodeValues, Scene, StepFrame};
use crate::messages::{self as msg, COLLECTIVE, or_nan};
use crate::topics;

/// What was written, for the run's report and the benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecordStats {
    pub messages: u64,
    /// Message payload bytes before compression.
    pub payload_bytes: u64,
}

pub struct McapRecorder<W: Write + Seek> {
    writer: mcap::Writer<W>,
    /// Topic → channel id.
    channels: BTreeMap<String, u16>,
    /// Schema name → schema id.
    schemas: BTreeMap<String, u16>,
    scene: Option<Scene>,
    truth_range: (f64, f64),
    sequence: u32,
    buf: Vec<u8>,
    stats: RecordStats,
    last_log_time: u64,
}

impl McapRecorder<BufWriter<File>> {
    /// Creates (or replaces) the file at `path`.
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        let io = |source| RecordError::Io {
            path: PathBuf::from(path),
            source,
        };
        let file = File::create(path).map_err(io)?;
        McapRecorder::new(BufWriter::new(file))
    }
}

impl<W: Write + Seek> McapRecorder<W> {
    pub fn new(out: W) -> Result<Self, RecordError> {
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .profile("")
            .library(concat!("swarmrank-record ", env!("CARGO_PKG_VERSION")));
        Ok(McapRecorder {
            writer: options.create(out)?,
            channels: BTreeMap::new(),
            schemas: BTreeMap::new(),
            scene: None,
            truth_range: (0.0, 1.0),
            sequence: 0,
            buf: Vec::new(),
            stats: RecordStats::default(),
            last_log_time: 0,
        })
    }

    pub fn stats(&self) -> RecordStats {
        self.stats
    }

    fn log_time(&self, step: u64) -> u64 {
        let period = self.scene.as_ref().map_or(1, |s| s.step_period_ns);
        step.saturating_mul(period)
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
                    let id = self.writer.add_schema(&s.name, &s.encoding, &s.data)?;
                    self.schemas.insert(s.name, id);
                    id
                }
            },
        };
        let id = self
            .writer
            .add_channel(schema_id, topic, encoding, &BTreeMap::new())?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    fn put(&mut self, channel_id: u16, log_time: u64) -> Result<(), RecordError> {
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time,
            publish_time: log_time,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.stats.messages += 1;
        self.stats.payload_bytes += self.buf.len() as u64;
        self.last_log_time = self.last_log_time.max(log_time);
        self.writer.write_to_known_channel(&header, &self.buf)?;
        Ok(())
    }

    /// One protobuf message (a Foxglove schema or one of ours).
    fn write<T: Encode>(&mut self, topic: &str, log_time: u64, m: &T) -> Result<(), RecordError> {
        let id = self.channel(topic, T::get_schema(), &T::get_message_encoding())?;
        self.buf.clear();
        m.encode(&mut self.buf)
            .map_err(|e| RecordError::Encode(e.to_string()))?;
        self.put(id, log_time)
    }

    /// One JSON message (the scene and the report: read once, by people too).
    fn write_json<T: serde::Serialize>(
        &mut self,
        topic: &str,
        log_time: u64,
        m: &T,
    ) -> Result<(), RecordError> {
        let id = self.channel(topic, None, "json")?;
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, m).map_err(|e| RecordError::Encode(e.to_string()))?;
        self.put(id, log_time)
    }

    /// The scene, the map and the graph, at time 0. Must come first.
    pub fn scene(&mut self, scene: &Scene) -> Result<(), RecordError> {
        self.scene = Some(scene.clone());
        self.truth_range = fx::truth_range(scene);
        self.write_json(topics::SCENE, 0, scene)?;
        if let Some(image) = &scene.image {
            self.write(topics::MAP, 0, &fx::map_grid(image, 0))?;
        }
        self.write(topics::GRAPH, 0, &fx::graph_scene(scene, 0))
    }

    pub fn step(&mut self, f: &StepFrame) -> Result<(), RecordError> {
        let t = self.log_time(f.step);
        if !f.robots.is_empty() {
            self.write(topics::ROBOTS, t, &fx::robots_scene(&f.robots, t))?;
        }
        for r in &f.robots {
            self.write(&topics::robot_pose(r.robot), t, &fx::robot_pose(r, t))?;
            let state = msg::RobotState {
                step: f.step,
                robot: r.robot,
                x: r.x,
                y: r.y,
                target: r.target,
                alive: r.alive,
            };
            self.write(&topics::robot_state(r.robot), t, &state)?;
        }
        for v in &f.visits {
            let visit = msg::Visit {
                step: f.step,
                robot: v.robot,
                node: v.node,
                value: v.value,
                truth: v.truth,
            };
            self.write(topics::VISITS, t, &visit)?;
        }
        for e in &f.estimates {
            self.estimates(f.step, t, e)?;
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
            };
            self.write(&topics::metrics(&m.estimator), t, &metrics)?;
        }
        for e in &f.events {
            self.write(topics::LOG, t, &fx::log_message(e, t))?;
        }
        Ok(())
    }

    fn estimates(&mut self, step: u64, t: u64, e: &EstimatorFrame) -> Result<(), RecordError> {
        let name = e.estimator.as_str();
        let coll = node_estimates(step, COLLECTIVE, name, &e.collective);
        self.write(&topics::collective(name), t, &coll)?;
        let ranking = msg::Ranking {
            step,
            estimator: name.to_string(),
            nodes: e.ranking.clone(),
            unknown: e.unknown.clone(),
        };
        self.write(&topics::ranking(name), t, &ranking)?;
        if let Some(scene) = &self.scene {
            let update = fx::estimate_scene(scene, e, self.truth_range, t);
            self.write(&topics::nodes(name), t, &update)?;
        }
        for r in &e.robots {
            let m = node_estimates(step, r.robot, name, &r.values);
            self.write(&topics::robot_estimates(r.robot, name), t, &m)?;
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
    ) -> Result<(RecordStats, W), RecordError> {
        if let Some(report) = report {
            let t = self.last_log_time;
            self.write_json(topics::REPORT, t, report)?;
        }
        self.writer.finish()?;
        let mut out = self.writer.into_inner();
        out.flush().map_err(RecordError::Write)?;
        Ok((self.stats, out))
    }
}

fn node_estimates(step: u64, robot: u32, estimator: &str, v: &NodeValues) -> msg::NodeEstimates {
    msg::NodeEstimates {
        step,
        robot,
        estimator: estimator.to_string(),
        mean: v.mean.iter().map(|m| or_nan(*m)).collect(),
        var: v.var.iter().map(|m| or_nan(*m)).collect(),
    }
}
