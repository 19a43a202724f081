//! A mock rosbridge v2 server on 127.0.0.1 (an ephemeral port) driving an emulated rover:
//! it accepts `subscribe` / `unsubscribe` / `advertise` / `publish`, moves the rover in a
//! straight line towards the latest goal published on the goal topic at a set speed, and
//! publishes the pose topic (Odometry or PoseWithCovarianceStamped, ROS 1 or ROS 2 style) at
//! a set rate to every client subscribed to it.
//!
//! It records what clients advertise and what they publish on topics other than the goal
//! topic ([`MockRosbridge::advertised`], [`MockRosbridge::published`]; the newest
//! [`MockRosbridge::RECORD_LIMIT`] publishes), so tests can check what a client sent to ROS.
//!
//! Test hooks (docs/hardware.md, the mock): a subscribe to an unknown topic gets an error `status`; a
//! `status` warning can be injected every N pose messages; covariances can carry bare `NaN`
//! tokens; publishing can be paused (stale pose); all connections can be dropped (reconnect).
//!
//! Everything binds to 127.0.0.1 only, and every thread stops on [`MockRosbridge::stop`] (or
//! drop) within a few tens of milliseconds.

use std::io;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tungstenite::{Message, WebSocket};

use super::fake_xbee::SharedPosition;
use crate::rosbridge::msg::{
    self, ClientOp, PoseMsgType, PoseSample, RosDistro, RosTime, parse_client_op, parse_goal,
    type_matches,
};

/// Mock settings.
#[derive(Debug, Clone, PartialEq)]
pub struct MockRosbridgeConfig {
    pub pose_topic: String,
    pub pose_type: PoseMsgType,
    /// Stamp style and type-name style of what the mock publishes.
    pub distro: RosDistro,
    pub goal_topic: String,
    /// Pose messages per second.
    pub rate_hz: f64,
    /// Rover speed towards its goal, m/s (a Leo Rover tops out at 0.4).
    pub speed_mps: f64,
    pub start: (f64, f64),
    /// Frame id of published poses.
    pub frame_id: String,
    /// Write the covariance diagonal as bare `NaN` tokens.
    pub nan_covariance: bool,
    /// Send a `status` warning after every N pose messages (None: never).
    pub status_every: Option<u64>,
}

impl Default for MockRosbridgeConfig {
    fn default() -> Self {
        MockRosbridgeConfig {
            pose_topic: "/merged_odom".into(),
            pose_type: PoseMsgType::Odometry,
            distro: RosDistro::Ros2,
            goal_topic: "/goal_pose".into(),
            rate_hz: 10.0,
            speed_mps: 0.4,
            start: (0.0, 0.0),
            frame_id: "map".into(),
            nan_covariance: false,
            status_every: None,
        }
    }
}

/// A `publish` a client sent on a topic other than the goal topic.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedPublish {
    /// Since the mock started.
    pub at: Duration,
    pub topic: String,
    pub msg: serde_json::Value,
}

#[derive(Debug, Default)]
struct Recorded {
    advertised: Vec<(String, String)>,
    published: std::collections::VecDeque<RecordedPublish>,
}

#[derive(Debug, Clone, Copy, Default)]
struct Rover {
    yaw: f64,
    speed: f64,
    goal: Option<(f64, f64)>,
}

/// Counters of the mock.
#[derive(Debug, Default)]
pub struct MockStats {
    pub connections: AtomicU64,
    pub subscribes: AtomicU64,
    pub advertises: AtomicU64,
    pub goals: AtomicU64,
    /// Publishes on other topics than the goal topic (all of them, also those no longer kept).
    pub publishes: AtomicU64,
    pub poses_sent: AtomicU64,
    pub errors_sent: AtomicU64,
}

struct Shared {
    config: MockRosbridgeConfig,
    position: SharedPosition,
    rover: Mutex<Rover>,
    stop: AtomicBool,
    publishing: AtomicBool,
    /// Bumped by [`MockRosbridge::drop_connections`]; sessions of an older generation end.
    generation: AtomicU64,
    stats: MockStats,
    started: Instant,
    recorded: Mutex<Recorded>,
}

