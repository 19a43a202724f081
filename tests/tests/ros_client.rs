//! `run` and `launch --rosbridge` watched by a real ROS client: a rosbridge v2 relay
//! (`ros_support/relay.py`) between the run and PyPI's roslibpy (`ros_support/checker.py`),
//! which checks every message received against ROS 2's own message definitions (rosbags'
//! type store: every field present, none extra, each of its type). The run's own account
//! (run.json's `rosbridge` section) must match what the client received, message for message.
//!
//! The Python packages come from scripts/install-test-deps.sh (a venv in
//! `$SWARMRANK_TEST_DEPS`, default `~/.cache/swarmrank/test-deps`); without them the tests say
//! they were skipped, except under CI, where they fail.

mod multiprocess_support;
mod test_deps;
mod view_support;

use std::collections::BTreeSet;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{self, Receiver};
use std::time::{Duration, Instant};

use multiprocess_support::{Swarm, launcher, prefix};
use serde_json::Value;
use test_deps::python_or_skip;
use view_support::free_port;

const AGENTS: u32 = 4;

fn support(file: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/ros_support")
        .join(file)
}

/// A child process ended (by pid) and reaped when dropped, with its stdout as lines.
struct Proc {
    child: Child,
    lines: Receiver<String>,
    stdin: Option<ChildStdin>,
}

