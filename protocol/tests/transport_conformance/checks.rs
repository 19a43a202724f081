//! The conformance checks, written once over a [`Fabric`]: what every backend of
//! `swarmrank_protocol::transport::Transport` must do for the agent shell to run on it.
//!
//! Backends deliver asynchronously (zenoh) or synchronously (memory, iceoryx2), so a check
//! that expects frames collects them until they are all there, with a generous deadline
//! that only turns a hang into a failure; nothing asserts on durations.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use swarmrank_agent::wire::MAX_MESSAGE_BYTES;
use swarmrank_protocol::transport::memory::LinkRole;
use swarmrank_protocol::transport::{LinkId, Transport, Wake};

/// The links of one endpoint, attached in this order (so `LinkId(i)` is the i-th).
pub type Spec<'a> = &'a [(&'a str, LinkRole)];

/// An endpoint as the checks see it.
pub type Endpoint<'a, E> = &'a mut dyn Transport<Error = E>;

/// What a check does with the endpoints a fabric built.
pub type Check<'c, E> = dyn FnMut(&mut [Endpoint<'_, E>]) + 'c;

/// Long enough for any loaded machine; reaching it fails the check.
pub const DEADLINE: Duration = Duration::from_secs(30);

/// Builds connected endpoints of one backend.
pub trait Fabric {
    type Error: std::error::Error + Send + Sync + 'static;
    /// Whether an endpoint that sends and receives on a link also receives its own frames.
    const LOOPBACK: bool;
    /// Builds one endpoint per spec, waits until they can all reach each other, runs
    /// `check` on them, then tears everything down.
    fn with_endpoints(&self, specs: &[Spec<'_>], check: &mut Check<'_, Self::Error>);
}

/// One received frame, owned.
pub type Got = (LinkId, Vec<u8>);

/// Drains `t` into `into` once.
pub fn drain<E: std::error::Error + Send + Sync + 'static>(
    t: &mut dyn Transport<Error = E>,
    into: &mut Vec<Got>,
) -> usize {
    t.receive(&mut |r| into.push((r.link, r.bytes.to_vec())))
        .expect("receive")
}

/// Receives until `n` frames arrived (waiting in between), or fails at the deadline.
pub fn collect<E: std::error::Error + Send + Sync + 'static>(
    t: &mut dyn Transport<Error = E>,
    n: usize,
) -> Vec<Got> {
    let start = Instant::now();
    let mut got = Vec::new();
    loop {
        drain(t, &mut got);
        if got.len() >= n {
            return got;
        }
        assert!(
            start.elapsed() < DEADLINE,
            "only {} of {n} frames arrived",
            got.len()
        );
        t.wait(Duration::from_millis(100)).expect("wait");
    }
}