/// A running mock server.
pub struct MockRosbridge {
    addr: SocketAddr,
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
}

/// The sentinel written in place of NaN before the text is patched.
const NAN_SENTINEL: f64 = 1.234_567_89e300;

impl MockRosbridge {
    /// Binds 127.0.0.1:0 and starts the accept and simulation threads.
    pub fn start(config: MockRosbridgeConfig) -> io::Result<MockRosbridge> {
        Self::start_with_position(
            config.clone(),
            SharedPosition::new(config.start.0, config.start.1),
        )
    }

    /// As [`MockRosbridge::start`], moving the given shared position (e.g. the one a fake XBee
    /// senses). The position is reset to `config.start`.
    pub fn start_with_position(
        config: MockRosbridgeConfig,
        position: SharedPosition,
    ) -> io::Result<MockRosbridge> {
        position.set(config.start.0, config.start.1);
        let listener = TcpListener::bind(("127.0.0.1", 0))?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let shared = Arc::new(Shared {
            config,
            position,
            rover: Mutex::new(Rover::default()),
            stop: AtomicBool::new(false),
            publishing: AtomicBool::new(true),
            generation: AtomicU64::new(0),
            stats: MockStats::default(),
            started: Instant::now(),
            recorded: Mutex::new(Recorded::default()),
        });
        let s1 = shared.clone();
        let accept = std::thread::Builder::new()
            .name("mock-rosbridge-accept".into())
            .spawn(move || accept_loop(listener, s1))?;
        let s2 = shared.clone();
        let sim = std::thread::Builder::new()
            .name("mock-rosbridge-sim".into())
            .spawn(move || sim_loop(s2))?;
        Ok(MockRosbridge {
            addr,
            shared,
            threads: vec![accept, sim],
        })
    }

    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// `ws://127.0.0.1:<port>`.
    pub fn url(&self) -> String {
        format!("ws://{}", self.addr)
    }

    /// The emulated rover's position.
    pub fn position(&self) -> SharedPosition {
        self.shared.position.clone()
    }

    /// The latest goal received.
    pub fn goal(&self) -> Option<(f64, f64)> {
        lock(&self.shared.rover).goal
    }

    pub fn stats(&self) -> &MockStats {
        &self.shared.stats
    }

    /// Publishes kept by [`MockRosbridge::published`]: the newest ones, bounded memory.
    pub const RECORD_LIMIT: usize = 4096;

    /// Every `advertise` received, `(topic, type)`, in order (reconnects advertise again).
    pub fn advertised(&self) -> Vec<(String, String)> {
        lock(&self.shared.recorded).advertised.clone()
    }

    /// The publishes received on `topic` (not the goal topic), oldest first.
    pub fn published(&self, topic: &str) -> Vec<RecordedPublish> {
        lock(&self.shared.recorded)
            .published
            .iter()
            .filter(|p| p.topic == topic)
            .cloned()
            .collect()
    }

    /// Pauses or resumes pose publishing (the client should then report a stale pose).
    pub fn set_publishing(&self, on: bool) {
        self.shared.publishing.store(on, Ordering::Relaxed);
    }

    /// Closes every open connection (the client should reconnect and re-subscribe).
    pub fn drop_connections(&self) {
        self.shared.generation.fetch_add(1, Ordering::Relaxed);
    }

    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for MockRosbridge {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

fn accept_loop(listener: TcpListener, shared: Arc<Shared>) {
    let mut sessions: Vec<JoinHandle<()>> = Vec::new();
    while !shared.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                shared.stats.connections.fetch_add(1, Ordering::Relaxed);
                let s = shared.clone();
                if let Ok(h) = std::thread::Builder::new()
                    .name("mock-rosbridge-session".into())
                    .spawn(move || session(stream, s))
                {
                    sessions.push(h);
                }
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(10));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(10)),
        }
        sessions.retain(|h| !h.is_finished());
    }
    for h in sessions {
        let _ = h.join();
    }
}

