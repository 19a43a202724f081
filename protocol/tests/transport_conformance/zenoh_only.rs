//! What only the zenoh backend has: swarm-key authentication against frames from the open
//! network, and liveliness (a peer that closes or goes silent is reported `Left`).
//!
//! The attacker is a bare zenoh session on the same key expressions: it can publish
//! anything, and it records genuine frames to replay or alter them.

use std::time::{Duration, Instant};

use swarmrank_protocol::transport::auth::{AuthCounters, Sealer, SwarmKey};
use swarmrank_protocol::transport::memory::LinkRole;
use swarmrank_protocol::transport::zenoh::{PeerEvent, ZenohEndpoint, ZenohTransport};
use swarmrank_protocol::transport::{LinkId, Transport, Wake};
use zenoh::Wait;

use super::checks::{DEADLINE, Got, Spec, collect, drain};
use super::fabrics::Zenoh;

/// Waits (in `wait` calls, not a spin) until `cond` holds for `t`.
pub(super) fn wait_until(
    t: &mut ZenohTransport,
    what: &str,
    mut cond: impl FnMut(&mut ZenohTransport) -> bool,
) {
    let start = Instant::now();
    while !cond(t) {
        assert!(start.elapsed() < DEADLINE, "gave up waiting for {what}");
        t.wait(Duration::from_millis(50)).expect("wait");
    }
}

/// A bare zenoh session connected to `endpoints` (the same config as a member's).
fn attacker(endpoints: Vec<String>, prefix: &str) -> zenoh::Session {
    let mut c = Zenoh::default().config(999, prefix);
    c.connect = endpoints;
    zenoh::open(c.to_zenoh().expect("config"))
        .wait()
        .expect("attacker session")
}

#[test]
fn foreign_tampered_replayed_and_malformed_frames_are_rejected_and_counted() {
    let key = SwarmKey::from_bytes([0x42; 32]);
    let fabric = Zenoh {
        key: Some(key.clone()),
        ..Zenoh::default()
    };
    let tx: Spec = &[("bus", LinkRole::Send)];
    let rx: Spec = &[("bus", LinkRole::Receive)];
    let mut swarm = fabric.build(&[tx, rx]);
    let bus = swarm.ts[0].link_key(LinkId(0)).expect("key").to_string();

    let mallory = attacker(swarm.endpoints(), &swarm.prefix);
    let recorder = mallory
        .declare_subscriber(format!("{bus}/*"))
        .wait()
        .expect("recorder");
    // Declared after the recorder: a member that sees the token knows the recorder too.
    let _token = mallory
        .liveliness()
        .declare_token(format!("{}/alive/999", swarm.prefix))
        .wait()
        .expect("token");
    for t in swarm.ts.iter_mut() {
        wait_until(t, "the attacker's token", |t| {
            t.peers_alive().contains(&999)
        });
    }

    // A genuine frame, recorded on its way.
    swarm.ts[0].send(LinkId(0), b"genuine", true).expect("send");
    let recorded = recorder
        .recv_timeout(DEADLINE)
        .expect("recorder channel")
        .expect("a recorded frame")
        .payload()
        .to_bytes()
        .to_vec();
    assert_eq!(
        collect(&mut swarm.ts[1], 1),
        vec![(LinkId(0), b"genuine".to_vec())]
    );

    // On member 0's own key (without TLS nothing holds a publisher to its own keys).
    let publisher = mallory
        .declare_publisher(format!("{bus}/0"))
        .wait()
        .expect("publisher");
    let mut tampered = recorded.clone();
    let mid = tampered.len() / 2;
    tampered[mid] ^= 1;
    let mut foreign = Sealer::starting_now(&SwarmKey::from_bytes([7; 32]), 0);
    let attacks: Vec<Vec<u8>> = vec![
        recorded.clone(),                        // replayed
        tampered,                                // tampered
        foreign.seal(bus.as_bytes(), b"\x01hi"), // foreign key (wake flag + payload)
        vec![1; 64],                             // unsealed, long enough to parse
        vec![1, 2, 3],                           // too short for a seal
    ];
    for a in attacks {
        publisher.put(a).wait().expect("attack");
    }
    let want = AuthCounters {
        foreign_or_tampered: 3,
        replayed: 1,
        malformed: 1,
    };
    wait_until(&mut swarm.ts[1], "the rejections", |t| {
        t.auth_counters() == want
    });

    // Nothing of it reached `receive`; the genuine sender still gets through.
    swarm.ts[0].send(LinkId(0), b"after", true).expect("send");
    let got: Vec<Got> = collect(&mut swarm.ts[1], 1);
    assert_eq!(got, vec![(LinkId(0), b"after".to_vec())]);
    let c = swarm.ts[1].counters();
    assert_eq!((c.auth, c.delivered, c.malformed), (want, 2, 0));
    drop(publisher);
    drop(recorder);
    let _ = mallory.close().wait();
}

