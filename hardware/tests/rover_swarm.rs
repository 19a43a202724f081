//! Four emulated Leo Rovers patrolling the embedded `lobby` map end to end, as on the real
//! swarm: per rover a mock rosbridge (moving the rover towards its goals), a fake XBee on a
//! pty sensing sim-world's RSSI field at the rover's position, a `swarmrank-bridge run`
//! process and its `swarmrank-agent` child. The agents talk to each other either on a shared
//! iceoryx2 prefix (one host), or — as rovers on separate computers do — each rover on its
//! own iceoryx2 prefix with the agents' `gbp` link over zenoh on loopback (explicit TLS
//! endpoints with a certificate per rover from a swarm CA made at run time, zenoh's access
//! control, and the swarm-key HMAC on top). The test lets them patrol until every node has been measured
//! a few times, stops the bridges with SIGTERM (each stops its agent), and then checks from
//! the four trial folders alone that
//!
//! * every node was visited and measured;
//! * the ranking computed from the recorded measurements (visit-weighted means and the exact
//!   GBP posterior) correlates with the field's ground truth far better than a shuffled one;
//! * every agent ended with the same statistics table, equal to all recorded measurements
//!   (they exchanged their data);
//! * no process and no shared-memory file is left.
//!
//! The zenoh variant needs an agent built with the `zenoh` feature: the workspace test build
//! (`cargo test --workspace`) has it through a dev-dependency of `tests/`; alone, `cargo
//! build --release -p swarmrank-agent --features zenoh --bins` first.
//!
//! Needs `swarmrank-agent` next to `swarmrank-bridge` (`cargo build --release -p
//! swarmrank-agent --bins`, or the debug equivalent for a debug test run).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serialport::SerialPort;
use swarmrank_agent::estimate::{
    Estimate, GbpParams, StatsTable, exact_solve, visit_weighted_means,
};
use swarmrank_agent::map::embedded;
use swarmrank_agent::metrics::ranking::spearman;
use swarmrank_agent::transport::supervise::{remove_shm_files, shm_files};
use swarmrank_agent::transport::zenoh::ZenohTls;
use swarmrank_agent::transport::zenoh::certs::{SwarmCa, Validity, tls_pair};
use swarmrank_hardware::emulation::{
    FakeXbee, FakeXbeeConfig, MockRosbridge, MockRosbridgeConfig, SharedPosition, pty_pair,
};
use swarmrank_hardware::rosbridge::PoseMsgType;
use swarmrank_hardware::trial::{TrialReader, read_agent_estimates};
use swarmrank_sim_world::field::{RssiField, RssiFieldParams};

const ROVERS: usize = 4;
const SIGMA_DB: f64 = 2.0;
const KAPPA: f64 = 0.001;
/// Every node measured at least this often before the swarm is stopped.
const VISITS_PER_NODE: usize = 3;
/// Guard against a hang only; the assertions are on what was recorded.
const PATROL_LIMIT: Duration = Duration::from_secs(120);

static PTY: Mutex<()> = Mutex::new(());

fn bridge_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_swarmrank-bridge"))
}

fn agent_bin() -> PathBuf {
    let p = bridge_bin()
        .parent()
        .expect("bridge has a directory")
        .join("swarmrank-agent");
    assert!(
        p.is_file(),
        "{} missing: build it with `cargo build --release -p swarmrank-agent --bins` (the \
         same profile as this test)",
        p.display()
    );
    p
}

/// A process that exists and is not a zombie.
fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
        stat.rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|s| s != "Z" && s != "X")
    })
}

/// Live children of `parent`.
fn children_of(parent: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        let ppid = stat
            .rsplit_once(')')
            .and_then(|(_, r)| r.split_whitespace().nth(1))
            .and_then(|p| p.parse::<u32>().ok());
        if ppid == Some(parent) && alive(pid) {
            out.push(pid);
        }
    }
    out
}

fn signal(pid: u32, sig: i32) {
    swarmrank_agent::transport::supervise::signal(pid, sig);
}