fn sim_loop(shared: Arc<Shared>) {
    let dt = 0.01;
    let mut last = Instant::now();
    while !shared.stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_secs_f64(dt));
        let now = Instant::now();
        let step = now.duration_since(last).as_secs_f64();
        last = now;
        let mut r = lock(&shared.rover);
        let (x, y) = shared.position.get();
        let Some((gx, gy)) = r.goal else {
            r.speed = 0.0;
            continue;
        };
        let (dx, dy) = (gx - x, gy - y);
        let dist = dx.hypot(dy);
        let max = shared.config.speed_mps * step;
        if dist <= max {
            shared.position.set(gx, gy);
            r.speed = 0.0;
        } else {
            shared
                .position
                .set(x + dx / dist * max, y + dy / dist * max);
            r.yaw = dy.atan2(dx);
            r.speed = shared.config.speed_mps;
        }
    }
}

fn pose_text(shared: &Shared) -> String {
    let c = &shared.config;
    let (x, y) = shared.position.get();
    let r = *lock(&shared.rover);
    let pose = PoseSample {
        stamp: Some(RosTime::wall_now()),
        frame_id: c.frame_id.clone(),
        x,
        y,
        yaw: r.yaw,
        pose_var: None,
    };
    let mut cov = [0.0; 36];
    for i in 0..6 {
        cov[i * 7] = if c.nan_covariance { NAN_SENTINEL } else { 0.01 };
    }
    let m = msg::pose_message(c.pose_type, &pose, c.distro, &cov, r.speed);
    let text = msg::publish(None, &c.pose_topic, m);
    if c.nan_covariance {
        text.replace(&serde_json::json!(NAN_SENTINEL).to_string(), "NaN")
    } else {
        text
    }
}

struct Session {
    ws: WebSocket<TcpStream>,
    subscribed: bool,
    /// Topics this connection advertised: a publish elsewhere (but the goal) is an error.
    advertised: Vec<String>,
}

impl Session {
    fn send(&mut self, text: String) -> bool {
        self.ws.send(Message::text(text)).is_ok()
    }
}

fn session(stream: TcpStream, shared: Arc<Shared>) {
    let generation = shared.generation.load(Ordering::Relaxed);
    let _ = stream.set_nodelay(true);
    if stream.set_nonblocking(false).is_err()
        || stream
            .set_read_timeout(Some(Duration::from_secs(2)))
            .is_err()
    {
        return;
    }
    let Ok(ws) = tungstenite::accept(stream) else {
        return;
    };
    if ws
        .get_ref()
        .set_read_timeout(Some(Duration::from_millis(5)))
        .is_err()
    {
        return;
    }
    let mut s = Session {
        ws,
        subscribed: false,
        advertised: Vec::new(),
    };
    let period = Duration::from_secs_f64(1.0 / shared.config.rate_hz.max(0.1));
    let mut next = Instant::now();
    let mut sent: u64 = 0;
    loop {
        if shared.stop.load(Ordering::Relaxed)
            || shared.generation.load(Ordering::Relaxed) != generation
        {
            let _ = s.ws.close(None);
            let _ = s.ws.flush();
            return;
        }
        match s.ws.read() {
            Ok(Message::Text(t)) => {
                if !handle_op(&mut s, &shared, t.as_str()) {
                    return;
                }
            }
            Ok(Message::Close(_)) => return,
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) => {}
            Err(_) => return,
        }
        let now = Instant::now();
        if now >= next {
            next += period;
            if next < now {
                next = now + period;
            }
            if s.subscribed && shared.publishing.load(Ordering::Relaxed) {
                if !s.send(pose_text(&shared)) {
                    return;
                }
                shared.stats.poses_sent.fetch_add(1, Ordering::Relaxed);
                sent += 1;
                if let Some(n) = shared.config.status_every
                    && n > 0
                    && sent.is_multiple_of(n)
                    && !s.send(msg::status("warning", "mock: a warning mid-stream", None))
                {
                    return;
                }
            }
        }
    }
}

