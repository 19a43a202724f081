//! Provenance of relayed data between rovers: three members on zenoh TLS, all holding the
//! swarm CA's certificates *and* the shared swarm key, each with its own signing key.
//! Member 0 sends its statistics entry; member 1 relays it to member 2, once untampered and
//! once altered and re-signed with its own key (all a member can do without member 0's
//! key). Member 2 accepts the genuine relay as sent, takes the forged entry out of the
//! other message, keeps member 1's own entry there, and counts the refusal against member 1
//! with its reason in the process's refusal log (what a rover writes to `refusals.csv`).
//! Faked presence the same way: member 2 relays member 1's genuine heartbeat, then, with
//! member 1 stopped, fresher ones signed with its own key; member 0 accepts the first and
//! drops and counts the others.

use swarmrank_agent::wire::{
    Envelope, GbpItem, Header, PROTOCOL_VERSION, Payload, WireEntry, decode, encode,
};
use swarmrank_protocol::provenance::{Provenance, PublicKeys, Reason, SigningKey};
use swarmrank_protocol::transport::auth::SwarmKey;
use swarmrank_protocol::transport::memory::LinkRole;
use swarmrank_protocol::transport::zenoh::refusals::{Refusal, RefusalLog};
use swarmrank_protocol::transport::{LinkId, Transport};

use super::checks::{Spec, collect};
use super::fabrics::Zenoh;

const RUN: u64 = 0x7e57;

fn key(m: u16) -> SigningKey {
    SigningKey::from_seed(&[0x40 + m as u8; 32])
}

fn provenance(me: u16, signer: u16) -> Provenance {
    let mut keys = PublicKeys::default();
    for m in 0..3 {
        keys.insert(m, key(m).public());
    }
    Provenance::new(me, RUN, key(signer), keys)
}

fn entry(robot: u16, node: u16, count: u32) -> WireEntry {
    WireEntry {
        robot,
        node,
        count,
        prec_sum: 0.25 * f64::from(count),
        weighted_sum: -60.0 * f64::from(count),
        sq_sum: 3600.0 * f64::from(count),
        pose_var_sum: 0.0,
        stamp: u64::from(count),
    }
}

fn stats(sender: u16, seq: u64, entries: Vec<WireEntry>) -> Envelope {
    Envelope {
        header: Header {
            version: PROTOCOL_VERSION,
            run_id: RUN,
            sender,
            seq,
            step: 10 + seq,
        },
        payload: Payload::Stats { entries },
    }
}

fn send(
    t: &mut dyn Transport<Error = swarmrank_protocol::transport::zenoh::ZenohError>,
    p: &mut Provenance,
    env: &Envelope,
) {
    let frame = p.seal(env, &encode(env).unwrap());
    t.send(LinkId(0), &frame, true).expect("send");
}

#[test]
fn a_forged_relayed_entry_is_refused_and_counted_an_untampered_one_accepted() {
    let fabric = Zenoh {
        key: Some(SwarmKey::from_bytes([0x5a; 32])),
        tls_members: Some(3),
        ..Zenoh::default()
    };
    let both: Spec = &[("gbp", LinkRole::Both)];
    let mut swarm = fabric.build(&[both, both, both]);
    let (mut p0, mut p1, mut p2) = (provenance(0, 0), provenance(1, 1), provenance(2, 2));
    // Member 1 with only its own key, signing member 0's entry as if it were member 0.
    let mut forger = provenance(0, 1);
    let genuine = entry(0, 13, 4);
    let mut altered = genuine;
    altered.weighted_sum = -40.0 * 4.0;

    let original = stats(0, 0, vec![genuine]);
    send(&mut swarm.ts[0], &mut p0, &original);
    let at_1 = collect(&mut swarm.ts[1], 1);
    let opened = p1.open(&at_1[0].1).expect("member 0's message");
    assert_eq!(decode(&opened, RUN).unwrap(), original);

    let relay = stats(1, 0, vec![entry(1, 2, 1), genuine]);
    let honest = p1.seal(&relay, &encode(&relay).unwrap());
    swarm.ts[1].send(LinkId(0), &honest, true).expect("send");
    // The forger holds member 1's genuine signature of its own entry (as member 1 does).
    forger.open(&honest).expect("member 1's relay");
    send(
        &mut swarm.ts[1],
        &mut forger,
        &stats(1, 1, vec![entry(1, 2, 1), altered]),
    );

    let before = RefusalLog::global().count(Refusal::Provenance(Reason::BadSignature), "member-1");
    let at_2 = collect(&mut swarm.ts[2], 3);
    let delivered: Vec<Envelope> = at_2
        .iter()
        .map(|(_, f)| decode(&p2.open(f).expect("not refused whole"), RUN).unwrap())
        .collect();
    let from_1: Vec<&Envelope> = delivered.iter().filter(|e| e.header.sender == 1).collect();
    assert!(delivered.contains(&original));
    assert_eq!(
        from_1[0], &relay,
        "the untampered relay is delivered as sent"
    );
    assert_eq!(
        from_1[1],
        &stats(1, 1, vec![entry(1, 2, 1)]),
        "the forged entry is taken out, the sender's own kept"
    );
    let counts: Vec<_> = p2.counts().iter().map(|(&k, &n)| (k, n)).collect();
    assert_eq!(counts, vec![((1, Reason::BadSignature), 1)]);
    assert_eq!(
        RefusalLog::global().count(Refusal::Provenance(Reason::BadSignature), "member-1") - before,
        1
    );
    let (kind, reason) = Refusal::Provenance(Reason::BadSignature).names();
    assert_eq!((kind, reason.as_str()), ("provenance", "bad-signature"));
}