/// Everything the test started; killed, reaped and removed on drop (also on failure).
struct Swarm {
    prefix: String,
    bridges: Vec<Child>,
    agents_seen: Vec<u32>,
    mocks: Vec<MockRosbridge>,
    fakes: Vec<FakeXbee>,
    /// Slave ends of the ptys, held open for the whole run.
    _slaves: Vec<serialport::TTYPort>,
}

impl Swarm {
    fn note_agents(&mut self) {
        for b in &self.bridges {
            for pid in children_of(b.id()) {
                if !self.agents_seen.contains(&pid) {
                    self.agents_seen.push(pid);
                }
            }
        }
    }
}

impl Drop for Swarm {
    fn drop(&mut self) {
        for b in &mut self.bridges {
            let _ = b.kill();
            let _ = b.wait();
        }
        for &pid in &self.agents_seen {
            if alive(pid) {
                signal(pid, 9);
            }
        }
        for f in self.fakes.drain(..) {
            f.stop();
        }
        for m in self.mocks.drain(..) {
            m.stop();
        }
        remove_shm_files(&self.prefix);
    }
}

/// How the rovers' agents reach each other.
#[derive(Clone, Copy, PartialEq)]
enum Peers {
    /// One iceoryx2 prefix for every rover (one host).
    SharedPrefix,
    /// A prefix per rover, the `gbp` link over zenoh TLS.
    Zenoh,
}

/// A TCP port that was free a moment ago on 127.0.0.1.
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

/// Rover `robot`'s zenoh peers file: it listens on its own port and connects to the rovers
/// before it (a full mesh once all are up), all with the same key prefix and swarm key, and
/// its own certificate (`tls.members` left to the agent: the team).
fn peers_text(
    robot: usize,
    ports: &[u16],
    key_prefix: &str,
    key_file: &Path,
    tls: &ZenohTls,
) -> String {
    let connect: Vec<String> = ports[..robot]
        .iter()
        .map(|p| format!("\"tls/127.0.0.1:{p}\""))
        .collect();
    format!(
        "key_prefix = \"{key_prefix}\"\nlisten = [\"tls/127.0.0.1:{}\"]\nconnect = [{}]\n\
         lease_ms = 2000\nswarm_key_file = \"{}\"\n\n[tls]\nca = \"{}\"\ncert = \"{}\"\n\
         key = \"{}\"\n",
        ports[robot],
        connect.join(", "),
        key_file.display(),
        tls.ca.display(),
        tls.cert.display(),
        tls.key.display(),
    )
}

#[allow(clippy::too_many_arguments)]
fn config_text(
    robot: usize,
    port: &str,
    url: &str,
    name: &str,
    prefix: &str,
    peers: &str,
    root: &Path,
    agent: &Path,
) -> String {
    format!(
        r#"[serial]
port = "{port}"
beacon = "0013A20040A1B2C3"

[rosbridge]
url = "{url}"
pose_topic = "/merged_odom"
pose_type = "odometry"

[arrival]
radius_m = 0.3
dwell_s = 0.6
leave_margin_m = 0.1

[patrol]
map = "lobby"
robot = {robot}
strategy = "sebs"
speed_mps = 2.0

[swarm]
name = "{name}"
size = {ROVERS}
seed = 7
prefix = "{prefix}"

[agent]
binary = "{agent}"
state_dir = "{state}"
tick_hz = 10.0
measurement_sigma_db = {SIGMA_DB}
kappa = {KAPPA}
# The emulated rovers report a pose covariance (0.01 m² per axis), which a pose-aware model
# would use to widen rows by the field's gradient; the naive model keeps the agents' unaries
# the table's totals, so the end of this test can compare them with the recording exactly.
attribution = "naive"
peers = "{peers}"

[trial]
dir = "{trials}"
flush_s = 0.5
"#,
        agent = agent.display(),
        state = root.join("state").display(),
        trials = root.join("trials").display(),
    )
}

