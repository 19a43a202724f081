//! Four emulated Leo Rovers patrolling the embedded `lobby` map end to end, as on the real
//! swarm: per rover a mock rosbridge (moving the rover towards its goals), a fake XBee on a
//! pty sensing sim-world's RSSI field at the rover's position, a `swarmrank-bridge run`
//! process and its `swarmrank-agent` child. The agents talk to each other either on a shared
//! iceoryx2 prefix (one host), or — as rovers on separate computers do — each rover on its
//! own iceoryx2 prefix with the agents' `gbp` link over zenoh on loopback (explicit TCP
//! endpoints, swarm-key HMAC). The test lets them patrol until every node has been measured
//! a few times, stops the bridges with SIGTERM (each stops its agent), and then checks from
//! the four trial folders alone that
//!
//! * every node was visited and measured;
//! * the ranking computed from the recorded measurements (visit-weighted means and the exact
//!   GBP posterior) correlates with the field's ground truth far better than a shuffled one;
//! * every agent ended with the same statistics table, equal to all recorded measurements
//!   (they exchanged their data); in fusion mode `gbp` (zenoh only), where no robot holds the
//!   whole table, every node's owner holds every recorded measurement of it, and every agent
//!   ranks every node;
//! * no process and no shared-memory file is left.
//!
//! The zenoh variant needs an agent built with the `zenoh` feature: the workspace test build
//! (`cargo test --workspace`) has it through a dev-dependency of `tests/`.
//!
//! Needs `swarmrank-agent` next to `swarmrank-bridge` (`cargo build --release -p
//! swarmrank-protocol --bins`, or the debug equivalent for a debug test run).

mod rover_common;

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use rover_common::checks::Fusion;
use rover_common::config::{BridgeFile, peers_text, rover_tls, swarm_signing};
use rover_common::emulated::start_rover;
use rover_common::procs::agent_bin;
use rover_common::swarm::{Swarm, per_node};
use rover_common::{ROVERS, SWARM_KEY_HEX, VISITS_PER_NODE, checks};
use swarmrank_agent::map::embedded;
use swarmrank_hardware::emulation::MockRosbridge;
use swarmrank_protocol::transport::secret_file::write_private;
use swarmrank_protocol::transport::supervise::shm_files;
use swarmrank_protocol::transport::zenoh::ZenohTls;
use swarmrank_protocol::transport::zenoh::certs::{LOOPBACK_HOSTS, SwarmCa};
use swarmrank_sim_world::field::{RssiField, RssiFieldParams};

/// Guard against a hang only; the assertions are on what was recorded.
const PATROL_LIMIT: Duration = Duration::from_secs(120);

/// How the rovers' agents reach each other.
#[derive(Clone, Copy, PartialEq)]
enum Peers {
    /// One iceoryx2 prefix for every rover (one host).
    SharedPrefix,
    /// A prefix per rover, the `gbp` link over zenoh.
    Zenoh,
}

/// A TCP port that was free a moment ago on 127.0.0.1, below the kernel's ephemeral range
/// (32768 and up by default). A port the kernel hands out for `bind(0)` is one it also hands
/// out as the local end of outgoing connections, so the other rovers' zenoh connections can
/// take it before this rover's agent listens there, for as long as they live. Each call
/// tries the next port of this process's own run (distinct for the tests running at once).
fn free_port() -> u16 {
    use std::sync::atomic::{AtomicU32, Ordering};
    const FIRST: u32 = 20_000;
    const SPAN: u32 = 12_000;
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let base = std::process::id() % SPAN;
    (0..SPAN)
        .map(|_| FIRST + (base + NEXT.fetch_add(1, Ordering::Relaxed)) % SPAN)
        .find(|&p| std::net::TcpListener::bind(("127.0.0.1", p as u16)).is_ok())
        .expect("a free port below the ephemeral range") as u16
}

