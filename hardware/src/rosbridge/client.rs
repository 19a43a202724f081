//! The rosbridge v2 client: one thread that connects (plain `ws://`, no TLS), advertises the
//! goal topic (and any [`RosbridgeConfig::advertise`] topics), subscribes to the pose topic,
//! forwards poses and status messages, publishes goals and other messages, reports a stale
//! pose, and reconnects with exponential backoff when the socket closes — re-advertising,
//! re-subscribing and re-sending the latest goal. Other messages are not queued while
//! disconnected (they are state, the next one supersedes them): they are dropped and counted. The message logic lives in
//! [`super::msg`] and the timing in [`super::timing`]; this file only does the I/O.

use std::io;
use std::net::{TcpStream, ToSocketAddrs};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, Sender};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use serde_json::Value;
use thiserror::Error;
use tungstenite::{Message, WebSocket};

use super::msg::{
    self, Goal, MsgError, PoseMsgType, PoseSample, RosDistro, ServerMessage, parse_pose,
    parse_server_message,
};
use super::timing::{Backoff, Freshness, StaleMonitor};
use crate::stoppable::StoppableThread;

/// What the client does on a connection besides publishing its [`RosbridgeConfig::advertise`]
/// topics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ClientRole {
    /// A rover's bridge: subscribes to the pose topic (and watches it for staleness) and
    /// advertises the goal topic.
    #[default]
    Rover,
    /// Publishes only (`swarmrank run`/`launch --rosbridge`): no pose, no goal.
    Publisher,
}

/// Client settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RosbridgeConfig {
    /// `ws://host:port[/path]`; rosbridge listens on 9090 on every Leo Rover.
    pub url: String,
    #[serde(default)]
    pub role: ClientRole,
    pub pose_topic: String,
    pub pose_type: PoseMsgType,
    pub distro: RosDistro,
    /// Put the type in the subscribe request (otherwise rosbridge infers it, which fails if
    /// the topic does not exist yet).
    pub send_type: bool,
    pub goal_topic: String,
    /// Further topics to advertise on every connection, `(topic, type)`, for
    /// [`RosbridgeClient::publish`].
    pub advertise: Vec<(String, String)>,
    /// Minimum time between pose messages, ms (0 = every message).
    pub throttle_ms: u32,
    /// A pose older than this is stale.
    pub stale_after: Duration,
    pub backoff_initial: Duration,
    pub backoff_max: Duration,
    /// Socket read timeout: how often the thread looks at its command queue and the clock.
    pub poll_interval: Duration,
    pub connect_timeout: Duration,
    /// The instant `t_ms` counts from; `None`: when the client starts (see
    /// [`crate::serial::SerialConfig::epoch`]).
    #[serde(skip)]
    pub epoch: Option<Instant>,
}

impl RosbridgeConfig {
    pub fn new(
        url: impl Into<String>,
        pose_topic: impl Into<String>,
        pose_type: PoseMsgType,
    ) -> Self {
        RosbridgeConfig {
            url: url.into(),
            role: ClientRole::Rover,
            pose_topic: pose_topic.into(),
            pose_type,
            distro: RosDistro::Ros2,
            send_type: true,
            goal_topic: "/goal_pose".into(),
            advertise: Vec::new(),
            throttle_ms: 0,
            stale_after: Duration::from_secs(1),
            backoff_initial: Duration::from_millis(100),
            backoff_max: Duration::from_secs(5),
            poll_interval: Duration::from_millis(20),
            connect_timeout: Duration::from_secs(2),
            epoch: None,
        }
    }

    /// A publish-only client of `url` advertising `advertise` (`(topic, type)`).
    pub fn publisher(
        url: impl Into<String>,
        distro: RosDistro,
        advertise: Vec<(String, String)>,
    ) -> Self {
        let mut c = RosbridgeConfig::new(url, "", PoseMsgType::Odometry);
        c.role = ClientRole::Publisher;
        c.distro = distro;
        c.advertise = advertise;
        c
    }
}

/// Why the client could not start.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum RosbridgeError {
    #[error("bad rosbridge URL {url:?}: {why}")]
    BadUrl { url: String, why: &'static str },
    #[error("cannot start the rosbridge thread: {0}")]
    Thread(String),
}