#[test]
fn a_keyed_member_rejects_an_unkeyed_one() {
    // Same prefix and link, one member without the key: its bare frames are foreign. (The
    // unkeyed member checks nothing, by definition; the agent's decoder drops what it gets.)
    let keyed = Zenoh {
        key: Some(SwarmKey::from_bytes([1; 32])),
        ..Zenoh::default()
    };
    let both: Spec = &[("bus", LinkRole::Both)];
    let mut swarm = keyed.build(&[both]);
    let mut plain_cfg = Zenoh::default().config(1, &swarm.prefix);
    plain_cfg.connect = swarm.endpoints();
    let mut plain_ep = ZenohEndpoint::open(plain_cfg).expect("open");
    plain_ep.add_link("bus", LinkRole::Both).expect("link");
    let mut plain = plain_ep.start().expect("start");
    wait_until(&mut swarm.ts[0], "the plain member", |t| {
        t.peers_alive() == [1]
    });
    wait_until(&mut plain, "the keyed member", |t| t.peers_alive() == [0]);
    for _ in 0..3 {
        plain
            .send(LinkId(0), b"bare frame, long enough to hold a seal", true)
            .expect("send");
    }
    plain.send(LinkId(0), b"short", true).expect("send");
    let want = AuthCounters {
        foreign_or_tampered: 3,
        replayed: 0,
        malformed: 1,
    };
    wait_until(&mut swarm.ts[0], "the rejections", |t| {
        t.auth_counters() == want
    });
    let mut got = Vec::new();
    assert_eq!(drain(&mut swarm.ts[0], &mut got), 0);
}

#[test]
fn a_closed_peer_is_reported_left() {
    let fabric = Zenoh::default();
    let spec: Spec = &[("bus", LinkRole::Both)];
    let mut swarm = fabric.build(&[spec, spec, spec]);
    assert_eq!(swarm.ts[0].peers_alive(), vec![1, 2]);
    let leaver = swarm.ts.remove(2);
    drop(leaver);
    wait_until(&mut swarm.ts[0], "member 2 to leave", |t| {
        t.peers_alive() == [1]
    });
    assert_eq!(swarm.ts[0].peer_events(), vec![PeerEvent::Left(2)]);
    wait_until(&mut swarm.ts[1], "member 2 to leave", |t| {
        t.peers_alive() == [0]
    });
}