/// Clears stale wake-ups and pending frames (none are expected) of every endpoint; waits
/// only on those that receive (iceoryx2 refuses to wait with nothing to wait on).
fn settle<E: std::error::Error + Send + Sync + 'static>(
    eps: &mut [Endpoint<'_, E>],
    specs: &[Spec<'_>],
) {
    for (t, spec) in eps.iter_mut().zip(specs) {
        let mut junk = Vec::new();
        drain(&mut **t, &mut junk);
        if spec.iter().any(|(_, role)| role.receives()) {
            while t.wait(Duration::ZERO).expect("wait") == Wake::Activity {}
        }
        drain(&mut **t, &mut junk);
        assert!(
            junk.is_empty(),
            "unexpected frames before the check: {junk:?}"
        );
    }
}

/// A frame that says who sent it and its sequence number.
fn tagged(sender: u8, seq: u32, len: usize) -> Vec<u8> {
    let mut b = vec![sender];
    b.extend_from_slice(&seq.to_le_bytes());
    b.resize(len.max(5), sender ^ 0x5a);
    b
}

fn untag(b: &[u8]) -> (u8, u32) {
    (b[0], u32::from_le_bytes([b[1], b[2], b[3], b[4]]))
}

/// Every frame sent on a link reaches every other endpoint on it, per sender in send
/// order; a sender hears itself only on loop-back backends.
pub fn check_broadcast_in_order<F: Fabric>(f: &F) {
    const K: u32 = 40;
    let both: Spec = &[("bus", LinkRole::Both)];
    let recv: Spec = &[("bus", LinkRole::Receive)];
    let specs = [both, both, recv];
    f.with_endpoints(&specs, &mut |eps| {
        settle(eps, &specs);
        // Interleaved sends of the two senders; only each one's last frame wakes.
        for seq in 0..K {
            for s in 0..2u8 {
                eps[usize::from(s)]
                    .send(LinkId(0), &tagged(s, seq, 64), seq + 1 == K)
                    .expect("send");
            }
        }
        for (i, t) in eps.iter_mut().enumerate() {
            let others = if i < 2 { 1 } else { 2 };
            let own = if i < 2 && F::LOOPBACK { K as usize } else { 0 };
            let got = collect(&mut **t, others * K as usize + own);
            let mut per_sender: BTreeMap<u8, Vec<u32>> = BTreeMap::new();
            for (link, bytes) in &got {
                assert_eq!(*link, LinkId(0));
                let (s, seq) = untag(bytes);
                per_sender.entry(s).or_default().push(seq);
            }
            for s in 0..2u8 {
                let seqs = per_sender.remove(&s).unwrap_or_default();
                if usize::from(s) == i && !F::LOOPBACK {
                    assert!(seqs.is_empty(), "endpoint {i} heard itself");
                } else {
                    assert_eq!(
                        seqs,
                        (0..K).collect::<Vec<_>>(),
                        "endpoint {i}, frames of sender {s}"
                    );
                }
            }
            assert!(per_sender.is_empty(), "frames from nowhere: {per_sender:?}");
        }
    });
}

/// A receiver gets the frames of the links it attached, under its own link ids, and none
/// of the others.
pub fn check_link_isolation<F: Fabric>(f: &F) {
    const K: u32 = 10;
    let sender: Spec = &[("a", LinkRole::Send), ("b", LinkRole::Send)];
    let only_a: Spec = &[("unused", LinkRole::Receive), ("a", LinkRole::Receive)];
    let only_b: Spec = &[("b", LinkRole::Receive)];
    let only_c: Spec = &[("c", LinkRole::Receive)];
    let specs = [sender, only_a, only_b, only_c];
    f.with_endpoints(&specs, &mut |eps| {
        settle(eps, &specs);
        for seq in 0..K {
            eps[0]
                .send(LinkId(0), &tagged(b'a', seq, 16), true)
                .expect("send a");
            eps[0]
                .send(LinkId(1), &tagged(b'b', seq, 16), true)
                .expect("send b");
        }
        // Frames on `b` are sent after those on `a` they follow, so once `b` is complete at
        // its receiver, a wrongly routed `a` frame would have had its chance too.
        for (i, link, tag) in [(1, LinkId(1), b'a'), (2, LinkId(0), b'b')] {
            let got = collect(&mut *eps[i], K as usize);
            assert_eq!(got.len(), K as usize, "endpoint {i} got extra frames");
            for (l, bytes) in &got {
                assert_eq!((*l, bytes[0]), (link, tag), "endpoint {i}");
            }
        }
        let mut stray = Vec::new();
        drain(&mut *eps[3], &mut stray);
        assert!(
            stray.is_empty(),
            "a link nobody sends on delivered {stray:?}"
        );
        let mut own = Vec::new();
        drain(&mut *eps[0], &mut own);
        assert!(own.is_empty(), "a send-only endpoint received {own:?}");
    });
}

/// `wait` returns `Timeout` when nothing comes and `Activity` after a send with wake or a
/// bare `wake`.
pub fn check_wait_activity_and_timeout<F: Fabric>(f: &F) {
    let tx: Spec = &[("bus", LinkRole::Send)];
    let rx: Spec = &[("bus", LinkRole::Receive)];
    let specs = [tx, rx];
    f.with_endpoints(&specs, &mut |eps| {
        settle(eps, &specs);
        assert_eq!(
            eps[1].wait(Duration::from_millis(20)).expect("wait"),
            Wake::Timeout
        );
        eps[0].send(LinkId(0), b"hello", true).expect("send");
        assert_eq!(eps[1].wait(DEADLINE).expect("wait"), Wake::Activity);
        assert_eq!(
            collect(&mut *eps[1], 1),
            vec![(LinkId(0), b"hello".to_vec())]
        );
        eps[0].wake(LinkId(0)).expect("wake");
        assert_eq!(eps[1].wait(DEADLINE).expect("wait"), Wake::Activity);
        let mut none = Vec::new();
        drain(&mut *eps[1], &mut none);
        assert!(none.is_empty(), "a bare wake delivered {none:?}");
        assert_eq!(
            eps[1].wait(Duration::from_millis(20)).expect("wait"),
            Wake::Timeout,
            "one wake-up was reported twice"
        );
    });
}

/// Largest frame the agent sends: one message plus framing slack.
pub const AGENT_FRAME: usize = MAX_MESSAGE_BYTES + 8;

/// Frames from 0 bytes up to the agent's largest pass intact.
pub fn check_frame_sizes<F: Fabric>(f: &F) {
    let sizes = [0, 1, 7, 255, 1500, 4095, MAX_MESSAGE_BYTES, AGENT_FRAME];
    let tx: Spec = &[("bus", LinkRole::Send)];
    let rx: Spec = &[("bus", LinkRole::Receive)];
    let specs = [tx, rx];
    f.with_endpoints(&specs, &mut |eps| {
        settle(eps, &specs);
        let frames: Vec<Vec<u8>> = sizes
            .iter()
            .map(|&n| (0..n).map(|i| (i * 31 + n) as u8).collect())
            .collect();
        for (i, b) in frames.iter().enumerate() {
            eps[0]
                .send(LinkId(0), b, i + 1 == frames.len())
                .expect("send");
        }
        let got = collect(&mut *eps[1], frames.len());
        let got: Vec<Vec<u8>> = got.into_iter().map(|(_, b)| b).collect();
        assert_eq!(got.len(), frames.len());
        for (g, want) in got.iter().zip(&frames) {
            assert!(
                g == want,
                "a {}-byte frame arrived as {} bytes",
                want.len(),
                g.len()
            );
        }
    });
}

/// Once the wake of a burst's last frame is seen, one `receive` hands over the whole burst.
pub fn check_receive_drains_everything<F: Fabric>(f: &F) {
    const K: u32 = 30;
    let tx: Spec = &[("x", LinkRole::Send), ("y", LinkRole::Send)];
    let rx: Spec = &[("x", LinkRole::Receive), ("y", LinkRole::Receive)];
    let specs = [tx, rx];
    f.with_endpoints(&specs, &mut |eps| {
        settle(eps, &specs);
        let mut none = Vec::new();
        assert_eq!(drain(&mut *eps[1], &mut none), 0);
        for seq in 0..K {
            eps[0]
                .send(LinkId(0), &tagged(0, seq, 100), false)
                .expect("send x");
        }
        // The wake rides on the last frame of the burst, on the link sent last.
        for seq in 0..K {
            eps[0]
                .send(LinkId(1), &tagged(1, seq, 100), seq + 1 == K)
                .expect("send y");
        }
        let start = Instant::now();
        while eps[1].wait(Duration::from_millis(100)).expect("wait") != Wake::Activity {
            assert!(start.elapsed() < DEADLINE, "no wake-up came");
        }
        let mut got = Vec::new();
        let n = drain(&mut *eps[1], &mut got);
        assert_eq!(n, got.len(), "receive's count");
        assert_eq!(n, 2 * K as usize, "one receive after the wake-up");
        let xs: Vec<u32> = got
            .iter()
            .filter(|(l, _)| *l == LinkId(0))
            .map(|(_, b)| untag(b).1)
            .collect();
        assert_eq!(xs, (0..K).collect::<Vec<_>>());
        assert_eq!(drain(&mut *eps[1], &mut got), 0, "second receive");
    });
}