impl Proc {
    fn spawn(mut cmd: Command) -> Proc {
        let mut child = cmd
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("starting a Python helper");
        let out = child.stdout.take().expect("piped stdout");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for l in BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(l).is_err() {
                    break;
                }
            }
        });
        let stdin = child.stdin.take();
        Proc {
            child,
            lines,
            stdin,
        }
    }

    /// Lines until one equals `want` (panics after a minute); the lines before it.
    fn wait_for(&self, want: &str) -> Vec<String> {
        let end = Instant::now() + Duration::from_secs(60);
        let mut seen = Vec::new();
        loop {
            let left = end.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(l) if l == want => return seen,
                Ok(l) => seen.push(l),
                Err(_) => panic!("no {want:?} from the helper; it said {seen:?}"),
            }
        }
    }

    /// Waits (at most a minute) for the process to exit on its own.
    fn wait_exit(&mut self) -> bool {
        let end = Instant::now() + Duration::from_secs(60);
        while Instant::now() < end {
            if let Ok(Some(s)) = self.child.try_wait() {
                return s.success();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        false
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

/// Every topic a run of [`AGENTS`] robots publishes, with its ROS 2 type.
fn topics() -> Vec<(String, String)> {
    let mut t: Vec<(String, String)> = [
        ("/swarmrank/ranking", "std_msgs/msg/String"),
        (
            "/swarmrank/estimates_markers",
            "visualization_msgs/msg/MarkerArray",
        ),
        ("/swarmrank/robots", "geometry_msgs/msg/PoseArray"),
        ("/tf", "tf2_msgs/msg/TFMessage"),
    ]
    .iter()
    .map(|(a, b)| (a.to_string(), b.to_string()))
    .collect();
    for k in 0..AGENTS {
        t.push((
            format!("/swarmrank/robot_{k}/path"),
            "nav_msgs/msg/Path".into(),
        ));
    }
    t
}

/// The relay and the checker, subscribed to every topic (the relay saw each subscription).
struct RosWatch {
    url: String,
    relay: Proc,
    checker: Proc,
    report: tempfile::TempDir,
}

impl RosWatch {
    fn start(py: &Path, store: &str) -> RosWatch {
        let port = free_port();
        let url = format!("ws://127.0.0.1:{port}");
        let mut relay = Command::new(py);
        relay.arg(support("relay.py")).arg(port.to_string());
        let relay = Proc::spawn(relay);
        relay.wait_for("READY");
        let report = tempfile::tempdir().expect("temp dir");
        let mut checker = Command::new(py);
        checker
            .arg(support("checker.py"))
            .arg(&url)
            .arg(store)
            .arg(report.path().join("report.json"))
            .args(topics().iter().map(|(t, ty)| format!("{t}={ty}")));
        let checker = Proc::spawn(checker);
        checker.wait_for("SUBSCRIBED");
        let mut subscribed = BTreeSet::new();
        let end = Instant::now() + Duration::from_secs(60);
        while subscribed.len() < topics().len() {
            let left = end.saturating_duration_since(Instant::now());
            let l = relay
                .lines
                .recv_timeout(left)
                .expect("the relay saw every subscription");
            let v: Value = serde_json::from_str(&l).expect("relay JSON line");
            if v["op"] == "subscribe" {
                subscribed.insert(v["topic"].as_str().unwrap_or_default().to_owned());
            }
        }
        RosWatch {
            url,
            relay,
            checker,
            report,
        }
    }

    /// Tells the checker how many messages to expect and reads its report; also the
    /// `(topic, type)` pairs the relay saw advertised.
    fn finish(mut self, expect: u64) -> (Value, BTreeSet<(String, String)>) {
        let mut stdin = self.checker.stdin.take().expect("checker stdin");
        writeln!(stdin, "EXPECT {expect}").expect("writing to the checker");
        drop(stdin);
        assert!(self.checker.wait_exit(), "the checker failed");
        let text = std::fs::read(self.report.path().join("report.json")).expect("the report");
        let report = serde_json::from_slice(&text).expect("report JSON");
        let advertised = self
            .relay
            .lines
            .try_iter()
            .filter_map(|l| serde_json::from_str::<Value>(&l).ok())
            .filter(|v| v["op"] == "advertise")
            .map(|v| {
                (
                    v["topic"].as_str().unwrap_or_default().to_owned(),
                    v["type"].as_str().unwrap_or_default().to_owned(),
                )
            })
            .collect();
        (report, advertised)
    }
}

/// What a run's rosbridge section and the checker's report must agree on: every message
/// sent was received, every topic got the same number of rounds, and none broke its
/// definition.
fn assert_checked(run_json: &Value, watch: RosWatch, url: &str) {
    let ros = &run_json["rosbridge"];
    assert_eq!(ros["url"], url, "{ros}");
    assert_eq!(ros["ros_types"], "ros2");
    assert_eq!(ros["connections"], 1, "{ros}");
    assert_eq!(ros["dropped"], 0, "{ros}");
    let published = ros["published"].as_u64().expect("published");
    let n = topics().len() as u64;
    assert!(published >= n && published.is_multiple_of(n), "{ros}");
    let (report, advertised) = watch.finish(published);
    assert_eq!(report["total"], published, "{report}");
    for (topic, ty) in topics() {
        let t = &report["topics"][&topic];
        assert_eq!(t["count"].as_u64(), Some(published / n), "{topic}: {t}");
        assert_eq!(t["errors"], serde_json::json!([]), "{topic} ({ty}): {t}");
    }
    let want: BTreeSet<(String, String)> = topics().into_iter().collect();
    assert_eq!(advertised, want);
}

#[test]
fn run_publishes_to_a_ros_client_messages_of_ros2_jazzy_definitions() {
    let Some(py) = python_or_skip("ros_client run") else {
        return;
    };
    let watch = RosWatch::start(&py, "ros2_jazzy");
    let url = watch.url.clone();
    let out = tempfile::tempdir().expect("temp dir");
    let status = Command::new(launcher())
        .args(["run", "--no-picture", "--steps", "300", "--agents"])
        .arg(AGENTS.to_string())
        .arg("--out")
        .arg(out.path())
        .args(["--rosbridge", &url])
        .stdout(Stdio::null())
        .status()
        .expect("running swarmrank run");
    assert!(status.success());
    let text = std::fs::read(out.path().join("run.json")).expect("run.json");
    let run_json: Value = serde_json::from_slice(&text).expect("run.json parses");
    assert_checked(&run_json, watch, &url);
}

#[test]
fn launch_publishes_to_a_ros_client_messages_of_ros2_humble_definitions() {
    let Some(py) = python_or_skip("ros_client launch") else {
        return;
    };
    let watch = RosWatch::start(&py, "ros2_humble");
    let url = watch.url.clone();
    let agents = AGENTS.to_string();
    let mut swarm = Swarm::launch(
        &prefix(),
        &["--steps", "200", "--agents", &agents, "--rosbridge", &url],
    );
    assert!(swarm.wait(Duration::from_secs(120)).success());
    assert_checked(&swarm.run_json(), watch, &url);
}

/// An unreachable server neither fails nor holds up the run: every message is dropped and
/// counted, and the result files are those of a run without `--rosbridge`.
#[test]
fn an_unreachable_server_drops_and_counts_and_changes_no_result() {
    let port = free_port(); // nothing listens there
    let url = format!("ws://127.0.0.1:{port}");
    let args = ["--steps", "150", "--agents", "3"];
    let reference = multiprocess_support::reference(&args);
    let out = tempfile::tempdir().expect("temp dir");
    let status = Command::new(launcher())
        .args(["run", "--no-picture", "--out"])
        .arg(out.path())
        .args(args)
        .args(["--rosbridge", &url])
        .stdout(Stdio::null())
        .status()
        .expect("running swarmrank run");
    assert!(status.success());
    let text = std::fs::read(out.path().join("run.json")).expect("run.json");
    let mut run_json: Value = serde_json::from_slice(&text).expect("run.json");
    let ros = run_json
        .as_object_mut()
        .and_then(|o| o.remove("rosbridge"))
        .expect("a rosbridge section");
    assert_eq!(ros["connections"], 0, "{ros}");
    assert_eq!(ros["published"], 0, "{ros}");
    assert!(ros["dropped"].as_u64().unwrap_or(0) > 0, "{ros}");
    let text = std::fs::read(reference.path().join("run.json")).expect("reference run.json");
    let want: Value = serde_json::from_slice(&text).expect("reference run.json");
    assert_eq!(run_json, want, "run.json beside its rosbridge section");
    let mut names: Vec<_> = std::fs::read_dir(reference.path())
        .expect("reference folder")
        .map(|e| e.expect("entry").file_name())
        .collect();
    names.sort();
    assert!(names.len() > 3, "{names:?}");
    for f in names.iter().filter(|f| *f != "run.json") {
        let a = std::fs::read(out.path().join(f)).ok();
        let b = std::fs::read(reference.path().join(f)).ok();
        assert_eq!(a, b, "{f:?} differs");
    }
}
