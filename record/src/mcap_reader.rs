//! Reads a recording back into the scene and its frames (for `swarmrank view` and the tests).
//!
//! Only swarmrank's own topics are read; the Foxglove display topics (map, graph, robots,
//! poses, coloured nodes) are derived from them and skipped. A message that does not decode
//! is an error naming its topic and index: a recording is our own output, so a bad message
//! means a damaged file, not a peer to tolerate.
//!
//! Log times count from the scene's time origin (fixed or the wall clock at the start: the
//! scene says which); the steps of log lines and raw readings, which have no step field of
//! their own, are read from them. The collective estimate of recordings made before it had
//! its own schema (a per-robot message marked robot 4294967295) is read as the collective.
//!
//! A ranking is written only when it changed (see [`crate::mcap_writer`]): a step with an
//! estimator's estimate and no ranking message has the last ranking read for it.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use prost::Message as _;

use crate::error::RecordError;
use crate::foxglove_scene::event_of_log;
use crate::frame::{
    EstimatorFrame, FRAME_FORMAT, MetricsFrame, NodeValues, ReadingFrame, RobotPose, RobotValues,
    Scene, StepFrame, VisitFrame,
};
use crate::messages::{self as msg, LEGACY_COLLECTIVE, LEGACY_COLLECTIVE_SCHEMA, from_nan};
use crate::topics::{self, Topic};

/// A whole recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub scene: Scene,
    /// Frames in step order; steps with nothing recorded are absent.
    pub frames: Vec<StepFrame>,
    /// run.json's content, when the run finished.
    pub report: Option<serde_json::Value>,
    /// Messages per topic.
    pub counts: BTreeMap<String, u64>,
    /// Per topic: its schema's name (empty: none) and its message encoding.
    pub channels: BTreeMap<String, (String, String)>,
}

pub fn read_recording(path: &Path) -> Result<Recording, RecordError> {
    let bytes = std::fs::read(path).map_err(|source| RecordError::Io {
        path: PathBuf::from(path),
        source,
    })?;
    parse_recording(&bytes)
}

pub fn parse_recording(bytes: &[u8]) -> Result<Recording, RecordError> {
    let mut r = Reader::default();
    for (index, m) in mcap::MessageStream::new(bytes)?.enumerate() {
        let m = m?;
        let topic = m.channel.topic.as_str();
        *r.counts.entry(topic.to_string()).or_default() += 1;
        let schema = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
        if !r.channels.contains_key(topic) {
            let encoding = m.channel.message_encoding.clone();
            r.channels
                .insert(topic.to_string(), (schema.to_string(), encoding));
        }
        let bad = |reason: String| RecordError::Decode {
            topic: topic.to_string(),
            index: index as u64,
            reason,
        };
        r.take(topic, schema, m.log_time, &m.data).map_err(bad)?;
    }
    r.finish()
}

fn node_values(mean: &[f64], var: &[f64]) -> NodeValues {
    NodeValues {
        mean: mean.iter().map(|v| from_nan(*v)).collect(),
        var: var.iter().map(|v| from_nan(*v)).collect(),
    }
}

#[derive(Default)]
struct Reader {
    scene: Option<Scene>,
    report: Option<serde_json::Value>,
    frames: BTreeMap<u64, StepFrame>,
    counts: BTreeMap<String, u64>,
    channels: BTreeMap<String, (String, String)>,
    /// The (step, estimator) pairs with a ranking message.
    ranked: BTreeSet<(u64, String)>,
}

impl Reader {
    fn frame(&mut self, step: u64) -> &mut StepFrame {
        self.frames.entry(step).or_insert_with(|| StepFrame {
            step,
            ..StepFrame::default()
        })
    }

    fn estimator(&mut self, step: u64, name: &str) -> &mut EstimatorFrame {
        let f = self.frame(step);
        if let Some(i) = f.estimates.iter().position(|e| e.estimator == name) {
            return &mut f.estimates[i];
        }
        f.estimates.push(EstimatorFrame {
            estimator: name.to_string(),
            collective: NodeValues::default(),
            ranking: Vec::new(),
            unknown: Vec::new(),
            robots: Vec::new(),
        });
        f.estimates.last_mut().expect("just pushed")
    }

    /// The step of a log time, on the scene's time origin.
    fn step_at(&self, log_time: u64) -> u64 {
        self.scene.as_ref().map_or(log_time, |s| {
            s.time_base.step_of(log_time, s.step_period_ns)
        })
    }

