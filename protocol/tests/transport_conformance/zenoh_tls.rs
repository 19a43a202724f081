//! zenoh TLS with a certificate per member: who is refused, and how the refusal is seen.
//! (The frames a TLS swarm exchanges are checked by the conformance checks, `zenoh_tls`.)
//!
//! Each refusal is asserted by its reason, as counted in the process's
//! [`RefusalLog`] (what a rover writes to its trial folder), not by "it failed to connect":
//!
//! * **A client without a certificate, one from another CA, an expired one.** The intruder
//!   is a zenoh session that tries once (`connect/timeout_ms` 0, `exit_on_failure`) to dial
//!   member 0 only. Member 0's listener refuses it and counts `tls-incoming` with the reason
//!   (`no-certificate`, `unknown-issuer`, `expired`); the intruder's own dial is counted as
//!   `tls-outgoing` against the endpoint. The control is the same session with a valid
//!   certificate of the same member id: it opens, and the member sees it alive.
//! * **A rover checking a server's certificate.** A genuine member dials a listener whose
//!   certificate is from another CA, then one from the swarm CA that names another host:
//!   refused as `unknown-issuer`, then `name-mismatch`, counted against the endpoint.
//! * **Publishing on another member's key, faking another's presence.** A rogue session
//!   with member 1's valid certificate (its own access control switched off, as an attacker
//!   would) publishes on member 2's and member 0's keys and declares member 2's liveliness
//!   token, then one frame on its own key. zenoh delivers one sender's frames of one priority
//!   in order over a link, so when the last frame has arrived the earlier ones have been
//!   handled: exactly one delivery, no member 2 alive, and each attack counted as an
//!   `access-denied` refusal against the rogue's zenoh id. The control is the same rogue on
//!   a plain-TCP swarm (no access control): there its attacks are delivered.
//!
//! The TLS refusal tests hold [`serial`] while they run: the listener side cannot tell who
//! it refused (zenoh does not report the address), so its counts are compared before and
//! after one attempt, with no other attempt in between.

use std::time::{Duration, Instant};

use std::sync::{Mutex, MutexGuard, Once};

use swarmrank_protocol::transport::memory::LinkRole;
use swarmrank_protocol::transport::zenoh::certs::{SwarmCa, Validity, tls_pair_for};
use swarmrank_protocol::transport::zenoh::inbox::FLAG_WAKE;
use swarmrank_protocol::transport::zenoh::refusals::{
    AclMessage, Flow, Refusal, RefusalLayer, RefusalLog, TlsReason, UNKNOWN_PEER,
};
use swarmrank_protocol::transport::zenoh::{ZenohConfig, ZenohEndpoint, ZenohTls};
use swarmrank_protocol::transport::{LinkId, Transport};
use zenoh::Wait;

use super::checks::{DEADLINE, Spec, collect};
use super::fabrics::{SwarmCerts, Zenoh, ZenohSwarm};
use super::zenoh_only::wait_until;

/// The process's refusal log, with the [`RefusalLayer`] installed once (as a rover's agent
/// installs it).
fn refusals() -> &'static RefusalLog {
    static INIT: Once = Once::new();
    INIT.call_once(|| {
        use tracing_subscriber::prelude::*;
        let layer = RefusalLayer.with_filter(tracing_subscriber::filter::filter_fn(|m| {
            RefusalLayer::wants(m.target(), m.level())
        }));
        // Should another test have installed one, the counts below stay 0 and say so.
        let _ = tracing_subscriber::registry().with(layer).try_init();
    });
    RefusalLog::global()
}

/// One TLS refusal test at a time (see the module docs).
fn serial() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|p| p.into_inner())
}

/// A zenoh session for `cfg` that tries each endpoint once and fails instead of retrying.
fn open_or_refused(cfg: &ZenohConfig) -> Result<zenoh::Session, String> {
    open_raw(cfg.to_zenoh().expect("config"))
}

