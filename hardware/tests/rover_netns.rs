//! The emulated four-rover swarm of `rover_swarm`, each rover on its own network stack: a hub
//! namespace with a Linux bridge, one namespace per rover joined to it by a veth pair, the
//! rover's address only inside its namespace. Each rover's mock rosbridge listens on its own
//! namespace's loopback (as rosbridge runs on a Leo Rover itself); its fake XBee stays a pty
//! (a serial device is not networked); its `swarmrank-bridge run` and the agent it starts run
//! inside its namespace, and the agents' `gbp` link is zenoh over TLS (a certificate per
//! rover from a swarm CA made at run time, zenoh's access control) to the other rovers'
//! namespace addresses.
//!
//! Every connection between two rovers goes through a link shaper's relay inside the
//! accepting rover's namespace (zenoh itself listens on that namespace's loopback, so gossip
//! cannot bypass the relays). Where the kernel has `netem`, it shapes every rover's egress
//! and the relays only cut and tee; without it the relays also shape (delay, jitter, loss as
//! retransmission waits). The test prints which one shaped.
//!
//! Mid-patrol every link of rover 3 is cut (connections closed, reconnects refused) while the
//! rovers keep measuring, then restored. Checks: the swarm ranks the lobby by the criteria of
//! `rover_swarm`, every agent ends with every recorded measurement (nothing lost across the
//! cut), the tee of one link saw the traffic and none of it in the clear (the swarm's key
//! prefix appears nowhere in it), and afterwards no namespace, interface, process
//! or shared-memory file of the test is left. Without root or `ip` the test prints
//! `skipped: …` and passes, except under CI (`CI` set), where it fails.
//!
//! Needs `swarmrank-agent` built with the `zenoh` feature next to `swarmrank-bridge` (the
//! workspace test build has it; alone: `cargo build --release -p swarmrank-protocol --bins
//! --features zenoh`).

mod netns;
mod rover_common;

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use netns::enter::{command_in, in_netns};
use netns::{Topology, Unavailable, leftovers};
use rover_common::config::{BridgeFile, peers_text, rover_tls, swarm_signing};
use rover_common::emulated::start_rover;
use rover_common::procs::{agent_bin, bridge_bin};
use rover_common::swarm::{Swarm, by_robot, per_node};
use rover_common::{ROVERS, SWARM_KEY_HEX, VISITS_PER_NODE, checks};
use swarmrank_agent::map::embedded;
use swarmrank_hardware::emulation::MockRosbridge;
use swarmrank_hardware::emulation::link_shaper::{LinkState, Relay, RelayConfig, ShapeParams};
use swarmrank_protocol::transport::secret_file::write_private;
use swarmrank_protocol::transport::supervise::shm_files;
use swarmrank_protocol::transport::zenoh::certs::SwarmCa;
use swarmrank_sim_world::field::{RssiField, RssiFieldParams};

/// Guard against a hang only; the assertions are on what was recorded.
const LIMIT: Duration = Duration::from_secs(300);
/// Rover `r`'s zenoh listens on 127.0.0.1:(ZENOH_PORT + r) inside its namespace (distinct
/// ports: a gossiped loopback locator never reaches another rover's zenoh).
const ZENOH_PORT: u16 = 7447;
/// The rover whose links are cut and restored.
const CUT: usize = 3;
/// The link whose relay tees: rover CUT connecting to rover 0.
const TEED: (usize, usize) = (CUT, 0);
const SHAPE: ShapeParams = ShapeParams {
    delay: Duration::from_millis(20),
    jitter: Duration::from_millis(10),
    loss: 0.02,
    rto: Duration::from_millis(200),
};

/// The port of the relay in rover `to`'s namespace that rover `from` connects to.
fn relay_port(from: usize, to: usize) -> u16 {
    9000 + 10 * from as u16 + to as u16
}

/// How the links were shaped.
enum Shaping {
    Netem,
    Relay { why: String },
}

/// Everything the test made, dropped in this order: processes, relays, namespaces.
struct Net {
    swarm: Swarm,
    /// (from, to, relay) for every link, `from > to` (rover `from` connects).
    relays: Vec<(usize, usize, Relay)>,
    topo: Topology,
}

impl Net {
    fn relays_of(&self, rover: usize) -> impl Iterator<Item = &Relay> {
        self.relays
            .iter()
            .filter(move |(f, t, _)| *f == rover || *t == rover)
            .map(|(_, _, r)| r)
    }

