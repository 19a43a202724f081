//! zenoh TLS with a certificate per member: who is refused, and how the refusal is seen.
//! (The frames a TLS swarm exchanges are checked by the conformance checks, `zenoh_tls`.)
//!
//! How each refusal is observed and counted — honestly, since zenoh reports none of them
//! through its API (it logs ACL denials at `trace` level and counts them only with its
//! `stats` feature, which is not built):
//!
//! * **A certificate from another CA, an expired certificate.** The intruder is a zenoh
//!   session told to give up when it cannot connect (`connect/exit_on_failure`, a 3 s
//!   `connect/timeout_ms`): `zenoh::open` returns an error, and each such error is one
//!   counted refusal. It trusts the swarm CA itself, so the refusal is the listener's (the
//!   member checking the intruder's certificate). The control is the same session with a
//!   valid certificate of the same member id: it opens, and the member sees it alive.
//! * **Publishing on another member's key.** A rogue session with member 1's valid
//!   certificate (its own access control switched off, as an attacker would) publishes on
//!   member 2's and member 0's keys, then one frame on its own key. zenoh delivers one
//!   sender's frames of one priority in order over a link, so when the last frame has
//!   arrived the earlier ones have been handled: the receiver's counters then show exactly
//!   one delivery, so each attack frame is one counted refusal. The control is the same
//!   rogue on a plain-TCP swarm (no access control): there its attacks are delivered.

use std::time::{Duration, Instant};

use swarmrank_protocol::transport::memory::LinkRole;
use swarmrank_protocol::transport::zenoh::certs::{SwarmCa, Validity};
use swarmrank_protocol::transport::zenoh::inbox::FLAG_WAKE;
use swarmrank_protocol::transport::zenoh::{ZenohConfig, ZenohEndpoint, ZenohTls};
use swarmrank_protocol::transport::{LinkId, Transport};
use zenoh::Wait;

use super::checks::{DEADLINE, Spec, collect};
use super::fabrics::{SwarmCerts, Zenoh, ZenohSwarm};
use super::zenoh_only::wait_until;

/// A zenoh session for `cfg` that fails instead of retrying when it cannot connect.
fn open_or_refused(cfg: &ZenohConfig) -> Result<zenoh::Session, String> {
    let mut c = cfg.to_zenoh().expect("config");
    for (k, v) in [
        ("connect/timeout_ms", "3000"),
        ("connect/exit_on_failure", "true"),
    ] {
        c.insert_json5(k, v).expect("connect option");
    }
    zenoh::open(c).wait().map_err(|e| e.to_string())
}

/// A two-member TLS swarm (members 0 and 1 of 0..3): 0 receives `bus`, 1 sends on it.
fn tls_swarm() -> ZenohSwarm {
    let fabric = Zenoh {
        tls_members: Some(3),
        ..Zenoh::default()
    };
    let rx: Spec = &[("bus", LinkRole::Receive)];
    let tx: Spec = &[("bus", LinkRole::Send)];
    fabric.build(&[rx, tx])
}

/// Member `member`'s config with `tls`, connecting to the swarm.
fn intruder(swarm: &ZenohSwarm, member: u16, tls: ZenohTls) -> ZenohConfig {
    let mut c = ZenohConfig::new(member, swarm.prefix.clone());
    c.connect = swarm.endpoints();
    c.tls = Some(tls);
    c
}

fn certs(swarm: &ZenohSwarm) -> &SwarmCerts {
    swarm.certs.as_ref().expect("a TLS swarm")
}

#[test]
fn another_ca_and_an_expired_certificate_are_refused_and_counted() {
    let mut swarm = tls_swarm();
    let k = certs(&swarm);
    // Member 2 with a certificate of another CA (same CN), trusting the swarm CA.
    let foreign_ca = SwarmCa::generate("another swarm", 1).expect("CA");
    let foreign_dir = k.dir.path().join("foreign");
    let mut foreign = swarmrank_protocol::transport::zenoh::certs::tls_pair(
        &foreign_dir,
        &foreign_ca,
        2,
        &k.members,
        Validity::Days(1),
    )
    .expect("foreign pair");
    foreign.ca = k.pair(2, Validity::Days(1)).ca;
    // Member 2 with an expired certificate of the swarm CA; the load check refuses it too.
    let expired = k.pair(2, Validity::Expired);
    assert!(expired.check(2).is_err(), "the load check lets it through");
    let valid = k.pair(2, Validity::Days(1));

    let mut refused = 0;
    for tls in [foreign, expired] {
        match open_or_refused(&intruder(&swarm, 2, tls)) {
            Err(_) => refused += 1,
            Ok(s) => {
                let _ = s.close().wait();
            }
        }
    }
    assert_eq!(refused, 2);

    // Control: the same member id with a valid certificate joins.
    let session = open_or_refused(&intruder(&swarm, 2, valid)).expect("a valid member connects");
    let token = session
        .liveliness()
        .declare_token(format!("{}/alive/2", swarm.prefix))
        .wait()
        .expect("token");
    wait_until(&mut swarm.ts[0], "member 2 alive", |t| {
        t.peers_alive() == [1, 2]
    });
    drop(token);
    let _ = session.close().wait();
}

