//! `run --foxglove` watched by the official npm Foxglove WebSocket client
//! (`@foxglove/ws-protocol`'s FoxgloveClient over `ws`, offering `foxglove.websocket.v1`, the
//! name the Foxglove app's clients offer; `foxglove_support/ws_client.js`), which subscribes
//! to every channel and decodes every message with protobufjs from the advertised schemas, as
//! the Foxglove app does. Checked against the run's own `--mcap` recording: the channels and
//! schemas advertised are the recording's, every message received is one of the recording's
//! byte for byte, and the decoded ranking and poses are the recording's last ones.
//!
//! The npm packages come from scripts/install-test-deps.sh (in `$SWARMRANK_TEST_DEPS/node`,
//! default `~/.cache/swarmrank/test-deps/node`); without them, or without `node`, the test
//! says it was skipped, except under CI, where it fails.

mod foxglove_support;
mod multiprocess_support;
mod test_deps;
mod view_support;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use base64::Engine;
use foxglove_support::{last_of, read_mcap};
use multiprocess_support::launcher;
use prost::Message;
use serde_json::Value;
use swarmrank_record::messages::{Ranking, RobotStates};
use test_deps::node_modules_or_skip;
use view_support::free_port;

const STEPS: u64 = 300;
const AGENTS: usize = 4;

/// A child process ended (by pid) and reaped when dropped.
struct Proc(Child);

impl Proc {
    /// Waits (at most two minutes) for the process to exit on its own.
    fn wait_exit(&mut self) -> bool {
        let end = Instant::now() + Duration::from_secs(120);
        while Instant::now() < end {
            if let Ok(Some(s)) = self.0.try_wait() {
                return s.success();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        false
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
        }
        let _ = self.0.wait();
    }
}

fn b64(v: &Value) -> Vec<u8> {
    base64::engine::general_purpose::STANDARD
        .decode(v.as_str().expect("a base64 string"))
        .expect("base64")
}

/// Topic → (message encoding, schema name, schema bytes), as advertised.
fn advertised(report: &Value) -> BTreeMap<String, (String, String, Vec<u8>)> {
    let text = |c: &Value, k: &str| c[k].as_str().unwrap_or_default().to_string();
    report["channels"]
        .as_array()
        .expect("channels")
        .iter()
        .map(|c| {
            // Protobuf schemas are binary, sent in base64; a JSON channel has none.
            let bytes = match text(c, "schemaEncoding").as_str() {
                "protobuf" => b64(&c["schema"]),
                _ => text(c, "schema").into_bytes(),
            };
            (
                text(c, "topic"),
                (text(c, "encoding"), text(c, "schemaName"), bytes),
            )
        })
        .collect()
}

/// The client's decoded last message of `topic`.
fn decoded<'a>(report: &'a Value, topic: &str) -> &'a Value {
    let v = &report["last"][topic]["value"];
    assert!(v.is_object(), "no decoded {topic}");
    v
}

fn numbers(v: &Value) -> Vec<f64> {
    let list = v.as_array().expect("a list");
    list.iter().map(|x| x.as_f64().expect("a number")).collect()
}

#[test]
fn the_npm_ws_protocol_client_is_served_the_recordings_channels_and_decodes_its_content() {
    let Some(node_modules) = node_modules_or_skip("foxglove_ws_protocol") else {
        return;
    };
    let dir = tempfile::tempdir().expect("temp dir");
    let (out, mcap, report) = (
        dir.path().join("run"),
        dir.path().join("run.mcap"),
        dir.path().join("report.json"),
    );
    let port = free_port();
    let url = format!("ws://127.0.0.1:{port}");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/foxglove_support/ws_client.js");
    let mut client = Proc(
        Command::new("node")
            .arg(script)
            .arg(&url)
            .arg(&report)
            .env("NODE_PATH", &node_modules)
            .spawn()
            .expect("starting node"),
    );
    let mut run = Proc(
        Command::new(launcher())
            .args(["run", "--no-picture", "--seed", "3", "--steps"])
            .arg(STEPS.to_string())
            .arg("--agents")
            .arg(AGENTS.to_string())
            .args(["--foxglove", "--foxglove-port", &port.to_string()])
            .args(["--view-speed", "150", "--view-hold", "1", "--mcap"])
            .arg(&mcap)
            .arg("--out")
            .arg(&out)
            .stdout(Stdio::null())
            .spawn()
            .expect("starting swarmrank run"),
    );
    assert!(run.wait_exit(), "swarmrank run --foxglove failed");
    assert!(client.wait_exit(), "the ws-protocol client failed");
    let report: Value =
        serde_json::from_slice(&std::fs::read(&report).expect("the client's report"))
            .expect("report JSON");
    assert_eq!(report["errors"], serde_json::json!([]), "client errors");
    assert_eq!(report["subprotocol"], "foxglove.websocket.v1");
    assert_eq!(report["serverInfo"]["name"], "swarmrank");

    let rec = read_mcap(&mcap);
    assert_eq!(advertised(&report), rec.channels, "advertised channels");

    // Every message is one of the recording's, byte for byte; it ends on the last state.
    let got: Vec<(String, u64, Vec<u8>)> = report["messages"]
        .as_array()
        .expect("messages")
        .iter()
        .map(|m| {
            let topic = m["topic"].as_str().expect("topic").to_string();
            let t = m["logTime"].as_str().expect("time").parse().expect("u64");
            (topic, t, b64(&m["data"]))
        })
        .collect();
    assert!(got.len() > STEPS as usize, "{} messages", got.len());
    for (topic, t, data) in &got {
        let same = rec.messages.get(&(topic.clone(), *t));
        assert!(
            same.is_some_and(|list| list.contains(data)),
            "{topic} at {t}: a message the recording does not hold"
        );
    }
    assert_eq!(last_of(&got), rec.last, "the client ends on the last state");

    // What protobufjs decoded is what the recording holds.
    let rankings: Vec<&String> = rec
        .last
        .keys()
        .filter(|t| t.starts_with("/ranking/"))
        .collect();
    assert!(!rankings.is_empty(), "{:?}", rec.last.keys());
    for topic in rankings {
        let want = Ranking::decode(rec.last[topic].1.as_slice()).expect("ranking");
        let v = decoded(&report, topic);
        assert_eq!(v["step"], want.step.to_string(), "{topic}");
        assert_eq!(v["estimator"], want.estimator.as_str(), "{topic}");
        let nodes: Vec<u32> = numbers(&v["nodes"]).iter().map(|&n| n as u32).collect();
        assert!(!nodes.is_empty(), "{topic}: {v}");
        assert_eq!(nodes, want.nodes, "{topic}");
    }
    let states = RobotStates::decode(rec.last["/robots/state"].1.as_slice()).expect("states");
    assert_eq!(states.robot.len(), AGENTS);
    let v = decoded(&report, "/robots/state");
    assert_eq!(numbers(&v["x_m"]), states.x_m);
    assert_eq!(numbers(&v["y_m"]), states.y_m);
    for ((k, x), y) in states.robot.iter().zip(&states.x_m).zip(&states.y_m) {
        let p = &decoded(&report, &format!("/robot/{k}/pose"))["pose"]["position"];
        assert_eq!(
            (p["x"].as_f64(), p["y"].as_f64()),
            (Some(*x), Some(*y)),
            "robot {k}"
        );
    }
}