    fn teed(&self) -> &Relay {
        let (f, t) = TEED;
        self.relays
            .iter()
            .find(|(a, b, _)| (*a, *b) == (f, t))
            .map(|(_, _, r)| r)
            .expect("the teed link")
    }
}

/// Polls the swarm until `done` or the guard limit.
fn until(net: &mut Net, started: Instant, what: &str, mut done: impl FnMut(&Net) -> bool) {
    loop {
        net.swarm.poll();
        if done(net) {
            return;
        }
        assert!(started.elapsed() < LIMIT, "gave up waiting for {what}");
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[test]
fn four_rovers_in_their_own_network_namespaces_rank_the_lobby_across_a_cut() {
    let pid = std::process::id();
    let prefix = format!("srn{pid}");
    let topo = match Topology::create(&prefix, ROVERS) {
        Ok(t) => t,
        Err(Unavailable(why)) => {
            assert!(
                std::env::var_os("CI").is_none(),
                "CI must run this test: {why}"
            );
            println!("skipped: {why}");
            return;
        }
    };
    let shaping = match topo.netem_probe() {
        Ok(()) => {
            let (d, j) = (
                SHAPE.delay.as_millis() as u64,
                SHAPE.jitter.as_millis() as u64,
            );
            topo.netem_apply(d, j, SHAPE.loss * 100.0).expect("netem");
            Shaping::Netem
        }
        Err(why) => Shaping::Relay { why },
    };
    match &shaping {
        Shaping::Netem => println!("link shaping: kernel netem on every rover's eth0 ({SHAPE:?})"),
        Shaping::Relay { why } => {
            println!("link shaping: user-space relays ({SHAPE:?}); netem unavailable: {why}")
        }
    }
    let relay_shape = match shaping {
        Shaping::Netem => ShapeParams::CLEAR,
        Shaping::Relay { .. } => SHAPE,
    };

    let agent = agent_bin();
    let graph = embedded::load("lobby").expect("lobby").graph;
    let n = graph.node_count();
    let field =
        Arc::new(RssiField::new(&graph, &RssiFieldParams::default(), 7).expect("rssi field"));
    let truth = field.values().to_vec();
    let root = tempfile::tempdir().expect("temp dir");
    let trials = root.path().join("trials");
    let name = format!("rsn{pid}");
    let key_prefix = format!("swarmrank/{name}");
    let key_file = root.path().join("swarm.key");
    // A key others may read is refused: the swarm key is written owner-only.
    write_private(&key_file, SWARM_KEY_HEX.as_bytes()).unwrap();
    let mut net = Net {
        swarm: Swarm::new(&format!("sr_{name}_"), root.path()),
        relays: Vec::new(),
        topo,
    };

    for from in 1..ROVERS {
        for to in 0..from {
            let config = RelayConfig {
                listen: SocketAddr::new(Topology::addr(to).into(), relay_port(from, to)),
                upstream: SocketAddr::from(([127, 0, 0, 1], ZENOH_PORT + to as u16)),
                forward: relay_shape,
                back: relay_shape,
                seed: 7,
                link: (from * ROVERS + to) as u32,
                tee_bytes: if (from, to) == TEED { 4 << 20 } else { 0 },
            };
            let relay = in_netns(&net.topo.rover(to), move || Relay::start(config))
                .expect("entering the namespace")
                .expect("relay");
            net.relays.push((from, to, relay));
        }
    }

    let ca = SwarmCa::generate("rover netns test CA", 1).expect("swarm CA");
    let signing = swarm_signing(&root.path().join("signing"));
    let epoch = Instant::now();
    for (r, rover_signing) in signing.iter().enumerate() {
        let ns = net.topo.rover(r);
        let rover = start_rover(r, &graph, &field, epoch, |cfg, pos| {
            in_netns(&ns, move || MockRosbridge::start_with_position(cfg, pos))?
        });
        let dir = root.path().join(format!("r{r}"));
        std::fs::create_dir_all(&dir).unwrap();
        let listen = [format!("tls/127.0.0.1:{}", ZENOH_PORT + r as u16)];
        let connect: Vec<String> = (0..r)
            .map(|to| format!("tls/{}:{}", Topology::addr(to), relay_port(r, to)))
            .collect();
        let peers = dir.join("peers.toml");
        let tls = rover_tls(
            &dir,
            &ca,
            r,
            &[Topology::addr(r).to_string()],
            rover_signing,
        );
        std::fs::write(
            &peers,
            peers_text(&listen, &connect, &key_prefix, &key_file, &tls),
        )
        .unwrap();
        let cfg = dir.join("bridge.toml");
        let text = BridgeFile {
            robot: r,
            port: &rover.port,
            url: &rover.mock.url(),
            name: &name,
            prefix: "",
            peers: &peers.display().to_string(),
            root: root.path(),
            agent: &agent,
            fusion: "replica",
        }
        .text();
        std::fs::write(&cfg, text).unwrap();
        net.swarm.rovers.push(rover);
        let cmd = command_in(&ns, bridge_bin()).expect("the rover's namespace");
        net.swarm.spawn_bridge(r, &cfg, cmd);
    }

    // Every link up and every rover measuring, then rover CUT cut off while all keep going.
    let started = Instant::now();
    until(
        &mut net,
        started,
        "every link and a measurement by every rover",
        |net| {
            net.relays.iter().all(|(_, _, r)| r.counts().live >= 1)
                && (0..ROVERS as u32).all(|r| by_robot(&trials, r) >= 1)
        },
    );
    let before: Vec<usize> = (0..ROVERS as u32).map(|r| by_robot(&trials, r)).collect();
    let accepted: Vec<u64> = net.relays_of(CUT).map(|r| r.counts().accepted).collect();
    for relay in net.relays_of(CUT) {
        relay.cut();
    }
    until(&mut net, started, "measurements during the cut", |_| {
        (0..ROVERS).all(|r| by_robot(&trials, r as u32) >= before[r] + 2)
    });
    for relay in net.relays_of(CUT) {
        assert_eq!(relay.state(), LinkState::Cut);
        assert_eq!(relay.counts().live, 0, "a cut link carries no connection");
        assert!(
            relay.counts().closed_by_cut >= 1,
            "the cut closed a live link"
        );
        relay.restore();
    }
    let during: Vec<usize> = (0..ROVERS as u32).map(|r| by_robot(&trials, r)).collect();
    let cut_s = started.elapsed().as_secs_f64();
    until(&mut net, started, "the cut links to heal", |net| {
        net.relays_of(CUT)
            .zip(&accepted)
            .all(|(r, &a)| r.counts().accepted > a && r.counts().live >= 1)
    });
    let healed_s = started.elapsed().as_secs_f64();
    until(
        &mut net,
        started,
        "every node measured after the heal",
        |_| {
            per_node(&trials, n).iter().all(|&c| c >= VISITS_PER_NODE)
                && (0..ROVERS).all(|r| by_robot(&trials, r as u32) >= during[r] + 2)
        },
    );
    let patrol_s = started.elapsed().as_secs_f64();
    println!(
        "measurements per rover: before the cut {before:?}, at the restore {during:?}; cut at \
         {cut_s:.1} s, healed by {healed_s:.1} s, stopped at {patrol_s:.1} s"
    );
    assert_eq!(net.swarm.agents_seen.len(), ROVERS, "one agent per bridge");

    let summaries = net.swarm.stop();
    for (from, to, relay) in &net.relays {
        println!("link {from}->{to}: {:?}", relay.counts());
    }
    // The tee saw the link's traffic both ways, and none of it in the clear: without TLS the
    // swarm's key expressions cross the link by name (zenoh declares them so), over TLS they
    // must not be found anywhere in the captured bytes.
    let cap = net.teed().capture();
    assert!(cap.seen_forward > 0 && cap.seen_back > 0, "{cap:?}");
    // Known payloads: the key prefix, the liveliness keys' segment and the swarm's name.
    let clear = [key_prefix.as_str(), "/alive/", name.as_str()]
        .iter()
        .try_for_each(|known| cap.check_unreadable(known.as_bytes()));
    println!(
        "tee on link {}->{}: {} bytes forward, {} back; key prefix {key_prefix:?}, \
         `/alive/`, swarm name {name:?}: {}",
        TEED.0,
        TEED.1,
        cap.seen_forward,
        cap.seen_back,
        match &clear {
            Ok(()) => "not readable".to_string(),
            Err(e) => e.to_string(),
        }
    );
    if let Err(e) = &clear {
        panic!("the link carried a known payload in the clear over TLS: {e}");
    }
    checks::check_summaries(&summaries);
    checks::check_tls_summaries(&summaries);
    checks::check_trial_protection(&trials);
    checks::check_outcome(&trials, &graph, &truth, patrol_s, checks::Fusion::Replica);

    let inodes = net.topo.inodes();
    let shm_prefix = net.swarm.prefix.clone();
    drop(net);
    let left = leftovers(&prefix, &inodes);
    assert!(left.is_empty(), "left behind: {left:?}");
    assert!(shm_files(&shm_prefix).is_empty());
}