/// Host, port and path of a `ws://` URL.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WsUrl {
    pub host: String,
    pub port: u16,
    pub path: String,
}

/// Parses `ws://host[:port][/path]` (port 80 by default; IPv6 hosts in brackets). `wss://` is
/// refused: this build carries no TLS, and rosbridge on a rover serves plain `ws`.
pub fn parse_ws_url(url: &str) -> Result<WsUrl, RosbridgeError> {
    let bad = |why| RosbridgeError::BadUrl {
        url: url.to_owned(),
        why,
    };
    if url.starts_with("wss://") {
        return Err(bad(
            "wss:// (TLS) is not supported; use ws:// (rosbridge's default)",
        ));
    }
    let rest = url
        .strip_prefix("ws://")
        .ok_or_else(|| bad("must start with ws://"))?;
    let (authority, path) = match rest.find('/') {
        Some(i) => (&rest[..i], &rest[i..]),
        None => (rest, "/"),
    };
    if authority.is_empty() {
        return Err(bad("no host"));
    }
    let (host, port) = if let Some(h) = authority.strip_prefix('[') {
        let end = h.find(']').ok_or_else(|| bad("unclosed [ in IPv6 host"))?;
        let port = &h[end + 1..];
        let port = match port.strip_prefix(':') {
            Some(p) => p.parse().map_err(|_| bad("port is not a number 0-65535"))?,
            None if port.is_empty() => 80,
            None => return Err(bad("junk after IPv6 host")),
        };
        (h[..end].to_owned(), port)
    } else {
        match authority.rsplit_once(':') {
            Some((h, p)) => (
                h.to_owned(),
                p.parse().map_err(|_| bad("port is not a number 0-65535"))?,
            ),
            None => (authority.to_owned(), 80),
        }
    };
    if host.is_empty() {
        return Err(bad("no host"));
    }
    Ok(WsUrl {
        host,
        port,
        path: path.to_owned(),
    })
}

/// A pose with the host time it arrived (ms since the client started).
#[derive(Debug, Clone, PartialEq)]
pub struct PoseUpdate {
    pub t_ms: u64,
    pub pose: PoseSample,
}

/// What the client reports.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientEvent {
    /// Connected (and subscribed). `attempt` counts connection attempts so far.
    Connected {
        attempt: u64,
    },
    /// The connection failed or dropped; the next attempt comes after `retry_in`.
    Disconnected {
        reason: String,
        retry_in: Duration,
    },
    Pose(PoseUpdate),
    /// No pose for longer than [`RosbridgeConfig::stale_after`].
    PoseStale {
        age_ms: u64,
    },
    PoseFresh,
    /// A rosbridge status message (also logged).
    Status {
        level: String,
        msg: String,
        id: Option<String>,
    },
    /// A message that could not be read (logged and skipped; the connection stays up).
    BadMessage(String),
}

enum Command {
    Goal(Goal),
    Publish { topic: String, msg: Value },
}

/// What became of [`RosbridgeClient::publish`] messages.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct PublishStats {
    pub sent: u64,
    /// Given while disconnected (or the send failed): not queued.
    pub dropped: u64,
}

#[derive(Debug, Default)]
struct PublishCounters {
    /// Handed to [`RosbridgeClient::publish`].
    given: AtomicU64,
    sent: AtomicU64,
    dropped: AtomicU64,
}

/// A running client.
pub struct RosbridgeClient {
    thread: StoppableThread<()>,
    commands: Sender<Command>,
    events: Receiver<ClientEvent>,
    started: Instant,
    published: Arc<PublishCounters>,
}