/// Handles one client operation; false when the connection should end.
fn handle_op(s: &mut Session, shared: &Shared, text: &str) -> bool {
    let c = &shared.config;
    let error = |s: &mut Session, m: String, id: Option<&str>| {
        shared.stats.errors_sent.fetch_add(1, Ordering::Relaxed);
        s.send(msg::status("error", &m, id))
    };
    let op = match parse_client_op(text) {
        Ok(op) => op,
        Err(e) => return error(s, format!("cannot parse request: {e}"), None),
    };
    match op {
        ClientOp::Subscribe {
            id,
            topic,
            type_name,
        } => {
            if topic != c.pose_topic {
                return error(s, format!("topic {topic} does not exist"), id.as_deref());
            }
            let (pkg, name) = match c.pose_type {
                PoseMsgType::Odometry => ("nav_msgs", "Odometry"),
                PoseMsgType::PoseWithCovarianceStamped => {
                    ("geometry_msgs", "PoseWithCovarianceStamped")
                }
            };
            if let Some(t) = type_name
                && !type_matches(&t, pkg, name)
            {
                return error(
                    s,
                    format!("{topic} has type {pkg}/{name}, not {t}"),
                    id.as_deref(),
                );
            }
            shared.stats.subscribes.fetch_add(1, Ordering::Relaxed);
            s.subscribed = true;
            true
        }
        ClientOp::Unsubscribe { topic, .. } => {
            if topic == c.pose_topic {
                s.subscribed = false;
            }
            true
        }
        ClientOp::Advertise {
            id,
            topic,
            type_name,
        } => {
            if topic == c.goal_topic && !type_matches(&type_name, "geometry_msgs", "PoseStamped") {
                return error(
                    s,
                    format!("{topic} has type geometry_msgs/PoseStamped, not {type_name}"),
                    id.as_deref(),
                );
            }
            shared.stats.advertises.fetch_add(1, Ordering::Relaxed);
            if !s.advertised.contains(&topic) {
                s.advertised.push(topic.clone());
            }
            lock(&shared.recorded).advertised.push((topic, type_name));
            true
        }
        ClientOp::Unadvertise { topic, .. } => {
            s.advertised.retain(|t| *t != topic);
            true
        }
        ClientOp::Publish { id, topic, msg } => {
            if topic != c.goal_topic {
                if !s.advertised.contains(&topic) {
                    let m = format!("publish on {topic}, which this client did not advertise");
                    return error(s, m, id.as_deref());
                }
                shared.stats.publishes.fetch_add(1, Ordering::Relaxed);
                let mut r = lock(&shared.recorded);
                if r.published.len() >= MockRosbridge::RECORD_LIMIT {
                    r.published.pop_front();
                }
                r.published.push_back(RecordedPublish {
                    at: shared.started.elapsed(),
                    topic,
                    msg,
                });
                return true;
            }
            match parse_goal(&msg) {
                Ok(g) => {
                    shared.stats.goals.fetch_add(1, Ordering::Relaxed);
                    lock(&shared.rover).goal = Some((g.x, g.y));
                    true
                }
                Err(e) => error(s, format!("bad goal: {e}"), id.as_deref()),
            }
        }
        ClientOp::Other { id, op } => s.send(msg::status(
            "warning",
            &format!("mock rosbridge does not implement op {op:?}"),
            id.as_deref(),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_covariance_is_written_as_bare_tokens_and_still_parses() {
        let shared = Shared {
            config: MockRosbridgeConfig {
                nan_covariance: true,
                ..MockRosbridgeConfig::default()
            },
            position: SharedPosition::new(1.0, 2.0),
            rover: Mutex::new(Rover::default()),
            stop: AtomicBool::new(false),
            publishing: AtomicBool::new(true),
            generation: AtomicU64::new(0),
            stats: MockStats::default(),
            started: Instant::now(),
            recorded: Mutex::new(Recorded::default()),
        };
        let t = pose_text(&shared);
        assert_eq!(t.matches("NaN").count(), 6, "{t}");
        assert!(serde_json::from_str::<serde_json::Value>(&t).is_err());
        let m = crate::rosbridge::msg::parse_server_message(&t).unwrap();
        let crate::rosbridge::msg::ServerMessage::Publish { msg, .. } = m else {
            panic!()
        };
        let p = crate::rosbridge::msg::parse_pose(&msg).unwrap();
        assert_eq!((p.x, p.y), (1.0, 2.0));
    }
}