/// A frame as the transport sends it: the wake flag, then the payload.
fn frame(payload: &[u8]) -> Vec<u8> {
    [&[FLAG_WAKE][..], payload].concat()
}

/// Runs `attacks` (frames on `<bus>/<member>`) and a fence frame on `<bus>/1` from a rogue
/// session holding member 1's certificate (if any), and returns what member 0 received.
fn rogue_publishes(swarm: &mut ZenohSwarm, attacks: &[(u16, &[u8])]) -> Vec<Vec<u8>> {
    let bus = swarm.ts[0].link_key(LinkId(0)).expect("key").to_string();
    let mut cfg = ZenohConfig::new(1, swarm.prefix.clone());
    cfg.connect = swarm.endpoints();
    cfg.tls = swarm.certs.as_ref().map(|k| k.pair(1, Validity::Days(1)));
    let mut c = cfg.to_zenoh().expect("config");
    c.insert_json5("access_control/enabled", "false")
        .expect("no ACL of its own");
    let rogue = zenoh::open(c).wait().expect("rogue session");
    // Seeing member 0's token means knowing its subscribers (it declares them first).
    let alive = rogue
        .liveliness()
        .declare_subscriber(format!("{}/alive/0", swarm.prefix))
        .history(true)
        .wait()
        .expect("liveliness subscriber");
    alive
        .recv_timeout(DEADLINE)
        .expect("liveliness channel")
        .expect("member 0's token");
    for &(member, payload) in attacks {
        rogue
            .put(format!("{bus}/{member}"), frame(payload))
            .wait()
            .expect("attack put");
    }
    rogue
        .put(format!("{bus}/1"), frame(b"fence"))
        .wait()
        .expect("fence put");
    let mut got = Vec::new();
    let start = Instant::now();
    while !got.iter().any(|g: &Vec<u8>| g == b"fence") {
        assert!(start.elapsed() < DEADLINE, "no fence; got {got:?}");
        swarm.ts[0].wait(Duration::from_millis(50)).expect("wait");
        swarm.ts[0]
            .receive(&mut |r| got.push(r.bytes.to_vec()))
            .expect("receive");
    }
    drop(alive);
    let _ = rogue.close().wait();
    got
}

const ATTACKS: [(u16, &[u8]); 3] = [
    (2, b"as member 2" as &[u8]),
    (0, b"as member 0" as &[u8]),
    (2, b"again 2" as &[u8]),
];

#[test]
fn publishing_on_another_members_key_is_refused_by_the_acl_and_counted() {
    let mut swarm = tls_swarm();
    // The genuine member 1 still gets through.
    swarm.ts[1].send(LinkId(0), b"genuine", true).expect("send");
    assert_eq!(
        collect(&mut swarm.ts[0], 1),
        vec![(LinkId(0), b"genuine".to_vec())]
    );
    let got = rogue_publishes(&mut swarm, &ATTACKS);
    assert_eq!(got, vec![b"fence".to_vec()]);
    // Delivered: the genuine frame and the rogue's fence; the rogue sent its attacks and
    // the fence, so what it lost is what the ACL refused.
    let delivered = swarm.ts[0].counters().delivered;
    assert_eq!(delivered, 2);
    let refused = (ATTACKS.len() as u64 + 1) - (delivered - 1);
    assert_eq!(refused, 3);
}

/// The control: without TLS there is no access control, and the same attacks arrive.
#[test]
fn without_tls_the_same_attacks_are_delivered() {
    let rx: Spec = &[("bus", LinkRole::Receive)];
    let tx: Spec = &[("bus", LinkRole::Send)];
    let mut swarm = Zenoh::default().build(&[rx, tx]);
    let got = rogue_publishes(&mut swarm, &ATTACKS);
    let mut want: Vec<Vec<u8>> = ATTACKS.iter().map(|(_, p)| p.to_vec()).collect();
    want.push(b"fence".to_vec());
    assert_eq!(got, want);
}

/// A TLS member refuses a `tcp/` endpoint (a way around the certificates).
#[test]
fn tls_config_refuses_tcp_endpoints() {
    let swarm = tls_swarm();
    let mut c = intruder(&swarm, 2, certs(&swarm).pair(2, Validity::Days(1)));
    c.listen = vec!["tcp/127.0.0.1:1".into()];
    let err = ZenohEndpoint::open(c).expect_err("a tcp endpoint with TLS");
    assert!(err.to_string().contains("must be `tls/host:port`"), "{err}");
}