fn open_raw(mut c: zenoh::Config) -> Result<zenoh::Session, String> {
    for (k, v) in [
        ("connect/timeout_ms", "0"),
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

/// Member `member`'s config with `tls`, dialling member 0 only.
fn intruder(swarm: &ZenohSwarm, member: u16, tls: ZenohTls) -> ZenohConfig {
    let mut c = ZenohConfig::new(member, swarm.prefix.clone());
    c.connect = vec![swarm.endpoints()[0].clone()];
    c.tls = Some(tls);
    c
}

fn certs(swarm: &ZenohSwarm) -> &SwarmCerts {
    swarm.certs.as_ref().expect("a TLS swarm")
}

/// What one refused attempt added: (listener's `tls-incoming`, dialler's `tls-outgoing`
/// against `endpoint`) counts of `reason`.
fn counted(
    attempt: impl FnOnce() -> Result<zenoh::Session, String>,
    endpoint: &str,
    reason: TlsReason,
) -> (u64, u64) {
    let log = refusals();
    let incoming = Refusal::TlsIncoming(reason);
    let outgoing = Refusal::TlsOutgoing(reason);
    let before = (
        log.count(incoming, UNKNOWN_PEER),
        log.count(outgoing, endpoint),
    );
    if let Ok(s) = attempt() {
        let _ = s.close().wait();
        panic!("the {reason:?} attempt was let in");
    }
    // The listener's refusal is logged on its own thread: wait for it a moment.
    let start = Instant::now();
    while log.count(incoming, UNKNOWN_PEER) == before.0 && start.elapsed() < DEADLINE {
        std::thread::sleep(Duration::from_millis(20));
    }
    (
        log.count(incoming, UNKNOWN_PEER) - before.0,
        log.count(outgoing, endpoint) - before.1,
    )
}

#[test]
fn a_client_without_a_certificate_is_refused_for_want_of_one() {
    let _one = serial();
    let swarm = tls_swarm();
    let k = certs(&swarm);
    let ca = k.pair(2, Validity::Days(1)).ca;
    let endpoint = swarm.endpoints()[0].clone();
    // TLS trusting the swarm CA, but presenting nothing.
    let mut c = zenoh::Config::default();
    for (key, value) in [
        ("mode", "\"peer\"".to_string()),
        ("connect/endpoints", format!("[\"{endpoint}\"]")),
        ("scouting/multicast/enabled", "false".into()),
        (
            "transport/link/tls/root_ca_certificate",
            format!("\"{}\"", ca.display()),
        ),
        ("transport/link/tls/enable_mtls", "false".into()),
    ] {
        c.insert_json5(key, &value).expect("intruder config");
    }
    let (incoming, _) = counted(|| open_raw(c), &endpoint, TlsReason::NoCertificate);
    assert_eq!(
        incoming, 1,
        "member 0 counts one refusal for want of a certificate"
    );
}

#[test]
fn another_ca_and_an_expired_certificate_are_refused_for_that_reason_and_counted() {
    let _one = serial();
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
    // The load checks refuse both, naming the reason; the handshakes below bypass them.
    let why = foreign
        .check(2)
        .expect_err("a foreign certificate loads")
        .to_string();
    assert!(why.contains("not signed by the swarm CA"), "{why}");
    let expired = k.pair(2, Validity::Expired);
    let why = expired
        .check(2)
        .expect_err("an expired one loads")
        .to_string();
    assert!(why.contains("expired"), "{why}");
    let valid = k.pair(2, Validity::Days(1));
    let endpoint = swarm.endpoints()[0].clone();

    let foreign_cfg = intruder(&swarm, 2, foreign);
    let (incoming, outgoing) = counted(
        || open_or_refused(&foreign_cfg),
        &endpoint,
        TlsReason::UnknownIssuer,
    );
    assert_eq!(incoming, 1, "member 0 refuses another CA's certificate");
    assert!(outgoing <= 1, "the dialler counts at most its one attempt");
    let expired_cfg = intruder(&swarm, 2, expired);
    let (incoming, _) = counted(
        || open_or_refused(&expired_cfg),
        &endpoint,
        TlsReason::Expired,
    );
    assert_eq!(incoming, 1, "member 0 refuses an expired certificate");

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

/// A listener for member `member` presenting `tls` on a free loopback port; its endpoint.
fn listener(prefix: &str, member: u16, tls: ZenohTls) -> (zenoh::Session, String) {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("free port")
        .port();
    let endpoint = format!("tls/127.0.0.1:{port}");
    let mut c = ZenohConfig::new(member, prefix);
    c.listen = vec![endpoint.clone()];
    c.tls = Some(tls);
    let s = zenoh::open(c.to_zenoh().expect("config"))
        .wait()
        .expect("listener");
    (s, endpoint)
}

#[test]
fn a_rover_refuses_a_server_of_another_ca_or_for_another_host() {
    let _one = serial();
    let swarm = tls_swarm();
    let k = certs(&swarm);
    let dialler = |endpoint: &str| {
        let mut c = ZenohConfig::new(1, swarm.prefix.clone());
        c.connect = vec![endpoint.to_string()];
        c.tls = Some(k.pair(1, Validity::Days(1)));
        c
    };
    let log = refusals();

    // A server with another CA's certificate for member 2 (and for 127.0.0.1).
    let foreign_ca = SwarmCa::generate("another swarm", 1).expect("CA");
    let mut foreign = swarmrank_protocol::transport::zenoh::certs::tls_pair(
        &k.dir.path().join("server-foreign"),
        &foreign_ca,
        2,
        &k.members,
        Validity::Days(1),
    )
    .expect("foreign server");
    foreign.ca = k.pair(2, Validity::Days(1)).ca;
    let (server, endpoint) = listener(&swarm.prefix, 2, foreign);
    let refused = Refusal::TlsOutgoing(TlsReason::UnknownIssuer);
    let before = log.count(refused, &endpoint);
    assert!(
        open_or_refused(&dialler(&endpoint)).is_err(),
        "a foreign server is trusted"
    );
    assert_eq!(log.count(refused, &endpoint) - before, 1);
    let _ = server.close().wait();

    // A swarm certificate, but for another host than the one dialled.
    let elsewhere = tls_pair_for(
        &k.dir.path().join("server-elsewhere"),
        &k.ca,
        2,
        &k.members,
        Validity::Days(1),
        &["10.77.0.3".to_string()],
    )
    .expect("server for another host");
    let (server, endpoint) = listener(&swarm.prefix, 2, elsewhere);
    let refused = Refusal::TlsOutgoing(TlsReason::NameMismatch);
    let before = log.count(refused, &endpoint);
    assert!(
        open_or_refused(&dialler(&endpoint)).is_err(),
        "a misnamed server is trusted"
    );
    assert_eq!(log.count(refused, &endpoint) - before, 1);
    let _ = server.close().wait();
}

/// A frame as the transport sends it: the wake flag, then the payload.
fn frame(payload: &[u8]) -> Vec<u8> {
    [&[FLAG_WAKE][..], payload].concat()
}

/// Runs `attacks` (frames on `<bus>/<member>`), member 2's liveliness token and a fence
/// frame on `<bus>/1` from a rogue session holding member 1's certificate (if any), and
/// returns what member 0 received and the rogue's zenoh id.
fn rogue_publishes(swarm: &mut ZenohSwarm, attacks: &[(u16, &[u8])]) -> (Vec<Vec<u8>>, String) {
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
    let fake = rogue
        .liveliness()
        .declare_token(format!("{}/alive/2", swarm.prefix))
        .wait()
        .expect("fake token");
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
    let zid = rogue.zid().to_string();
    drop((alive, fake));
    let _ = rogue.close().wait();
    (got, zid)
}

const ATTACKS: [(u16, &[u8]); 3] = [
    (2, b"as member 2" as &[u8]),
    (0, b"as member 0" as &[u8]),
    (2, b"again 2" as &[u8]),
];

#[test]
fn publishing_on_another_members_key_and_faking_its_presence_are_refused_and_counted() {
    let log = refusals();
    let mut swarm = tls_swarm();
    // The genuine member 1 still gets through.
    swarm.ts[1].send(LinkId(0), b"genuine", true).expect("send");
    assert_eq!(
        collect(&mut swarm.ts[0], 1),
        vec![(LinkId(0), b"genuine".to_vec())]
    );
    let (got, zid) = rogue_publishes(&mut swarm, &ATTACKS);
    assert_eq!(got, vec![b"fence".to_vec()]);
    // Delivered: the genuine frame and the rogue's fence; the rogue sent its attacks and
    // the fence, so what it lost is what the ACL refused.
    let delivered = swarm.ts[0].counters().delivered;
    assert_eq!(delivered, 2);
    let refused = (ATTACKS.len() as u64 + 1) - (delivered - 1);
    assert_eq!(refused, 3);
    // Member 0 counted each refused put, and the faked token, against the rogue (member 1
    // refuses them too: it shares member 0's view of the rogue).
    let peer = format!("zid {zid}");
    let puts = log.count(Refusal::AccessDenied(AclMessage::Put, Flow::Ingress), &peer);
    let tokens = log.count(
        Refusal::AccessDenied(AclMessage::LivelinessToken, Flow::Ingress),
        &peer,
    );
    assert_eq!(
        puts % 3,
        0,
        "{puts} puts refused: 3 per member the rogue reached"
    );
    assert!(puts >= 3, "member 0 counted {puts} of the 3 refused puts");
    assert!(tokens >= 1, "the faked presence was not counted");
    assert_eq!(swarm.ts[0].peers_alive(), vec![1], "member 2 faked alive");
}

/// The control: without TLS there is no access control, and the same attacks arrive.
#[test]
fn without_tls_the_same_attacks_are_delivered() {
    let rx: Spec = &[("bus", LinkRole::Receive)];
    let tx: Spec = &[("bus", LinkRole::Send)];
    let mut swarm = Zenoh::default().build(&[rx, tx]);
    let (got, _) = rogue_publishes(&mut swarm, &ATTACKS);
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