/// Rover `robot`'s zenoh peers file: it listens on its own port and connects to the rovers
/// before it (a full mesh once all are up) over TLS, all with the same key prefix and swarm key.
fn loopback_peers(
    robot: usize,
    ports: &[u16],
    key_prefix: &str,
    key_file: &Path,
    tls: &ZenohTls,
) -> String {
    let connect: Vec<String> = ports[..robot]
        .iter()
        .map(|p| format!("tls/127.0.0.1:{p}"))
        .collect();
    let listen = [format!("tls/127.0.0.1:{}", ports[robot])];
    peers_text(&listen, &connect, key_prefix, key_file, tls)
}

#[test]
fn four_emulated_rovers_patrol_the_lobby_and_rank_its_nodes() {
    patrol_the_lobby(Peers::SharedPrefix, Fusion::Replica);
}

#[test]
fn four_emulated_rovers_on_separate_prefixes_talk_over_zenoh() {
    patrol_the_lobby(Peers::Zenoh, Fusion::Replica);
}

/// Fusion mode `gbp` between rovers (issue 12): the agents exchange GBP messages over zenoh
/// instead of replicating each other's tables.
#[test]
fn four_emulated_rovers_in_fusion_mode_gbp_rank_the_lobby_over_zenoh() {
    patrol_the_lobby(Peers::Zenoh, Fusion::Gbp);
}

fn patrol_the_lobby(peers: Peers, fusion: Fusion) {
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
            // One name per test of this process: the zenoh tests run in parallel.
            let name = format!("rsz{pid}{}", &fusion.name()[..1]);
            (name.clone(), format!("sr_{name}_"), String::new())
        }
    };
    let ports: Vec<u16> = (0..ROVERS).map(|_| free_port()).collect();
    let key_file = root.path().join("swarm.key");
    // A key others may read is refused: the swarm key is written owner-only.
    write_private(&key_file, SWARM_KEY_HEX.as_bytes()).unwrap();
    let ca = SwarmCa::generate("rover swarm test CA", 1).expect("swarm CA");
    let signing = swarm_signing(&root.path().join("signing"));
    let mut swarm = Swarm::new(&prefix, root.path());
    let epoch = Instant::now();
    for (r, rover_signing) in signing.iter().enumerate() {
        let rover = start_rover(r, &graph, &field, epoch, MockRosbridge::start_with_position);
        let dir = root.path().join(format!("r{r}"));
        std::fs::create_dir_all(&dir).unwrap();
        let cfg = dir.join("bridge.toml");
        let peers_file = match peers {
            Peers::SharedPrefix => String::new(),
            Peers::Zenoh => {
                let f = dir.join("peers.toml");
                let key_prefix = format!("swarmrank/{name}");
                let loopback = LOOPBACK_HOSTS.map(String::from);
                let tls = rover_tls(&dir, &ca, r, &loopback, rover_signing);
                let text = loopback_peers(r, &ports, &key_prefix, &key_file, &tls);
                std::fs::write(&f, text).unwrap();
                f.display().to_string()
            }
        };
        let text = BridgeFile {
            robot: r,
            port: &rover.port,
            url: &rover.mock.url(),
            name: &name,
            prefix: &config_prefix,
            peers: &peers_file,
            root: root.path(),
            agent: &agent,
            fusion: fusion.name(),
        }
        .text();
        std::fs::write(&cfg, text).unwrap();
        swarm.rovers.push(rover);
        swarm.spawn_bridge(r, &cfg, Swarm::bridge_command());
    }

    // Patrol until every node is measured VISITS_PER_NODE times.
    let started = Instant::now();
    while started.elapsed() < PATROL_LIMIT {
        std::thread::sleep(Duration::from_millis(500));
        swarm.poll();
        if per_node(&trials, n).iter().all(|&c| c >= VISITS_PER_NODE) {
            break;
        }
    }
    let patrol_s = started.elapsed().as_secs_f64();
    assert_eq!(swarm.agents_seen.len(), ROVERS, "one agent per bridge");
    let summaries = swarm.stop();
    checks::check_summaries(&summaries);
    if let Peers::Zenoh = peers {
        checks::check_tls_summaries(&summaries);
        checks::check_trial_protection(&trials);
    }
    checks::check_outcome(&trials, &graph, &truth, patrol_s, fusion);
    drop(swarm);
    assert!(shm_files(&prefix).is_empty());
}