/// A member that starts before the peer it connects to does not block or fail: zenoh
/// retries in the background, and the two meet once the peer listens.
#[test]
fn start_order_does_not_matter() {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("free port")
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let prefix = format!("swarmrank-conf/{}-early", std::process::id());
    let fabric = Zenoh::default();
    let mut early_cfg = fabric.config(0, &prefix);
    early_cfg.connect = vec![endpoint.clone()];
    let mut early = ZenohEndpoint::open(early_cfg).expect("open with the peer down");
    early.add_link("bus", LinkRole::Both).expect("link");
    let mut early = early.start().expect("start");
    assert!(early.peers_alive().is_empty());
    let mut late_cfg = fabric.config(1, &prefix);
    late_cfg.listen = vec![endpoint];
    let mut late = ZenohEndpoint::open(late_cfg).expect("open");
    late.add_link("bus", LinkRole::Both).expect("link");
    let mut late = late.start().expect("start");
    wait_until(&mut early, "the late peer", |t| t.peers_alive() == [1]);
    wait_until(&mut late, "the early peer", |t| t.peers_alive() == [0]);
    early.send(LinkId(0), b"hello", true).expect("send");
    assert_eq!(collect(&mut late, 1), vec![(LinkId(0), b"hello".to_vec())]);
}

/// The environment variable that turns [`zenoh_child_peer`] into a member connecting to
/// the given endpoint.
const CHILD_ENV: &str = "SWARMRANK_CONFORMANCE_CHILD";

/// Not a test of its own: run as a child process by
/// [`a_frozen_peer_is_reported_left_after_its_lease`], it joins the swarm and stays until
/// its standard input closes (the parent is gone) or two minutes pass.
#[test]
#[ignore = "child process of a_frozen_peer_is_reported_left_after_its_lease"]
fn zenoh_child_peer() {
    let Ok(arg) = std::env::var(CHILD_ENV) else {
        return;
    };
    let (prefix, endpoint) = arg.split_once(' ').expect("prefix and endpoint");
    let mut c = Zenoh {
        lease: Duration::from_secs(1),
        ..Zenoh::default()
    }
    .config(7, prefix);
    c.connect = vec![endpoint.to_string()];
    let mut ep = ZenohEndpoint::open(c).expect("open");
    ep.add_link("bus", LinkRole::Both).expect("link");
    let mut t = ep.start().expect("start");
    let stop = t.stopper();
    std::thread::spawn(move || {
        let _ = std::io::copy(&mut std::io::stdin(), &mut std::io::sink());
        stop.request_stop();
    });
    let end = Instant::now() + Duration::from_secs(120);
    while Instant::now() < end && t.wait(Duration::from_secs(1)).expect("wait") != Wake::Stop {}
}

/// Kills the child peer however the test ends.
struct ChildGuard(std::process::Child);

impl Drop for ChildGuard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A peer that stops answering without closing its connection (a frozen process; on a
/// rover, one that lost power or Wi-Fi) is reported `Left` once its lease runs out.
#[test]
fn a_frozen_peer_is_reported_left_after_its_lease() {
    let fabric = Zenoh {
        lease: Duration::from_secs(1),
        ..Zenoh::default()
    };
    let spec: Spec = &[("bus", LinkRole::Both)];
    let mut swarm = fabric.build(&[spec]);
    let arg = format!("{} {}", swarm.prefix, swarm.endpoints()[0]);
    let child = std::process::Command::new(std::env::current_exe().expect("test binary"))
        .args(["--exact", "zenoh_only::zenoh_child_peer", "--ignored"])
        .env(CHILD_ENV, arg)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn child peer");
    let child = ChildGuard(child);
    let t = &mut swarm.ts[0];
    wait_until(t, "the child to join", |t| t.peers_alive() == [7]);
    let stopped = std::process::Command::new("kill")
        .args(["-STOP", &child.0.id().to_string()])
        .status()
        .expect("kill -STOP");
    assert!(stopped.success());
    let frozen = Instant::now();
    wait_until(t, "the frozen child to be left", |t| {
        t.peers_alive().is_empty()
    });
    println!(
        "frozen peer reported left {:?} after SIGSTOP (lease 1 s)",
        frozen.elapsed()
    );
    assert_eq!(
        t.peer_events(),
        vec![PeerEvent::Joined(7), PeerEvent::Left(7)]
    );
    drop(child);
}
