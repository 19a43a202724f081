use super::*;
use swarmrank_agent::wire::{GbpItem, Header, PROTOCOL_VERSION, Payload, WireEntry};

const RUN: u64 = 0x5eed;

fn key(m: u16) -> SigningKey {
    SigningKey::from_seed(&[m as u8 + 1; 32])
}

fn keys(members: &[u16]) -> PublicKeys {
    let mut k = PublicKeys::default();
    for &m in members {
        k.insert(m, key(m).public());
    }
    k
}

fn robot(m: u16) -> Provenance {
    Provenance::new(m, RUN, key(m), keys(&[0, 1, 2]))
}

fn entry(robot: u16, node: u16, count: u32) -> WireEntry {
    WireEntry {
        robot,
        node,
        count,
        prec_sum: 0.25 * f64::from(count),
        weighted_sum: -15.0 * f64::from(count),
        sq_sum: 900.0 * f64::from(count),
        pose_var_sum: 0.0,
        stamp: u64::from(count),
    }
}

fn envelope(sender: u16, payload: Payload) -> Envelope {
    Envelope {
        header: Header {
            version: PROTOCOL_VERSION,
            run_id: RUN,
            sender,
            seq: 3,
            step: 40,
        },
        payload,
    }
}

fn stats(sender: u16, entries: Vec<WireEntry>) -> Envelope {
    envelope(sender, Payload::Stats { entries })
}

fn seal(p: &mut Provenance, env: &Envelope) -> Vec<u8> {
    p.seal(env, &encode(env).unwrap())
}

fn delivered(p: &mut Provenance, frame: &[u8]) -> Option<Envelope> {
    p.open(frame).map(|b| decode(&b, RUN).unwrap())
}

fn refusals(p: &Provenance) -> Vec<(u16, Reason, u64)> {
    p.counts().iter().map(|(&(s, r), &n)| (s, r, n)).collect()
}

/// Robot 0's entry reaches robot 1, which relays it (with its own) to robot 2: accepted
/// unchanged, the author's signature carried, nothing refused.
#[test]
fn an_untampered_relayed_entry_is_accepted() {
    let (mut a, mut b, mut c) = (robot(0), robot(1), robot(2));
    let first = stats(0, vec![entry(0, 5, 2)]);
    assert_eq!(delivered(&mut b, &seal(&mut a, &first)), Some(first));
    let relay = stats(1, vec![entry(1, 7, 1), entry(0, 5, 2)]);
    let frame = seal(&mut b, &relay);
    assert_eq!(b.withheld(), 0);
    assert_eq!(delivered(&mut c, &frame), Some(relay.clone()));
    assert!(c.counts().is_empty());
    // Sent again (anti-entropy): nothing is verified twice but the message itself.
    let before = c.verified();
    assert_eq!(delivered(&mut c, &frame), Some(relay));
    assert_eq!(c.verified(), before + 1);
}

/// Robot 1 alters robot 0's entry: re-signed with its own key, or sent with robot 0's
/// signature of the original, the entry is refused and counted against robot 1, and robot
/// 1's own entry still gets through.
#[test]
fn a_forged_relayed_entry_is_refused_and_counted() {
    let (mut a, mut b, mut c) = (robot(0), robot(1), robot(2));
    let genuine = entry(0, 5, 2);
    let original = seal(&mut a, &stats(0, vec![genuine]));
    delivered(&mut b, &original).unwrap();
    let mut forged = genuine;
    forged.weighted_sum += 30.0;
    let relay = stats(1, vec![entry(1, 7, 1), forged]);
    // An honest relay never sends what it holds no author's signature for.
    let withheld = seal(&mut b, &relay);
    assert_eq!(b.withheld(), 1);
    assert_eq!(
        delivered(&mut c, &withheld),
        Some(stats(1, vec![entry(1, 7, 1)]))
    );
    // Re-signed by robot 1 as if it were robot 0's.
    let mut impostor = Provenance::new(0, RUN, key(1), keys(&[0, 1, 2]));
    let resigned = seal(&mut impostor, &stats(1, vec![forged]));
    assert_eq!(delivered(&mut c, &resigned), Some(stats(1, vec![])));
    // The original signature on the altered entry.
    let parsed: SignedFrame<'_> = postcard::from_bytes(&original).unwrap();
    let body = encode(&relay).unwrap();
    let own = key(1).sign(&claims(&relay)[0].bytes);
    let message = key(1).sign(&message_bytes(&body));
    let kept = postcard::to_allocvec(&SignedFrame {
        envelope: Bytes(&body),
        signature: Bytes(&message),
        claims: vec![Bytes(&own), parsed.claims[0]],
    })
    .unwrap();
    assert_eq!(
        delivered(&mut c, &kept),
        Some(stats(1, vec![entry(1, 7, 1)]))
    );
    assert_eq!(refusals(&c), vec![(1, Reason::BadSignature, 2)]);
}