/// (robot, node) of every complete line of every rover's `measurements.csv` so far.
fn measured_so_far(trials: &Path) -> Vec<(u32, usize)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(trials).into_iter().flatten().flatten() {
        let Ok(text) = std::fs::read_to_string(e.path().join("measurements.csv")) else {
            continue;
        };
        for line in text.split_inclusive('\n').skip(1) {
            let f: Vec<&str> = line.trim_end().split(',').collect();
            if line.ends_with('\n')
                && f.len() >= 3
                && let (Ok(r), Ok(n)) = (f[1].parse(), f[2].parse())
            {
                out.push((r, n));
            }
        }
    }
    out
}

/// A deterministic permutation (xorshift Fisher-Yates).
fn shuffled(v: &[f64], seed: u64) -> Vec<f64> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut out = v.to_vec();
    for i in (1..out.len()).rev() {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        out.swap(i, (s % (i as u64 + 1)) as usize);
    }
    out
}

fn means(e: &[Estimate]) -> Vec<f64> {
    e.iter()
        .map(|x| match x {
            Estimate::Known { mean, .. } => *mean,
            Estimate::Unknown => f64::NAN,
        })
        .collect()
}

#[test]
fn four_emulated_rovers_patrol_the_lobby_and_rank_its_nodes() {
    patrol_the_lobby(Peers::SharedPrefix);
}

#[test]
fn four_emulated_rovers_on_separate_prefixes_talk_over_zenoh() {
    patrol_the_lobby(Peers::Zenoh);
}