impl RosbridgeClient {
    /// Validates the URL and starts the client thread (which connects in the background).
    pub fn spawn(config: RosbridgeConfig) -> Result<RosbridgeClient, RosbridgeError> {
        let url = parse_ws_url(&config.url)?;
        let (ctx, crx) = mpsc::channel();
        let (etx, erx) = mpsc::channel();
        let stop = Arc::new(AtomicBool::new(false));
        let published = Arc::new(PublishCounters::default());
        let started = config.epoch.unwrap_or_else(Instant::now);
        let worker = Worker {
            backoff: Backoff::new(config.backoff_initial, config.backoff_max, 2.0),
            stale: StaleMonitor::new(
                config.stale_after.as_millis() as u64,
                started.elapsed().as_millis() as u64,
            ),
            config,
            url,
            commands: crx,
            events: etx,
            stop: stop.clone(),
            started,
            latest_goal: None,
            attempts: 0,
            published: published.clone(),
        };
        let thread = StoppableThread::spawn("rosbridge-client", stop, move || worker.run())
            .map_err(|e| RosbridgeError::Thread(e.to_string()))?;
        Ok(RosbridgeClient {
            thread,
            commands: ctx,
            events: erx,
            started,
            published,
        })
    }

    /// Milliseconds since start (the clock of [`PoseUpdate::t_ms`]).
    pub fn now_ms(&self) -> u64 {
        self.started.elapsed().as_millis() as u64
    }

    /// Publishes a navigation goal (now if connected, else on connection). The latest goal is
    /// re-sent after every reconnect.
    pub fn send_goal(&self, goal: Goal) {
        let _ = self.commands.send(Command::Goal(goal));
    }

