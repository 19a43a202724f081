//! Helpers of the bridge tests on one emulated rover (`bridge_run.rs`): the binaries, the
//! trial folder's rows, the recording check, process cleanup and the emulated rover itself.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, Instant};

use serialport::SerialPort;
use swarmrank_agent::map::embedded;
use swarmrank_hardware::emulation::{
    FakeXbee, FakeXbeeConfig, MockRosbridge, MockRosbridgeConfig, SharedPosition, pty_pair,
};
use swarmrank_hardware::rosbridge::PoseMsgType;
use swarmrank_protocol::transport::supervise::{process_running as alive, remove_shm_files};

#[path = "../../../tests/tests/test_deps/mod.rs"]
mod test_deps;

pub fn bridge_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_swarmrank-bridge"))
}

pub fn agent_bin() -> PathBuf {
    let p = bridge_bin().parent().unwrap().join("swarmrank-agent");
    assert!(
        p.is_file(),
        "{} missing: cargo build --release -p swarmrank-protocol --bins",
        p.display()
    );
    p
}

pub fn signal(pid: u32, sig: i32) {
    swarmrank_protocol::transport::supervise::signal(pid, sig);
}

/// Complete lines of the rover's `measurements.csv`.
pub fn measurements(trials: &Path) -> usize {
    let mut n = 0;
    for e in std::fs::read_dir(trials).into_iter().flatten().flatten() {
        if let Ok(t) = std::fs::read_to_string(e.path().join("measurements.csv")) {
            n += t.matches('\n').count().saturating_sub(1);
        }
    }
    n
}

/// `(node, value)` of every row of the one trial folder's `measurements.csv`, in order.
pub fn measurement_rows(trial: &Path) -> Vec<(u32, f64)> {
    let text = std::fs::read_to_string(trial.join("measurements.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (node, value) = (col("node"), col("value"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[node].parse().unwrap(), f[value].parse().unwrap())
        })
        .collect()
}

/// The recording of the trial (issue 13): one `/visits` message per measurement row with the
/// same node and value, in dBm, the pose, the estimates; its report is the summary the bridge
/// printed (but for the message count, which only the printed line has).
pub fn check_recording(trials: &Path, node_count: usize, summary: &serde_json::Value) {
    let dirs: Vec<PathBuf> = std::fs::read_dir(trials)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(dirs.len(), 1, "{dirs:?}");
    let path = dirs[0].join("recording.mcap");
    assert!(!dirs[0].join("recording.mcap.partial").exists());
    let rec = swarmrank_record::read_recording(&path).unwrap();
    assert_eq!(rec.scene.nodes.len(), node_count);
    assert_eq!(rec.scene.unit, swarmrank_record::ValueUnit::Dbm);
    let mut report = summary.clone();
    let messages = report["recording"]
        .as_object_mut()
        .unwrap()
        .remove("messages");
    assert!(messages.and_then(|m| m.as_u64()).is_some_and(|m| m > 0));
    assert_eq!(rec.report.as_ref(), Some(&report));
    let rows = measurement_rows(&dirs[0]);
    assert!(!rows.is_empty());
    assert_eq!(
        rec.counts.get("/visits").copied().unwrap_or(0),
        rows.len() as u64
    );
    let visits: Vec<(u32, f64)> = rec
        .frames
        .iter()
        .flat_map(|f| f.visits.iter().map(|v| (v.node, v.value)))
        .collect();
    assert_eq!(visits, rows);
    assert!(
        rec.frames
            .iter()
            .any(|f| f.robots.iter().any(|r| r.robot == 0))
    );
    let estimates: Vec<_> = rec.frames.iter().flat_map(|f| &f.estimates).collect();
    assert!(!estimates.is_empty());
    for e in estimates {
        assert_eq!(e.collective.mean.len(), node_count, "{}", e.estimator);
        assert_eq!(e.robots.len(), 1);
    }
    check_raw_readings(&dirs[0], &rec);
}

/// Every raw reading of `rssi.csv` is in the recording (`/rssi`), in order, with its dBm, at
/// its own time on the wall clock: the trial's start (`trial.toml`) plus its `t_s`, so the
/// recording lines up with anything else recorded on the rover's wall clock.
fn check_raw_readings(trial: &Path, rec: &swarmrank_record::Recording) {
    use swarmrank_hardware::trial::TrialReader;
    let t = TrialReader::new().load_any(trial).unwrap();
    let base = rec.scene.time_base;
    assert_eq!(base.origin, swarmrank_record::TimeOrigin::WallClock);
    assert_eq!(base.start_unix_ns / 1_000_000, t.meta.start_unix_ms);
    assert!(!t.rssi.is_empty());
    assert_eq!(rec.counts.get("/rssi").copied(), Some(t.rssi.len() as u64));
    let readings: Vec<_> = rec.frames.iter().flat_map(|f| &f.readings).collect();
    let recorded: Vec<(u64, f64)> = readings.iter().map(|r| (r.at_step, r.dbm)).collect();
    let rows: Vec<(u64, f64)> = t
        .rssi
        .iter()
        .map(|r| ((r.t_s * 1000.0).round() as u64, r.rssi_dbm))
        .collect();
    assert_eq!(recorded, rows);
    // Each at or before its frame; the rover had a pose by the time it dwelled at a node.
    for f in &rec.frames {
        assert!(
            f.readings
                .iter()
                .all(|r| r.at_step <= f.step && r.robot == 0)
        );
    }
    assert!(readings.iter().any(|r| r.node.is_some() && r.x.is_some()));
    check_with_official_reader(&trial.join("recording.mcap"), rec, &rows);
}