/// A member cannot send under another's id, alter a message on the way, leave out a
/// claim's signature, or vouch for an author nobody knows.
#[test]
fn whole_messages_and_claims_are_refused_by_reason() {
    let (mut b, mut c) = (robot(1), robot(2));
    // Robot 1 speaking as robot 0: its key does not verify as robot 0's.
    let as_zero = stats(0, vec![entry(0, 5, 2)]);
    let mut impostor = Provenance::new(0, RUN, key(1), keys(&[0, 1, 2]));
    assert_eq!(delivered(&mut c, &seal(&mut impostor, &as_zero)), None);
    // A bit flipped in the message on the way.
    let mut frame = seal(&mut b, &stats(1, vec![entry(1, 7, 1)]));
    frame[15] ^= 1; // inside the entry's precision sum
    assert_eq!(delivered(&mut c, &frame), None);
    // Not a signed frame (e.g. sealed with the shared swarm key only).
    assert_eq!(c.open(&[0xff; 3]), None);
    // A sender, and an author, outside the public keys.
    let mut stranger = Provenance::new(9, RUN, key(9), keys(&[9]));
    assert_eq!(
        delivered(&mut c, &seal(&mut stranger, &stats(9, vec![]))),
        None
    );
    let mut vouching = Provenance::new(1, RUN, key(1), keys(&[1, 9]));
    delivered(
        &mut vouching,
        &seal(&mut stranger, &stats(9, vec![entry(9, 1, 1)])),
    )
    .unwrap();
    let unknown = stats(1, vec![entry(9, 1, 1)]);
    assert_eq!(
        delivered(&mut c, &seal(&mut vouching, &unknown)),
        Some(stats(1, vec![]))
    );
    // A claim without its signature.
    let env = stats(1, vec![entry(1, 7, 1)]);
    let body = encode(&env).unwrap();
    let message = key(1).sign(&message_bytes(&body));
    let bare = postcard::to_allocvec(&SignedFrame {
        envelope: Bytes(&body),
        signature: Bytes(&message),
        claims: vec![],
    })
    .unwrap();
    assert_eq!(delivered(&mut c, &bare), Some(stats(1, vec![])));
    assert_eq!(
        refusals(&c),
        vec![
            (0, Reason::BadMessageSignature, 1),
            (1, Reason::BadMessageSignature, 1),
            (1, Reason::UnknownAuthor, 1),
            (1, Reason::MissingSignature, 1),
            (9, Reason::UnknownSender, 1),
            (u16::MAX, Reason::Malformed, 1),
        ]
    );
}

fn belief(owner: u16, eta: f64) -> GbpItem {
    GbpItem::Belief {
        node: 4,
        owner,
        step: 40,
        seq: 3,
        eta,
        lam: 2.0,
        simple: Some([-60.0, 4.0]),
        weighted: None,
    }
}

/// Mode gbp: a measurement sent as `Unary` and carried as `Factor`, a carried belief and a
/// relayed heartbeat pass with their authors' signatures; an altered belief does not.
#[test]
fn gbp_factors_and_beliefs_carry_their_authors_signatures() {
    let (mut a, mut b, mut c) = (robot(0), robot(1), robot(2));
    let own = envelope(
        0,
        Payload::Gbp {
            hello: false,
            items: vec![
                GbpItem::Unary {
                    node: 4,
                    count: 3,
                    prec: 0.75,
                    sum: -45.0,
                },
                belief(0, 1.5),
            ],
        },
    );
    assert_eq!(delivered(&mut b, &seal(&mut a, &own)), Some(own));
    let carried = vec![
        GbpItem::Factor {
            robot: 0,
            node: 4,
            count: 3,
            prec: 0.75,
            sum: -45.0,
        },
        GbpItem::Heartbeat { robot: 0, step: 40 },
        belief(0, 1.5),
        belief(0, 2.5),
    ];
    let relay = envelope(
        1,
        Payload::Gbp {
            hello: false,
            items: carried.clone(),
        },
    );
    let mut impostor = Provenance::new(0, RUN, key(1), keys(&[0, 1, 2]));
    let honest = seal(&mut b, &relay);
    assert_eq!(
        b.withheld(),
        1,
        "the altered belief was never signed by robot 0"
    );
    let accepted = envelope(
        1,
        Payload::Gbp {
            hello: false,
            items: carried[..3].to_vec(),
        },
    );
    assert_eq!(delivered(&mut c, &honest), Some(accepted));
    // Re-signed by robot 1: every one of robot 0's claims refused, its heartbeat too.
    let forged = delivered(&mut c, &seal(&mut impostor, &relay)).unwrap();
    assert_eq!(
        forged.payload,
        Payload::Gbp {
            hello: false,
            items: vec![],
        }
    );
    // (The impostor, signing as robot 0, holds no signature of robot 1's own presence.)
    assert_eq!(
        refusals(&c),
        vec![
            (1, Reason::MissingSignature, 1),
            (1, Reason::BadSignature, 4)
        ]
    );
}