/// `check-config` checks the rover's signing key as the agent will at start (signing is on
/// by default, with the files next to the certificate): it refuses a missing key, one
/// others may read, one that is not a key, and one whose public key `signers.toml` does not
/// list for this rover, naming the file and the reason; `[signing] enabled = false` passes
/// with a warning.
#[test]
fn check_config_checks_the_signing_key_naming_the_file_and_reason() {
    use std::os::unix::fs::PermissionsExt;
    use std::process::Command;
    use swarmrank_hardware::bridge::swarm_config::PEERS_EXAMPLE;
    let root = tempfile::tempdir().expect("temp dir");
    let ca = SwarmCa::generate("check-config test CA", 1).expect("swarm CA");
    let signing = swarm_signing(&root.path().join("signing"));
    let dir = root.path().join("r1");
    let tls = rover_tls(&dir, &ca, 1, &LOOPBACK_HOSTS.map(String::from), &signing[1]);
    let key_file = root.path().join("swarm.key");
    write_private(&key_file, SWARM_KEY_HEX.as_bytes()).unwrap();
    let peers = dir.join("peers.toml");
    let base = loopback_peers(1, &[7447, 7448], "swarmrank/cc", &key_file, &tls);
    std::fs::write(&peers, &base).unwrap();
    let cfg = dir.join("bridge.toml");
    let text = BridgeFile {
        robot: 1,
        port: "/dev/null",
        url: "ws://127.0.0.1:9",
        name: "cc",
        prefix: "",
        peers: &peers.display().to_string(),
        root: root.path(),
        agent: &agent_bin(),
        fusion: "replica",
    }
    .text();
    std::fs::write(&cfg, text).unwrap();
    let check = || {
        let out = Command::new(rover_common::procs::bridge_bin())
            .arg("check-config")
            .arg(&cfg)
            .output()
            .unwrap();
        let said = String::from_utf8_lossy(&out.stdout).into_owned()
            + &String::from_utf8_lossy(&out.stderr);
        (out.status.success(), said)
    };
    let (ok, said) = check();
    assert!(ok && said.contains("signing on"), "{said}");
    assert!(!said.contains("signing.enabled"), "{said}");
    assert!(PEERS_EXAMPLE.contains("enabled = false"));

    let sign = tls.cert.parent().unwrap().join("member-1.sign");
    let genuine = std::fs::read(&sign).unwrap();
    let name = sign.display().to_string();
    let refused = |why: &str, needles: &[&str]| {
        let (ok, said) = check();
        assert!(!ok, "{why}: passed check-config");
        for n in needles {
            assert!(said.contains(n), "{why}: no {n:?} in {said}");
        }
    };
    std::fs::set_permissions(&sign, std::fs::Permissions::from_mode(0o644)).unwrap();
    refused("readable by others", &["signing.key", &name, "chmod 600"]);
    std::fs::set_permissions(&sign, std::fs::Permissions::from_mode(0o600)).unwrap();
    std::fs::write(&sign, "not a key\n").unwrap();
    refused(
        "not a key",
        &["signing.key", &name, "not an Ed25519 signing key"],
    );
    // Rover 0's key in rover 1's place: signers.toml lists another public key for rover 1.
    std::fs::write(&sign, std::fs::read(&signing[0].key).unwrap()).unwrap();
    refused(
        "another rover's key",
        &["signing.public_keys", "member 1's public key", &name],
    );
    std::fs::remove_file(&sign).unwrap();
    refused(
        "missing",
        &["signing.key", &name, "not found", "enabled = false"],
    );

    std::fs::write(&peers, format!("{base}\n[signing]\nenabled = false\n")).unwrap();
    let (ok, said) = check();
    assert!(ok && said.contains("signing off"), "{said}");
    assert!(said.contains("warning: signing.enabled = false"), "{said}");
    write_private(&sign, &genuine).unwrap();
}