    /// Publishes `msg` on `topic` (one of [`RosbridgeConfig::advertise`]) if connected; else
    /// the message is dropped and counted ([`RosbridgeClient::publish_stats`]).
    pub fn publish(&self, topic: &str, msg: Value) {
        let c = Command::Publish {
            topic: topic.to_owned(),
            msg,
        };
        self.published.given.fetch_add(1, Ordering::Relaxed);
        if self.commands.send(c).is_err() {
            self.published.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    pub fn publish_stats(&self) -> PublishStats {
        PublishStats {
            sent: self.published.sent.load(Ordering::Relaxed),
            dropped: self.published.dropped.load(Ordering::Relaxed),
        }
    }

    /// Waits until every message given to [`Self::publish`] so far was sent or dropped, at
    /// most `timeout`; whether they all were. (Stopping the client leaves queued messages
    /// unsent: flush first to have the last state go out.)
    pub fn flush(&self, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        loop {
            let p = &self.published;
            let done = p.sent.load(Ordering::Relaxed) + p.dropped.load(Ordering::Relaxed);
            if done >= p.given.load(Ordering::Relaxed) {
                return true;
            }
            if Instant::now() >= end {
                return false;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    pub fn events(&self) -> &Receiver<ClientEvent> {
        &self.events
    }

    pub fn recv_timeout(&self, timeout: Duration) -> Option<ClientEvent> {
        self.events.recv_timeout(timeout).ok()
    }

    pub fn stop(mut self) {
        self.thread.stop();
    }
}

struct Worker {
    config: RosbridgeConfig,
    url: WsUrl,
    commands: Receiver<Command>,
    events: Sender<ClientEvent>,
    stop: Arc<AtomicBool>,
    started: Instant,
    backoff: Backoff,
    stale: StaleMonitor,
    latest_goal: Option<Goal>,
    attempts: u64,
    published: Arc<PublishCounters>,
}

/// The advertise/publish id of an extra topic.
fn out_id(topic: &str) -> String {
    format!("swarmrank:out:{topic}")
}

const SUB_ID: &str = "swarmrank:pose";
const ADV_ID: &str = "swarmrank:goal";

fn is_timeout(e: &tungstenite::Error) -> bool {
    matches!(e, tungstenite::Error::Io(io) if matches!(io.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted))
}

impl Worker {
    fn now_ms(&self) -> u64 {
        self.started.elapsed().as_millis() as u64
    }

    fn emit(&self, e: ClientEvent) {
        let _ = self.events.send(e);
    }

    fn run(mut self) {
        while !self.stop.load(Ordering::Relaxed) {
            self.attempts += 1;
            let reason = match self.connect() {
                Ok(ws) => self.session(ws),
                Err(e) => e,
            };
            if self.stop.load(Ordering::Relaxed) {
                break;
            }
            let retry_in = self.backoff.next_delay();
            tracing::warn!(
                "rosbridge {}: {reason}; retrying in {retry_in:?}",
                self.config.url
            );
            self.emit(ClientEvent::Disconnected { reason, retry_in });
            self.wait(retry_in);
        }
    }

    /// Sleeps `d` in small steps, keeping the stale monitor and the goal queue current.
    fn wait(&mut self, d: Duration) {
        let end = Instant::now() + d;
        while !self.stop.load(Ordering::Relaxed) && Instant::now() < end {
            std::thread::sleep(self.config.poll_interval.min(Duration::from_millis(20)));
            self.drop_commands();
            self.check_stale();
        }
    }

    /// Drains the command queue: the texts to send, in order, each with whether it is an
    /// extra publish (counted in [`PublishStats`]) rather than a goal (whose latest is kept
    /// and re-sent on every connection).
    fn take_commands(&mut self) -> Vec<(String, bool)> {
        let mut texts = Vec::new();
        while let Ok(c) = self.commands.try_recv() {
            match c {
                Command::Goal(g) => {
                    texts.push((self.goal_text(&g), false));
                    self.latest_goal = Some(g);
                }
                Command::Publish { topic, msg } => {
                    texts.push((msg::publish(Some(&out_id(&topic)), &topic, msg), true));
                }
            }
        }
        texts
    }

    /// While disconnected: goals are remembered, other publishes dropped and counted.
    fn drop_commands(&mut self) {
        let dropped = self.take_commands().iter().filter(|(_, p)| *p).count();
        self.published
            .dropped
            .fetch_add(dropped as u64, Ordering::Relaxed);
    }

    fn check_stale(&mut self) {
        if self.config.role != ClientRole::Rover {
            return;
        }
        let now = self.now_ms();
        if let Some(Freshness::Stale { age_ms }) = self.stale.check(now) {
            tracing::warn!("pose on {} is stale ({age_ms} ms)", self.config.pose_topic);
            self.emit(ClientEvent::PoseStale { age_ms });
        }
    }

    fn connect(&mut self) -> Result<WebSocket<TcpStream>, String> {
        let addrs: Vec<_> = (self.url.host.as_str(), self.url.port)
            .to_socket_addrs()
            .map_err(|e| format!("cannot resolve {}: {e}", self.url.host))?
            .collect();
        let mut last = format!("{} resolved to no address", self.url.host);
        for addr in addrs {
            match TcpStream::connect_timeout(&addr, self.config.connect_timeout) {
                Ok(stream) => {
                    let _ = stream.set_nodelay(true);
                    stream
                        .set_read_timeout(Some(self.config.connect_timeout))
                        .map_err(|e| e.to_string())?;
                    stream
                        .set_write_timeout(Some(self.config.connect_timeout))
                        .map_err(|e| e.to_string())?;
                    let (ws, _) = tungstenite::client(self.config.url.as_str(), stream)
                        .map_err(|e| format!("WebSocket handshake failed: {e}"))?;
                    ws.get_ref()
                        .set_read_timeout(Some(self.config.poll_interval))
                        .map_err(|e| e.to_string())?;
                    return Ok(ws);
                }
                Err(e) => last = format!("cannot connect to {addr}: {e}"),
            }
        }
        Err(last)
    }

    fn send(ws: &mut WebSocket<TcpStream>, text: String) -> Result<(), String> {
        ws.send(Message::text(text))
            .map_err(|e| format!("send failed: {e}"))
    }

    fn goal_text(&self, g: &Goal) -> String {
        msg::publish(
            Some(ADV_ID),
            &self.config.goal_topic,
            msg::pose_stamped(g, None, self.config.distro),
        )
    }

    /// One connected session; returns why it ended.
    fn session(&mut self, mut ws: WebSocket<TcpStream>) -> String {
        let c = &self.config;
        let type_name = c.pose_type.type_name(c.distro);
        let mut setup = Vec::new();
        if c.role == ClientRole::Rover {
            setup.push(msg::advertise(
                ADV_ID,
                &c.goal_topic,
                &msg::pose_stamped_type(c.distro),
            ));
            setup.push(msg::subscribe(
                SUB_ID,
                &c.pose_topic,
                c.send_type.then_some(type_name.as_str()),
                c.throttle_ms,
            ));
        }
        for (topic, type_name) in &c.advertise {
            setup.push(msg::advertise(&out_id(topic), topic, type_name));
        }
        for t in setup {
            if let Err(e) = Self::send(&mut ws, t) {
                return e;
            }
        }
        // Publishes given before the topics were advertised go; the latest goal is re-sent.
        self.drop_commands();
        if let Some(g) = self.latest_goal.clone()
            && let Err(e) = Self::send(&mut ws, self.goal_text(&g))
        {
            return e;
        }
        tracing::info!(
            "rosbridge connected to {} (attempt {})",
            self.config.url,
            self.attempts
        );
        self.emit(ClientEvent::Connected {
            attempt: self.attempts,
        });
        let mut healthy = false;
        loop {
            if self.stop.load(Ordering::Relaxed) {
                let _ = ws.close(None);
                let _ = ws.flush();
                return "stopped".into();
            }
            for (text, counted) in self.take_commands() {
                let sent = Self::send(&mut ws, text);
                if counted {
                    let c = &self.published;
                    match sent {
                        Ok(()) => c.sent.fetch_add(1, Ordering::Relaxed),
                        Err(_) => c.dropped.fetch_add(1, Ordering::Relaxed),
                    };
                }
                if let Err(e) = sent {
                    return e;
                }
            }
            match ws.read() {
                Ok(Message::Text(t)) => {
                    if !healthy {
                        healthy = true;
                        self.backoff.reset();
                    }
                    self.on_text(t.as_str());
                }
                Ok(Message::Close(_)) => return "server closed the connection".into(),
                Ok(_) => {} // ping/pong/binary: tungstenite answers pings itself
                Err(e) if is_timeout(&e) => {
                    // flush a queued pong, if any
                    match ws.flush() {
                        Ok(()) => {}
                        Err(e) if is_timeout(&e) => {}
                        Err(e) => return format!("connection lost: {e}"),
                    }
                }
                Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => {
                    return "connection closed".into();
                }
                Err(e) => return format!("connection lost: {e}"),
            }
            self.check_stale();
        }
    }

    fn on_text(&mut self, text: &str) {
        match parse_server_message(text) {
            Ok(ServerMessage::Publish { topic, msg })
                if self.config.role == ClientRole::Rover && topic == self.config.pose_topic =>
            {
                match parse_pose(&msg) {
                    Ok(pose) => {
                        let t_ms = self.now_ms();
                        if let Some(Freshness::Fresh) = self.stale.on_pose(t_ms) {
                            self.emit(ClientEvent::PoseFresh);
                        }
                        self.emit(ClientEvent::Pose(PoseUpdate { t_ms, pose }));
                    }
                    Err(e) => self.bad(&e),
                }
            }
            Ok(ServerMessage::Publish { .. }) => {}
            Ok(ServerMessage::Status { level, msg, id }) => {
                match level.as_str() {
                    "error" => tracing::error!("rosbridge status: {msg} ({id:?})"),
                    "warning" => tracing::warn!("rosbridge status: {msg} ({id:?})"),
                    _ => tracing::info!("rosbridge status: {msg} ({id:?})"),
                }
                self.emit(ClientEvent::Status { level, msg, id });
            }
            Ok(ServerMessage::Other { op, .. }) => {
                tracing::debug!("rosbridge op {op:?} ignored");
            }
            Err(e) => self.bad(&e),
        }
    }

    fn bad(&self, e: &MsgError) {
        tracing::warn!("rosbridge message skipped: {e}");
        self.emit(ClientEvent::BadMessage(e.to_string()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn url_parsing() {
        assert_eq!(
            parse_ws_url("ws://127.0.0.1:9090").unwrap(),
            WsUrl {
                host: "127.0.0.1".into(),
                port: 9090,
                path: "/".into()
            }
        );
        assert_eq!(parse_ws_url("ws://leo/rb").unwrap().port, 80);
        assert_eq!(parse_ws_url("ws://[::1]:9090/").unwrap().host, "::1");
        assert!(
            parse_ws_url("wss://leo:9090")
                .unwrap_err()
                .to_string()
                .contains("TLS")
        );
        assert!(parse_ws_url("http://leo:9090").is_err());
        assert!(parse_ws_url("ws://leo:port").is_err());
        assert!(parse_ws_url("ws://:9090").is_err());
        assert!(parse_ws_url("ws://").is_err());
    }
}