fn gbp_at(sender: u16, step: u64, items: Vec<GbpItem>) -> Envelope {
    let mut env = envelope(
        sender,
        Payload::Gbp {
            hello: false,
            items,
        },
    );
    env.header.step = step;
    env
}

/// A frame of `env` signed by its sender's key, with `claims` as the claims' signatures.
fn frame_with(env: &Envelope, claims: &[Signature]) -> Vec<u8> {
    let body = encode(env).unwrap();
    let message = key(env.header.sender).sign(&message_bytes(&body));
    postcard::to_allocvec(&SignedFrame {
        envelope: Bytes(&body),
        signature: Bytes(&message),
        claims: claims.iter().map(|s| Bytes(&s[..])).collect(),
    })
    .unwrap()
}

/// Presence: robot 2's own heartbeat (its message at step 40) reaches robot 1, which relays
/// it to robot 0 with robot 2's signature: accepted. Then robot 2 dies, and robot 1 tries to
/// keep it looking alive with fresher heartbeats: withheld by an honest relay, and refused
/// and counted against robot 1 when signed with its own key as robot 2's, sent with robot
/// 2's old signature, or sent with none; robot 1's own presence stays valid throughout.
#[test]
fn faked_presence_is_refused_and_counted() {
    let (mut a, mut b, mut c) = (robot(0), robot(1), robot(2));
    let heartbeat = |step| GbpItem::Heartbeat { robot: 2, step };
    let own = gbp_at(2, 40, vec![]);
    assert_eq!(delivered(&mut b, &seal(&mut c, &own)), Some(own));
    let relay = gbp_at(1, 41, vec![heartbeat(40)]);
    assert_eq!(delivered(&mut a, &seal(&mut b, &relay)), Some(relay));
    assert!(a.counts().is_empty());

    let fake = gbp_at(1, 500, vec![heartbeat(499)]);
    let honest = seal(&mut b, &fake);
    assert_eq!(b.withheld(), 1, "robot 2 never signed step 499");
    assert_eq!(delivered(&mut a, &honest), Some(gbp_at(1, 500, vec![])));

    let found = claims(&fake);
    let presence_1 = key(1).sign(&found[1].bytes);
    let old = {
        let frame = seal(&mut c, &gbp_at(2, 40, vec![]));
        let parsed: SignedFrame<'_> = postcard::from_bytes(&frame).unwrap();
        let mut s = [0u8; SIGNATURE_BYTES];
        s.copy_from_slice(parsed.claims[0].0);
        s
    };
    for sig in [key(1).sign(&found[0].bytes), old] {
        let forged = frame_with(&fake, &[sig, presence_1]);
        assert_eq!(delivered(&mut a, &forged), Some(gbp_at(1, 500, vec![])));
    }
    // No signature for the heartbeat: the list is one short, so robot 1's presence is read
    // as the heartbeat's (refused) and its own presence has none.
    let bare = frame_with(&fake, &[presence_1]);
    assert_eq!(delivered(&mut a, &bare), Some(gbp_at(1, 500, vec![])));
    assert_eq!(
        refusals(&a),
        vec![
            (1, Reason::MissingSignature, 1),
            (1, Reason::BadSignature, 3),
        ]
    );
}

/// A claim signed in one run verifies in no other, and frames stay within the bound the
/// zenoh links are opened with.
#[test]
fn claims_are_bound_to_their_run_and_frames_to_their_bound() {
    let mut a = robot(0);
    let mut other_run = Provenance::new(1, RUN + 1, key(1), keys(&[0, 1]));
    let mut env = stats(0, vec![entry(0, 5, 2)]);
    let frame = seal(&mut a, &env);
    env.header.run_id = RUN + 1;
    let parsed: SignedFrame<'_> = postcard::from_bytes(&frame).unwrap();
    assert_ne!(claims(&env)[0].bytes, {
        let mut e = env.clone();
        e.header.run_id = RUN;
        claims(&e)[0].bytes.clone()
    });
    assert!(!verify(
        &key(0).public(),
        &claims(&env)[0].bytes,
        parsed.claims[0].0
    ));
    // From another run the message does not decode: handed on for the agent to count.
    assert!(other_run.open(&frame).is_some());
    let full = envelope(
        0,
        Payload::Gbp {
            hello: true,
            items: vec![
                GbpItem::Unary {
                    node: u16::MAX,
                    count: u32::MAX,
                    prec: f64::MAX,
                    sum: f64::MIN,
                };
                swarmrank_agent::wire::GBP_ITEMS_PER_MESSAGE
            ],
        },
    );
    let big = seal(&mut a, &full);
    assert!(big.len() <= MAX_SIGNED_FRAME, "{} bytes", big.len());
}