/// The recording as PyPI's `mcap` reads it (tests/tests/mcap_support/metadata.py): its
/// metadata says wall clock from the scene's start, the scene is at that start and the raw
/// readings (`rows`: ms since the start, dBm) at their own times.
fn check_with_official_reader(mcap: &Path, rec: &swarmrank_record::Recording, rows: &[(u64, f64)]) {
    let Some(py) = test_deps::python_or_skip("bridge_run (the official MCAP reader)") else {
        return;
    };
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/tests/mcap_support/metadata.py");
    let out = std::process::Command::new(py)
        .arg(script)
        .arg(mcap)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let read: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let m = &read["records"][0]["metadata"];
    let start = rec.scene.time_base.start_unix_ns;
    assert_eq!(m["time_origin"], "wall-clock", "{m}");
    assert_eq!(m["start_unix_ns"], start.to_string(), "{m}");
    assert_eq!(m["unit.value"], "dBm", "{m}");
    let topic = |t: &str| &read["topics"][t];
    assert_eq!(topic("/swarmrank/scene")["first_log_time"], start);
    let rssi = topic("/rssi");
    assert_eq!(rssi["schema"], "rssireading.RssiReading");
    assert_eq!(rssi["count"], rows.len() as u64);
    let ms = 1_000_000;
    assert_eq!(rssi["first_log_time"], start + rows[0].0 * ms);
    assert_eq!(rssi["last_log_time"], start + rows[rows.len() - 1].0 * ms);
}

/// Kills and reaps on drop.
pub struct Procs {
    pub bridge: Option<Child>,
    pub agents: Vec<u32>,
    pub prefix: String,
}

/// `swarmrank-bridge run --config cfg` in `dir`, its summary on a piped stdout: the
/// processes to clean up, and the bridge's pid.
pub fn spawn_bridge(dir: &Path, cfg: &Path, prefix: &str) -> (Procs, u32) {
    let child = std::process::Command::new(bridge_bin())
        .args(["run", "--config"])
        .arg(cfg)
        .current_dir(dir)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let pid = child.id();
    let procs = Procs {
        bridge: Some(child),
        agents: Vec::new(),
        prefix: prefix.to_string(),
    };
    (procs, pid)
}

impl Drop for Procs {
    fn drop(&mut self) {
        if let Some(b) = &mut self.bridge {
            let _ = b.kill();
            let _ = b.wait();
        }
        for &a in &self.agents {
            if alive(a) {
                signal(a, 9);
            }
        }
        remove_shm_files(&self.prefix);
    }
}

pub fn wait_until(limit: Duration, mut f: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + limit;
    while Instant::now() < deadline {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    false
}

/// One emulated rover for the bridge: a mock rosbridge driving to node 3 of `lobby`, a fake
/// XBee on a pty reading an RSSI field there, and the bridge's TOML. `ros_out` is a whole
/// section (or empty); `agent_extra` and `trial_extra` are lines added to those sections.
pub struct Rover {
    pub root: tempfile::TempDir,
    pub trials: PathBuf,
    pub cfg: PathBuf,
    pub prefix: String,
    pub graph: swarmrank_agent::map::PatrolGraph,
    pub mock: MockRosbridge,
    pub fake: FakeXbee,
    /// The bridge's end of the pty, kept open for the test's length.
    pub slave: serialport::TTYPort,
}

pub fn emulated_rover(tag: &str, ros_out: &str, agent_extra: &str, trial_extra: &str) -> Rover {
    let agent = agent_bin();
    let graph = embedded::load("lobby").unwrap().graph;
    let root = tempfile::tempdir().unwrap();
    let trials = root.path().join("trials");
    let name = format!("{tag}{}", std::process::id());
    // The per-rover prefix the bridge derives (swarm.prefix empty).
    let prefix = format!("sr_{name}_r0_");
    remove_shm_files(&prefix);
    let position = SharedPosition::default();
    let mock = MockRosbridge::start_with_position(
        MockRosbridgeConfig {
            pose_type: PoseMsgType::Odometry,
            speed_mps: 2.0,
            start: (graph.node(3).x, graph.node(3).y + 0.5),
            ..MockRosbridgeConfig::default()
        },
        position.clone(),
    )
    .unwrap();
    let (master, slave) = pty_pair().unwrap();
    let port = slave.name().unwrap();
    let fake = FakeXbee::spawn(
        Box::new(master),
        FakeXbeeConfig::default(),
        |x: f64, y: f64| Some(-40.0 - 2.0 * (x - 10.0).hypot(y - 7.0)),
        move || position.get(),
    )
    .unwrap();
    let cfg = root.path().join("bridge.toml");
    std::fs::write(
        &cfg,
        format!(
            "[serial]\nport = \"{port}\"\n\n[rosbridge]\nurl = \"{url}\"\npose_topic = \
             \"/merged_odom\"\npose_type = \"odometry\"\n\n{ros_out}[arrival]\nradius_m = 0.3\n\
             dwell_s = 0.5\n\n[patrol]\nspeed_mps = 2.0\n\n[swarm]\nname = \"{name}\"\n\n[agent]\n\
             binary = \"{agent}\"\n{agent_extra}\n[trial]\ndir = \"{trials}\"\n{trial_extra}",
            url = mock.url(),
            agent = agent.display(),
            trials = trials.display()
        ),
    )
    .unwrap();
    Rover {
        root,
        trials,
        cfg,
        prefix,
        graph,
        mock,
        fake,
        slave,
    }
}