fn patrol_the_lobby(peers: Peers) {
    let agent = agent_bin();
    let graph = embedded::load("lobby").expect("lobby").graph;
    let n = graph.node_count();
    let field =
        Arc::new(RssiField::new(&graph, &RssiFieldParams::default(), 7).expect("rssi field"));
    let truth = field.values().to_vec();
    let root = tempfile::tempdir().expect("temp dir");
    let trials = root.path().join("trials");
    let pid = std::process::id();
    // Shared: one prefix; zenoh: the bridges' per-rover prefixes `sr_<name>_r<k>_`, which all
    // start with `sr_<name>_` (what cleanup and the leftover check look for).
    let (name, prefix, config_prefix) = match peers {
        Peers::SharedPrefix => {
            let p = format!("srtest_{pid}_rs_");
            ("rover-swarm-test".to_string(), p.clone(), p)
        }
        Peers::Zenoh => {
            let name = format!("rsz{pid}");
            (name.clone(), format!("sr_{name}_"), String::new())
        }
    };
    remove_shm_files(&prefix);
    let ports: Vec<u16> = (0..ROVERS).map(|_| free_port()).collect();
    let key_file = root.path().join("swarm.key");
    std::fs::write(
        &key_file,
        "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff\n",
    )
    .unwrap();
    let ca = SwarmCa::generate("rover swarm test CA", 1).expect("swarm CA");
    let mut swarm = Swarm {
        prefix: prefix.clone(),
        bridges: Vec::new(),
        agents_seen: Vec::new(),
        mocks: Vec::new(),
        fakes: Vec::new(),
        _slaves: Vec::new(),
    };
    let epoch = Instant::now();
    let starts = [0usize, 4, 8, 12];
    for (r, &start) in starts.iter().enumerate() {
        // Off the graph: the bridge first drives to the nearest node.
        let s = (graph.node(start).x + 0.7, graph.node(start).y);
        let position = SharedPosition::default();
        let mock = MockRosbridge::start_with_position(
            MockRosbridgeConfig {
                pose_type: PoseMsgType::Odometry,
                speed_mps: 2.0,
                start: s,
                ..MockRosbridgeConfig::default()
            },
            position.clone(),
        )
        .expect("mock rosbridge");
        let (fake, port) = {
            let _g = PTY.lock().unwrap_or_else(|p| p.into_inner());
            let (master, slave) = pty_pair().expect("pty pair");
            let port = slave.name().expect("pty slave name");
            let mut rx = field.receiver(7, r as u32);
            let f = field.clone();
            let sense = move |x: f64, y: f64| {
                rx.sample(&f, x, y, epoch.elapsed().as_secs_f64())
                    .map(f64::from)
            };
            let p = position.clone();
            let fake = FakeXbee::spawn(
                Box::new(master),
                FakeXbeeConfig::default(),
                sense,
                move || p.get(),
            )
            .expect("fake xbee");
            swarm._slaves.push(slave);
            (fake, port)
        };
        let dir = root.path().join(format!("r{r}"));
        std::fs::create_dir_all(&dir).unwrap();
        let cfg = dir.join("bridge.toml");
        let peers_file = match peers {
            Peers::SharedPrefix => String::new(),
            Peers::Zenoh => {
                let f = dir.join("peers.toml");
                let key_prefix = format!("swarmrank/{name}");
                let tls = tls_pair(&dir.join("tls"), &ca, r as u16, &[], Validity::Days(1))
                    .expect("rover certificate");
                let text = peers_text(r, &ports, &key_prefix, &key_file, &tls);
                std::fs::write(&f, text).unwrap();
                f.display().to_string()
            }
        };
        std::fs::write(
            &cfg,
            config_text(
                r,
                &port,
                &mock.url(),
                &name,
                &config_prefix,
                &peers_file,
                root.path(),
                &agent,
            ),
        )
        .unwrap();
        let log = std::fs::File::create(dir.join("bridge.log")).unwrap();
        let child = Command::new(bridge_bin())
            .args(["run", "--config"])
            .arg(&cfg)
            .current_dir(root.path())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(log)
            .spawn()
            .expect("starting swarmrank-bridge");
        swarm.bridges.push(child);
        swarm.mocks.push(mock);
        swarm.fakes.push(fake);
    }

    // Patrol until every node is measured VISITS_PER_NODE times.
    let started = Instant::now();
    let mut counts = vec![0usize; n];
    while started.elapsed() < PATROL_LIMIT {
        std::thread::sleep(Duration::from_millis(500));
        swarm.note_agents();
        for b in &mut swarm.bridges {
            if let Ok(Some(status)) = b.try_wait() {
                let log = std::fs::read_to_string(root.path().join("r0/bridge.log"));
                panic!("a bridge exited early ({status}); rover 0 log: {log:?}");
            }
        }
        counts = vec![0; n];
        for (_, node) in measured_so_far(&trials) {
            counts[node] += 1;
        }
        if counts.iter().all(|&c| c >= VISITS_PER_NODE) {
            break;
        }
    }
    let patrol_s = started.elapsed().as_secs_f64();
    assert_eq!(swarm.agents_seen.len(), ROVERS, "one agent per bridge");

    // SIGTERM every bridge at once; each stops its agent.
    for b in &swarm.bridges {
        signal(b.id(), 15);
    }
    let mut summaries = Vec::new();
    for (r, b) in swarm.bridges.iter_mut().enumerate() {
        let deadline = Instant::now() + Duration::from_secs(20);
        let status = loop {
            if let Some(s) = b.try_wait().expect("wait") {
                break s;
            }
            assert!(Instant::now() < deadline, "bridge {r} ignored SIGTERM");
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut out = String::new();
        if let Some(mut so) = b.stdout.take() {
            use std::io::Read;
            let _ = so.read_to_string(&mut out);
        }
        let log = std::fs::read_to_string(root.path().join(format!("r{r}/bridge.log")))
            .unwrap_or_default();
        assert!(status.success(), "bridge {r}: {status}\n{log}");
        let summary: serde_json::Value =
            serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("bridge {r}: {e}: {out}"));
        summaries.push(summary);
    }
    for &pid in &swarm.agents_seen {
        assert!(!alive(pid), "agent {pid} survived its bridge");
    }
    for f in swarm.fakes.drain(..) {
        f.stop();
    }
    for m in swarm.mocks.drain(..) {
        m.stop();
    }
    let left: Vec<String> = shm_files(&prefix)
        .into_iter()
        .filter(|f| !swarmrank_agent::transport::supervise::is_management_file(f))
        .collect();
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
    remove_shm_files(&prefix);
    for (r, s) in summaries.iter().enumerate() {
        println!("rover {r}: {s}");
        assert_eq!(
            s["agent_final"], true,
            "rover {r} agent sent its final account"
        );
        assert_eq!(s["agent_restarts"], 0, "rover {r}");
        assert_eq!(s["frames_dropped"], 0, "rover {r}");
    }

    // The recording: every node visited and measured.
    let folders: Vec<PathBuf> = {
        let mut v: Vec<PathBuf> = std::fs::read_dir(&trials)
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .collect();
        v.sort();
        v
    };
    assert_eq!(folders.len(), ROVERS);
    let reader = TrialReader::new().node_count(n);
    let trial = reader.load_any(&trials).expect("merged trial");
    let mut visited = vec![false; n];
    for a in &trial.arrivals {
        visited[a.node] = true;
    }
    assert!(visited.iter().all(|v| *v), "unvisited nodes: {visited:?}");
    // The localiser's covariance went through rosbridge and the arrival detector into the
    // recording (the mock publishes 0.01 m² on the x and y diagonal).
    for m in &trial.measurements {
        let v = m.pose_var.expect("a pose variance column");
        assert!((v - 0.01).abs() < 1e-12, "line {}: {v}", m.line);
    }
    let mut table = StatsTable::new(ROVERS, n);
    let precision = 1.0 / (SIGMA_DB * SIGMA_DB);
    // Per robot in time order, as each agent recorded its own row.
    for robot in 0..ROVERS as u32 {
        for m in trial.measurements.iter().filter(|m| m.robot == robot) {
            table
                .record_own(robot as usize, m.node, m.value, precision)
                .expect("valid measurement");
        }
    }
    let measured: Vec<usize> = (0..n)
        .map(|i| table.node_totals(i).count as usize)
        .collect();
    assert!(
        measured.iter().all(|&c| c >= 1),
        "measurements per node {measured:?}"
    );

    // The ranking from the recording.
    let weighted = means(&visit_weighted_means(&table));
    let params = GbpParams {
        kappa: KAPPA,
        ..GbpParams::default()
    };
    let exact = means(&exact_solve(&graph, &params, &table.unaries()).expect("exact solve"));
    let rho_w = spearman(&truth, &weighted).expect("rho weighted");
    let rho_gbp = spearman(&truth, &exact).expect("rho gbp");
    let shuffles: Vec<f64> = (1..=200)
        .filter_map(|k| spearman(&truth, &shuffled(&exact, k)))
        .collect();
    let rho_random = shuffles.iter().sum::<f64>() / shuffles.len() as f64;
    let mut sorted = shuffles.clone();
    sorted.sort_by(f64::total_cmp);
    let rho_random_p95 = sorted[(sorted.len() * 95) / 100];
    println!(
        "patrol {patrol_s:.1} s, {} measurements (per node {measured:?}); Spearman vs truth: \
         weighted {rho_w:.3}, GBP/exact {rho_gbp:.3}; shuffled: mean {rho_random:.3}, 95th \
         percentile {rho_random_p95:.3}",
        trial.measurements.len()
    );
    assert!(rho_gbp > 0.5 && rho_w > 0.5, "{rho_gbp} {rho_w}");
    assert!(
        rho_gbp > rho_random_p95 + 0.2,
        "{rho_gbp} vs {rho_random_p95}"
    );
    assert!(rho_random.abs() < 0.2, "{rho_random}");

    // Every agent ended with the whole swarm's table.
    let want = table.unaries();
    for dir in &folders {
        let rows = read_agent_estimates(dir).expect("agent_estimates.csv");
        assert_eq!(rows.len(), n, "{}", dir.display());
        for (row, &(p, s)) in rows.iter().zip(&want) {
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
            assert!(
                close(row.unary_prec, p) && close(row.unary_sum, s),
                "{}: node {} has ({}, {}), the recording ({p}, {s})",
                dir.display(),
                row.node,
                row.unary_prec,
                row.unary_sum
            );
        }
        // The agent's own GBP ranks as well as the replay.
        let gbp: Vec<f64> = rows
            .iter()
            .map(|r| r.gbp_mean.unwrap_or(f64::NAN))
            .collect();
        let rho_agent = spearman(&truth, &gbp).expect("agent rho");
        assert!(rho_agent > 0.5, "{}: {rho_agent}", dir.display());
    }
    drop(swarm);
    assert!(shm_files(&prefix).is_empty());
}
