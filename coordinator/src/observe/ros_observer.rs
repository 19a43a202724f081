//! `run`/`launch --rosbridge ws://HOST:PORT`: the run's frames published to a rosbridge v2
//! server through the rover bridge's client ([`RosbridgeClient`], publish-only), as
//! [`super::ros_frames`] decides. The run never waits for the server: at the start the
//! client is given a moment to connect (at most [`CONNECT_WAIT`]); while it is not connected
//! the client backs off and retries, and what the run gives it meanwhile is dropped and
//! counted. run.json's `rosbridge` section says how many messages went out and how many were
//! dropped ([`RosSummary`]).

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use serde::Serialize;
use swarmrank_hardware::bridge::Publication;
use swarmrank_hardware::rosbridge::msg::{RosDistro, RosTime};
use swarmrank_hardware::rosbridge::{ClientEvent, RosbridgeClient, RosbridgeConfig, parse_ws_url};
use swarmrank_record::{Scene, StepFrame};

use super::ros_frames::RosFrames;

/// How long the start waits for a first connection before the run goes on without one.
pub const CONNECT_WAIT: Duration = Duration::from_secs(2);
/// How long the end waits for the last messages to be sent.
pub const FLUSH_WAIT: Duration = Duration::from_secs(2);
/// The highest `--rosbridge-rate-hz` (the rover bridge's bound).
pub use swarmrank_hardware::bridge::ros_out::MAX_RATE_HZ;

/// `--rosbridge`, `--rosbridge-rate-hz`, `--ros-types`.
#[derive(Debug, Clone, PartialEq)]
pub struct RosSettings {
    pub url: String,
    pub rate_hz: f64,
    pub distro: RosDistro,
}

impl RosSettings {
    /// Checks the URL and the rate (before the run starts).
    pub fn check(&self) -> Result<()> {
        parse_ws_url(&self.url).with_context(|| format!("--rosbridge {}", self.url))?;
        anyhow::ensure!(
            self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= MAX_RATE_HZ,
            "--rosbridge-rate-hz {}: must be a number > 0 and <= {MAX_RATE_HZ}",
            self.rate_hz
        );
        Ok(())
    }
}

/// run.json's `rosbridge` section.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RosSummary {
    pub url: String,
    /// `ros1` or `ros2` (type names and time-stamp fields).
    pub ros_types: RosDistro,
    pub rate_hz: f64,
    /// Connections made (0: the server was never reached).
    pub connections: u64,
    /// Messages sent to the server.
    pub published: u64,
    /// Messages given while disconnected (or whose send failed): not sent.
    pub dropped: u64,
}

pub struct RosObserver {
    settings: RosSettings,
    started: Instant,
    /// Set by the scene.
    live: Option<(RosbridgeClient, RosFrames)>,
    last: Option<Arc<StepFrame>>,
    connections: u64,
}

impl RosObserver {
    pub fn new(settings: &RosSettings) -> RosObserver {
        RosObserver {
            settings: settings.clone(),
            started: Instant::now(),
            live: None,
            last: None,
            connections: 0,
        }
    }

    /// Starts the client with the scene's topics and gives it [`CONNECT_WAIT`] to connect.
    pub fn scene(&mut self, scene: &Scene) -> Result<()> {
        let s = &self.settings;
        let frames = RosFrames::new(scene, s.distro, s.rate_hz);
        let config = RosbridgeConfig::publisher(s.url.clone(), s.distro, frames.topics());
        let client = RosbridgeClient::spawn(config)
            .with_context(|| format!("starting the rosbridge client of {}", s.url))?;
        match client.recv_timeout(CONNECT_WAIT) {
            Some(ClientEvent::Connected { .. }) => {
                self.connections += 1;
                eprintln!("rosbridge: publishing to {}", s.url);
            }
            other => {
                let why = match other {
                    Some(ClientEvent::Disconnected { reason, .. }) => reason,
                    _ => format!("no connection within {CONNECT_WAIT:?}"),
                };
                eprintln!(
                    "rosbridge: {} not reached ({why}); the run goes on, retrying in the \
                     background (messages until then are dropped and counted in run.json)",
                    s.url
                );
            }
        }
        self.live = Some((client, frames));
        Ok(())
    }

    fn now_ms(&self) -> u64 {
        self.started.elapsed().as_millis() as u64
    }

    fn send(client: &RosbridgeClient, pubs: Vec<Publication>) {
        for p in pubs {
            client.publish(&p.topic, p.msg);
        }
    }

    /// Counts the connections the client reported (and keeps its event queue short).
    fn drain_events(&mut self) {
        if let Some((client, _)) = &self.live {
            let n = client
                .events()
                .try_iter()
                .filter(|e| matches!(e, ClientEvent::Connected { .. }))
                .count();
            self.connections += n as u64;
        }
    }

    pub fn step(&mut self, frame: &Arc<StepFrame>) {
        let now = self.now_ms();
        if let Some((client, frames)) = &mut self.live {
            let pubs = frames.step(frame, now, RosTime::wall_now());
            if !pubs.is_empty() {
                Self::send(client, pubs);
                self.drain_events();
            }
        }
        self.last = Some(Arc::clone(frame));
    }

    /// Publishes the last step's state, waits (at most [`FLUSH_WAIT`]) for it to go out, stops
    /// the client and says what was published.
    pub fn finish(&mut self) -> RosSummary {
        let now = self.now_ms();
        if let (Some((client, frames)), Some(last)) = (&mut self.live, &self.last) {
            Self::send(client, frames.last(last, now, RosTime::wall_now()));
            client.flush(FLUSH_WAIT);
        }
        self.drain_events();
        let stats = match self.live.take() {
            Some((client, _)) => {
                let stats = client.publish_stats();
                client.stop();
                stats
            }
            None => Default::default(),
        };
        let s = &self.settings;
        eprintln!(
            "rosbridge: {} messages published to {}, {} dropped",
            stats.sent, s.url, stats.dropped
        );
        RosSummary {
            url: s.url.clone(),
            ros_types: s.distro,
            rate_hz: s.rate_hz,
            connections: self.connections,
            published: stats.sent,
            dropped: stats.dropped,
        }
    }
}
