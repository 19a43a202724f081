//! The live Foxglove server, watched by a client speaking Foxglove's WebSocket protocol
//! (`foxglove.sdk.v1`) as the Foxglove app does:
//! * a client connected during a paced run is advertised exactly the recording's channels
//!   and schemas, and every message it receives is, byte for byte, a message of the
//!   recording at the same topic and log time; it gets each channel's last message;
//! * a client that connects after the run gets every channel's last message (the latch);
//! * serving changes no result.

mod foxglove_support;

use std::collections::BTreeMap;
use std::net::TcpStream;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use base64::Engine;
use foxglove_support::{last_of, read_mcap};
use swarmrank_coordinator::commands::run::run_watched;
use swarmrank_coordinator::config::RunConfig;
use swarmrank_coordinator::observe::WatchOptions;
use swarmrank_coordinator::view::ViewHub;
use swarmrank_record::LiveServer;
use swarmrank_sim_world::faults::parse_fault_flag;
use tungstenite::{Message, WebSocket};

const STEPS: u64 = 200;

fn config() -> RunConfig {
    let mut c = RunConfig {
        seed: 6,
        steps: STEPS,
        ..RunConfig::default()
    };
    c.consensus.stop_at_consensus = false;
    for f in ["kill:3@40", "restart:3@90", "loss:0.3@10"] {
        c.faults.push(parse_fault_flag(f).expect("fault flag"));
    }
    c
}

/// A channel as advertised: topic, message encoding, schema name, schema bytes.
type Advert = (String, String, String, Vec<u8>);

/// A Foxglove WebSocket client that subscribes to every channel it is advertised.
struct Client {
    ws: WebSocket<TcpStream>,
    /// Channel id → advert.
    channels: BTreeMap<u64, Advert>,
    /// (topic, log time, payload) in arrival order.
    got: Vec<(String, u64, Vec<u8>)>,
}

impl Client {
    fn connect(port: u16) -> Client {
        let stream = TcpStream::connect(("127.0.0.1", port)).expect("connect");
        stream
            .set_read_timeout(Some(Duration::from_millis(100)))
            .expect("timeout");
        let mut req = tungstenite::client::IntoClientRequest::into_client_request(format!(
            "ws://127.0.0.1:{port}"
        ))
        .expect("request");
        let proto = "foxglove.sdk.v1".parse().expect("header");
        req.headers_mut().insert("Sec-WebSocket-Protocol", proto);
        let (ws, _) = tungstenite::client(req, stream).expect("handshake");
        Client {
            ws,
            channels: BTreeMap::new(),
            got: Vec::new(),
        }
    }

    /// Handles what arrives until `quiet` passes with nothing.
    fn drain(&mut self, quiet: Duration) {
        let mut last = Instant::now();
        while last.elapsed() < quiet {
            if self.pump() {
                last = Instant::now();
            }
        }
    }

    /// Handles one message; false on a read timeout.
    fn pump(&mut self) -> bool {
        match self.ws.read() {
            Ok(Message::Text(t)) => {
                let v: serde_json::Value = serde_json::from_str(&t).expect("json");
                if v["op"] == "advertise" {
                    self.advertised(&v["channels"]);
                }
                true
            }
            Ok(Message::Binary(b)) => {
                assert_eq!(b[0], 1, "a message-data frame");
                let sub = u64::from(u32::from_le_bytes(b[1..5].try_into().expect("id")));
                let time = u64::from_le_bytes(b[5..13].try_into().expect("time"));
                let topic = self.channels[&sub].0.clone();
                self.got.push((topic, time, b[13..].to_vec()));
                true
            }
            Ok(_) => true,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                false
            }
            Err(e) => panic!("reading from the server: {e}"),
        }
    }

    /// Records the adverts and subscribes to each new channel (subscription id = channel id).
    fn advertised(&mut self, channels: &serde_json::Value) {
        let mut subs = Vec::new();
        for c in channels.as_array().expect("channels") {
            let id = c["id"].as_u64().expect("id");
            let text = |k: &str| c[k].as_str().unwrap_or_default().to_string();
            let schema = if text("schemaEncoding") == "protobuf" {
                base64::engine::general_purpose::STANDARD
                    .decode(text("schema"))
                    .expect("base64 schema")
            } else {
                text("schema").into_bytes()
            };
            let advert = (text("topic"), text("encoding"), text("schemaName"), schema);
            if self.channels.insert(id, advert).is_none() {
                subs.push(serde_json::json!({"id": id, "channelId": id}));
            }
        }
        let msg = serde_json::json!({"op": "subscribe", "subscriptions": subs});
        self.ws
            .send(Message::Text(msg.to_string().into()))
            .expect("subscribe");
    }

    /// Topic → the last message received on it.
    fn last(&self) -> BTreeMap<String, (u64, Vec<u8>)> {
        last_of(&self.got)
    }
}

fn runs_csv(out: &Path) -> String {
    std::fs::read_to_string(out.join("runs.csv")).expect("runs.csv")
}

#[test]
fn a_foxglove_client_sees_the_recordings_channels_and_bytes_live_and_the_latest_state_late() {
    let dir = tempfile::tempdir().expect("tmp");
    let (out, mcap) = (dir.path().join("run"), dir.path().join("run.mcap"));
    let server = Arc::new(LiveServer::start(0, "swarmrank test").expect("server"));
    let watch = WatchOptions {
        mcap: Some(mcap.clone()),
        foxglove: Some(Arc::clone(&server)),
        // The playback gate paces the run so the client watches it happen.
        view: Some(ViewHub::new(Some(100.0))),
        ..WatchOptions::default()
    };
    let mut early = Client::connect(server.port());
    let run = {
        let out = out.clone();
        std::thread::spawn(move || run_watched(&config(), &out, false, &watch).map(|_| ()))
    };
    while !run.is_finished() {
        early.pump();
    }
    run.join().expect("run thread").expect("run");
    early.drain(Duration::from_secs(2));
    let rec = read_mcap(&mcap);

    // The recording's channels, no more, no fewer, with the same schemas.
    let adverts: BTreeMap<String, (String, String, Vec<u8>)> = early
        .channels
        .values()
        .map(|(t, e, n, s)| (t.clone(), (e.clone(), n.clone(), s.clone())))
        .collect();
    assert_eq!(adverts, rec.channels, "advertised channels and schemas");

    // Every live message is one of the recording's, byte for byte.
    assert!(
        early.got.len() > STEPS as usize,
        "{} messages",
        early.got.len()
    );
    for (topic, t, data) in &early.got {
        let same = rec.messages.get(&(topic.clone(), *t));
        assert!(
            same.is_some_and(|list| list.contains(data)),
            "{topic} at {t}: a message the recording does not hold"
        );
    }
    assert_eq!(
        early.last(),
        rec.last,
        "the early client ends on the last state"
    );

    // A client after the run: each channel's last message, and only that.
    let mut late = Client::connect(server.port());
    late.drain(Duration::from_secs(2));
    assert_eq!(
        late.got.len(),
        rec.channels.len(),
        "one message per channel"
    );
    assert_eq!(
        late.last(),
        rec.last,
        "the late client gets the latest state"
    );

    // Serving changed no result.
    let plain = dir.path().join("plain");
    run_watched(&config(), &plain, false, &WatchOptions::default()).expect("plain run");
    assert_eq!(
        runs_csv(&out),
        runs_csv(&plain),
        "runs.csv with and without serving"
    );
}