fn gbp(sender: u16, seq: u64, step: u64, items: Vec<GbpItem>) -> Envelope {
    Envelope {
        header: Header {
            version: PROTOCOL_VERSION,
            run_id: RUN,
            sender,
            seq,
            step,
        },
        payload: Payload::Gbp {
            hello: false,
            items,
        },
    }
}

#[test]
fn a_faked_relayed_heartbeat_is_refused_and_counted() {
    let fabric = Zenoh {
        key: Some(SwarmKey::from_bytes([0x5b; 32])),
        tls_members: Some(3),
        ..Zenoh::default()
    };
    let both: Spec = &[("gbp", LinkRole::Both)];
    let mut swarm = fabric.build(&[both, both, both]);
    let (mut p0, mut p1, mut p2) = (provenance(0, 0), provenance(1, 1), provenance(2, 2));
    // Member 2 signing as if it were member 1 (all it can do without member 1's key); the
    // refusals are counted against member 2, so the entry test's count of member 1 is its own.
    let mut forger = provenance(1, 2);
    let heartbeat = |step| GbpItem::Heartbeat { robot: 1, step };

    // Member 1 speaks at step 30 (its presence signed with the message), then stops.
    send(&mut swarm.ts[1], &mut p1, &gbp(1, 0, 30, vec![]));
    let at_2 = collect(&mut swarm.ts[2], 1);
    p2.open(&at_2[0].1).expect("member 1's message");
    drop(collect(&mut swarm.ts[0], 1));
    let genuine = gbp(2, 0, 31, vec![heartbeat(30)]);
    send(&mut swarm.ts[2], &mut p2, &genuine);
    // Fresher heartbeats of the stopped member.
    for (seq, step) in [(1, 400), (2, 800)] {
        // The forger holds member 2's genuine signature of its own presence at this step
        // (as member 2 does), so only the heartbeat is forged.
        let own = gbp(2, seq, step + 1, vec![]);
        forger
            .open(&p2.seal(&own, &encode(&own).unwrap()))
            .expect("member 2's own");
        send(
            &mut swarm.ts[2],
            &mut forger,
            &gbp(2, seq, step + 1, vec![heartbeat(step)]),
        );
    }
    let counted =
        || RefusalLog::global().count(Refusal::Provenance(Reason::BadSignature), "member-2");
    let before = counted();
    let at_0 = collect(&mut swarm.ts[0], 3);
    let delivered: Vec<Envelope> = at_0
        .iter()
        .map(|(_, f)| decode(&p0.open(f).expect("not refused whole"), RUN).unwrap())
        .collect();
    assert_eq!(
        delivered[0], genuine,
        "the genuine heartbeat is relayed as sent"
    );
    for (d, (seq, step)) in delivered[1..].iter().zip([(1, 400), (2, 800)]) {
        assert_eq!(
            d,
            &gbp(2, seq, step + 1, vec![]),
            "the faked heartbeat is dropped"
        );
    }
    let counts: Vec<_> = p0.counts().iter().map(|(&k, &n)| (k, n)).collect();
    assert_eq!(counts, vec![((2, Reason::BadSignature), 2)]);
    assert_eq!(counted() - before, 2);
}