    fn take(
        &mut self,
        topic: &str,
        schema: &str,
        log_time: u64,
        data: &[u8],
    ) -> Result<(), String> {
        let e = |e: &dyn std::fmt::Display| e.to_string();
        match topics::classify(topic) {
            Topic::Scene => {
                let scene: Scene = serde_json::from_slice(data).map_err(|x| e(&x))?;
                self.scene = Some(scene);
            }
            Topic::Report => {
                self.report = Some(serde_json::from_slice(data).map_err(|x| e(&x))?);
            }
            Topic::Log => {
                let log = foxglove::messages::Log::decode(data).map_err(|x| e(&x))?;
                let step = self.step_at(log_time);
                self.frame(step).events.push(event_of_log(&log));
            }
            Topic::Readings => {
                let r = msg::RssiReading::decode(data).map_err(|x| e(&x))?;
                let reading = ReadingFrame {
                    at_step: self.step_at(log_time),
                    robot: r.robot,
                    dbm: r.rssi_dbm,
                    node: r.at_node.then_some(r.node),
                    x: from_nan(r.x_m),
                    y: from_nan(r.y_m),
                    packet: r.packet,
                };
                self.frame(r.step).readings.push(reading);
            }
            Topic::Visits => {
                let v = msg::Visit::decode(data).map_err(|x| e(&x))?;
                self.frame(v.step).visits.push(VisitFrame {
                    robot: v.robot,
                    node: v.node,
                    value: v.value,
                    truth: v.truth,
                });
            }
            Topic::RobotStates => {
                let s = msg::RobotStates::decode(data).map_err(|x| e(&x))?;
                let n = s.robot.len();
                if [s.x_m.len(), s.y_m.len(), s.target.len(), s.alive.len()] != [n; 4] {
                    return Err(format!("arrays of unequal lengths for {n} robots"));
                }
                let robots = (0..n).map(|i| RobotPose {
                    robot: s.robot[i],
                    x: s.x_m[i],
                    y: s.y_m[i],
                    target: s.target[i],
                    alive: s.alive[i],
                });
                self.frame(s.step).robots.extend(robots);
            }
            Topic::Collective if schema != LEGACY_COLLECTIVE_SCHEMA => {
                let m = msg::SwarmEstimates::decode(data).map_err(|x| e(&x))?;
                let values = node_values(&m.mean, &m.var);
                self.estimator(m.step, &m.estimator).collective = values;
            }
            Topic::RobotEstimates | Topic::Collective => {
                let m = msg::NodeEstimates::decode(data).map_err(|x| e(&x))?;
                let values = node_values(&m.mean, &m.var);
                let est = self.estimator(m.step, &m.estimator);
                if m.robot == LEGACY_COLLECTIVE {
                    est.collective = values;
                } else {
                    est.robots.push(RobotValues {
                        robot: m.robot,
                        values,
                    });
                }
            }
            Topic::Ranking => {
                let m = msg::Ranking::decode(data).map_err(|x| e(&x))?;
                self.ranked.insert((m.step, m.estimator.clone()));
                let est = self.estimator(m.step, &m.estimator);
                est.ranking = m.nodes;
                est.unknown = m.unknown;
            }
            Topic::Metrics => {
                let m = msg::Metrics::decode(data).map_err(|x| e(&x))?;
                self.frame(m.step).metrics.push(MetricsFrame {
                    estimator: m.estimator,
                    max_std: from_nan(m.max_std),
                    unknown_entries: m.unknown_entries,
                    mse_sum: m.mse_sum,
                    spearman: from_nan(m.spearman),
                    kendall: from_nan(m.kendall),
                    topk_precision: from_nan(m.topk_precision),
                });
            }
            Topic::Display | Topic::Other(_) => {}
        }
        Ok(())
    }

    /// Gives every estimate without a ranking message the last ranking of its estimator.
    fn carry_rankings(&mut self) {
        let mut last: HashMap<String, (Vec<u32>, Vec<u32>)> = HashMap::new();
        for (step, f) in &mut self.frames {
            for est in &mut f.estimates {
                if self.ranked.contains(&(*step, est.estimator.clone())) {
                    last.insert(
                        est.estimator.clone(),
                        (est.ranking.clone(), est.unknown.clone()),
                    );
                } else if let Some((r, u)) = last.get(&est.estimator) {
                    est.ranking.clone_from(r);
                    est.unknown.clone_from(u);
                }
            }
        }
    }

    fn finish(mut self) -> Result<Recording, RecordError> {
        self.carry_rankings();
        let scene = self.scene.ok_or(RecordError::Missing(topics::SCENE))?;
        if scene.format != FRAME_FORMAT {
            return Err(RecordError::Format {
                found: scene.format,
                expected: FRAME_FORMAT,
            });
        }
        Ok(Recording {
            scene,
            frames: self.frames.into_values().collect(),
            report: self.report,
            counts: self.counts,
            channels: self.channels,
        })
    }
}
