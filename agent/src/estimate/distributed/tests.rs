//! Exactness of the distributed fusion against the centralised exact solve, through the real
//! wire codec: every robot's means equal `exact_solve` over all robots' measurements to 1e-6
//! on an ideal channel (cumberland, and broughton with other settings), after a restart that
//! rebuilds a robot from its journal, and on a lossy, duplicating, reordering channel.

use rand::{RngExt, SeedableRng};

use super::*;
use crate::estimate::gbp::Schedule;
use crate::estimate::model::GbpParams;
use crate::estimate::model_fit::FitSettings;
use crate::estimate::robust::RobustKernel;
use crate::estimate::{Estimate, exact_solve};
use crate::map::{PatrolGraph, embedded};
use crate::rng::SimRng;
use crate::wire::{
    Envelope, GBP_ITEMS_PER_MESSAGE, GbpItem, Header, PROTOCOL_VERSION, Payload, chunk_items,
    decode, encode,
};

const RUN: u64 = 0xD6B9;
pub(super) const TOL: f64 = 1e-6;
pub(super) const LOCAL: Schedule = Schedule::UntilConverged {
    tol: 1e-11,
    max_iters: 200,
};

pub(super) fn plain() -> FitSettings {
    FitSettings {
        attribution: crate::estimate::Attribution::Naive,
        ..FitSettings::default()
    }
}

/// A team on one graph, exchanging encoded envelopes.
pub(super) struct Net {
    pub graph: PatrolGraph,
    pub params: GbpParams,
    pub fit: FitSettings,
    pub peers: Vec<DistributedGbp>,
    pub journals: Vec<Vec<(usize, f64, f64)>>,
    seq: Vec<u64>,
    pub step: u64,
    /// Robots that neither send, receive nor iterate (killed).
    pub dead: Vec<bool>,
    /// Whether robot `to` hears robot `from` (the radio's range).
    pub hears: fn(usize, usize) -> bool,
}

/// What the channel does to one round's bytes.
pub(super) struct Channel {
    pub loss: f64,
    pub duplicate: f64,
    pub shuffle: bool,
    pub rng: SimRng,
}

impl Channel {
    pub fn ideal() -> Channel {
        Channel {
            loss: 0.0,
            duplicate: 0.0,
            shuffle: false,
            rng: SimRng::seed_from_u64(1),
        }
    }
}

impl Net {
    pub fn new(map: &str, team: usize, params: GbpParams) -> Net {
        Net::with_fit(map, team, params, plain())
    }

    pub fn with_fit(map: &str, team: usize, params: GbpParams, fit: FitSettings) -> Net {
        let graph = embedded::load(map).unwrap().graph;
        let peers = (0..team)
            .map(|r| DistributedGbp::new(&graph, r as u16, team, params, fit).unwrap())
            .collect();
        Net {
            graph,
            params,
            fit,
            peers,
            journals: vec![Vec::new(); team],
            seq: vec![0; team],
            step: 0,
            dead: vec![false; team],
            hears: |_, _| true,
        }
    }

    pub fn measure(&mut self, robot: usize, node: usize, value: f64, precision: f64) {
        self.journals[robot].push((node, value, precision));
        self.peers[robot]
            .record_own(node, value, precision)
            .unwrap();
    }

    /// `count` random measurements by random robots.
    pub fn measure_random(&mut self, rng: &mut SimRng, count: usize) {
        let n = self.graph.node_count();
        for _ in 0..count {
            let r = rng.random_range(0..self.peers.len());
            if self.dead[r] {
                continue;
            }
            // Leave the last nodes unvisited: they must come out by smoothing alone.
            let node = rng.random_range(0..n - 3);
            let sigma: f64 = rng.random_range(0.05..0.3);
            self.measure(r, node, rng.random_range(0.0..1.0), 1.0 / (sigma * sigma));
        }
    }

    /// A fresh incarnation of `robot` that replays its journal (its peers' messages do the
    /// rest).
    pub fn restart(&mut self, robot: usize) {
        let team = self.peers.len();
        let mut fresh =
            DistributedGbp::new(&self.graph, robot as u16, team, self.params, self.fit).unwrap();
        for &(node, value, precision) in &self.journals[robot] {
            fresh.record_own(node, value, precision).unwrap();
        }
        self.peers[robot] = fresh;
        self.seq[robot] = 0;
        self.dead[robot] = false;
    }

    /// One radio round: every robot sends, every message crosses `ch`, everyone iterates.
    /// Returns the number of items sent.
    pub fn round(&mut self, ch: &mut Channel, refresh: usize) -> usize {
        self.step += 1;
        self.exchange(ch, |p| p.take_items(4 * GBP_ITEMS_PER_MESSAGE, refresh))
    }

    /// One exchange round within the current step (the world core's rounds between
    /// announcements): every robot sends only what moved ([`DistributedGbp::take_due_items`]).
    pub fn due_round(&mut self, ch: &mut Channel) -> usize {
        self.exchange(ch, |p| {
            (false, p.take_due_items(4 * GBP_ITEMS_PER_MESSAGE, 0))
        })
    }

    fn exchange(
        &mut self,
        ch: &mut Channel,
        mut take: impl FnMut(&mut DistributedGbp) -> (bool, Vec<GbpItem>),
    ) -> usize {
        let mut wire: Vec<(usize, Vec<u8>)> = Vec::new();
        let mut sent = 0;
        for r in 0..self.peers.len() {
            if self.dead[r] {
                continue;
            }
            self.peers[r].tick(&self.graph, self.step);
            let (hello, items) = take(&mut self.peers[r]);
            // Heartbeats, digests and carried items are news of the carried state only.
            sent += items.iter().filter(|i| own_news(i)).count();
            let mut first = true;
            for chunk in chunk_items(&items) {
                let env = Envelope {
                    header: Header {
                        version: PROTOCOL_VERSION,
                        run_id: RUN,
                        sender: r as u16,
                        seq: self.seq[r],
                        step: self.step,
                    },
                    payload: Payload::Gbp {
                        hello: hello && first,
                        items: chunk,
                    },
                };
                first = false;
                self.seq[r] += 1;
                wire.push((r, encode(&env).unwrap()));
            }
        }
        let mut deliveries = Vec::new();
        for (from, bytes) in &wire {
            for to in 0..self.peers.len() {
                if to == *from || self.dead[to] || !(self.hears)(*from, to) {
                    continue;
                }
                if ch.rng.random_bool(ch.loss) {
                    continue;
                }
                deliveries.push((to, bytes.clone()));
                if ch.rng.random_bool(ch.duplicate) {
                    deliveries.push((to, bytes.clone()));
                }
            }
        }
        if ch.shuffle {
            for i in (1..deliveries.len()).rev() {
                let j = ch.rng.random_range(0..=i);
                deliveries.swap(i, j);
            }
        }
        for (to, bytes) in deliveries {
            let env = decode(&bytes, RUN).unwrap();
            let Payload::Gbp { hello, items } = &env.payload else {
                panic!("not a GBP message");
            };
            let stamp = Stamp {
                step: env.header.step,
                seq: env.header.seq,
            };
            self.peers[to].tick(&self.graph, self.step);
            let tally =
                self.peers[to].on_items(&self.graph, env.header.sender, stamp, *hello, items);
            assert_eq!(tally.refused, 0, "a well-formed item was refused");
        }
        for (r, p) in self.peers.iter_mut().enumerate() {
            if !self.dead[r] {
                p.update(LOCAL);
            }
        }
        sent
    }

    /// Rounds on an ideal channel without refresh until nobody has anything to send.
    pub fn run_quiet(&mut self, cap: usize) -> usize {
        let mut ch = Channel::ideal();
        for k in 0..cap {
            if self.round(&mut ch, 0) == 0 && self.peers.iter().all(|p| p.quiet()) {
                return k;
            }
        }
        panic!("not quiet after {cap} rounds");
    }

    /// The exact solve of all robots' measurements (the dead robots' too).
    pub fn exact(&self) -> Vec<Estimate> {
        let n = self.graph.node_count();
        let mut unaries = vec![(0.0, 0.0); n];
        for p in &self.peers {
            for (i, u) in unaries.iter_mut().enumerate() {
                let (_, prec, sum) = p.own_unary(i);
                u.0 += prec;
                u.1 += sum;
            }
        }
        exact_solve(&self.graph, &self.params, &unaries).unwrap()
    }

    /// Every robot's estimate of every node against the exact solve; returns the largest
    /// |mean − exact|.
    pub fn check_exact(&self) -> f64 {
        let exact = self.exact();
        let mut worst = 0.0f64;
        for (r, p) in self.peers.iter().enumerate() {
            if self.dead[r] {
                continue;
            }
            for (i, x) in exact.iter().enumerate() {
                match (p.estimate(i), x) {
                    (Estimate::Known { mean, .. }, Estimate::Known { mean: m, .. }) => {
                        worst = worst.max((mean - m).abs());
                    }
                    (Estimate::Unknown, Estimate::Unknown) => {}
                    (got, want) => panic!("robot {r} node {i}: {got:?}, exact {want:?}"),
                }
            }
        }
        assert!(worst <= TOL, "max |mean - exact| = {worst:e}");
        worst
    }
}

/// Whether `item` is news of the sender's own patch (a factor, an edge message, an owned
/// belief) rather than carried state it relays or a digest.
fn own_news(item: &GbpItem) -> bool {
    !matches!(
        item,
        GbpItem::Heartbeat { .. } | GbpItem::Digest { .. } | GbpItem::Factor { .. }
    )
}

pub(super) fn streamed(net: &mut Net, seed: u64, rounds: usize, per_round: usize) {
    let mut rng = SimRng::seed_from_u64(seed);
    let mut ch = Channel::ideal();
    for _ in 0..rounds {
        net.measure_random(&mut rng, per_round);
        net.round(&mut ch, 0);
    }
}

#[test]
fn cumberland_converges_to_the_exact_solve_and_after_a_restart() {
    let mut net = Net::new("cumberland", 8, GbpParams::default());
    streamed(&mut net, 7, 40, 8);
    net.run_quiet(2000);
    net.check_exact();
    // Robot 3 dies and comes back from its journal; measurements go on, its own included.
    net.restart(3);
    let mut rng = SimRng::seed_from_u64(8);
    net.measure_random(&mut rng, 20);
    net.measure(3, 5, 0.9, 100.0);
    net.run_quiet(2000);
    net.check_exact();
}

#[test]
fn exchange_rounds_within_a_step_end_on_the_exact_solve() {
    // Four rounds a step, as the world core runs mode gbp: beliefs published twice in one
    // step must still supersede each other (a version per round), or receivers keep the
    // first and the settled means are off.
    let mut net = Net::new("cumberland", 8, GbpParams::default());
    let mut rng = SimRng::seed_from_u64(11);
    let mut ch = Channel::ideal();
    for _ in 0..40 {
        net.measure_random(&mut rng, 3);
        net.round(&mut ch, 4);
        for _ in 1..4 {
            net.due_round(&mut ch);
        }
    }
    net.run_quiet(400);
    net.check_exact();
}

#[test]
fn broughton_with_stiff_smoothing_and_no_damping_is_exact() {
    let params = GbpParams {
        kappa: 60.0,
        damping: 0.0,
        ..GbpParams::default()
    };
    let mut net = Net::new("broughton", 13, params);
    streamed(&mut net, 21, 30, 10);
    net.run_quiet(5000);
    net.check_exact();
    // The owner of most nodes restarts with its whole patch lost.
    net.restart(0);
    net.run_quiet(5000);
    net.check_exact();
}

#[test]
fn more_robots_than_nodes_is_exact() {
    let mut net = Net::new("cumberland", 64, GbpParams::default());
    assert!(net.graph.node_count() < 64);
    streamed(&mut net, 3, 10, 30);
    net.run_quiet(2000);
    net.check_exact();
}

#[test]
fn lossy_duplicating_reordering_channel_still_reaches_the_exact_solve() {
    let mut net = Net::new("cumberland", 8, GbpParams::default());
    let mut rng = SimRng::seed_from_u64(11);
    let mut ch = Channel {
        loss: 0.5,
        duplicate: 0.2,
        shuffle: true,
        rng: SimRng::seed_from_u64(12),
    };
    for _ in 0..40 {
        net.measure_random(&mut rng, 8);
        net.round(&mut ch, 8);
    }
    net.restart(5);
    for _ in 0..1500 {
        net.round(&mut ch, 8);
    }
    net.check_exact();
}

#[test]
fn duplicates_and_stale_items_change_nothing() {
    let graph = crate::map::patrol_graph::test_graphs::chain(4);
    let mk = |r| DistributedGbp::new(&graph, r, 2, GbpParams::default(), plain()).unwrap();
    let (mut a, mut b) = (mk(0), mk(1));
    // Robot 0 owns nodes 0, 1 and the factor of edge 1–2; robot 1 owns nodes 2 and 3. Robot
    // 0 has heard robot 1 (so it sends it its factors plainly, not for carrying).
    let zero = Stamp { step: 0, seq: 0 };
    assert_eq!(
        a.on_items(&graph, 1, zero, false, &[]),
        ItemTally::default()
    );
    b.record_own(3, 0.5, 10.0).unwrap();
    a.record_own(1, 0.7, 10.0).unwrap();
    a.record_own(3, 0.7, 10.0).unwrap();
    a.update(LOCAL);
    let (hello, first) = a.take_items(100, 0);
    assert!(hello);
    a.record_own(1, 0.9, 10.0).unwrap();
    a.record_own(3, 0.9, 10.0).unwrap();
    a.update(LOCAL);
    let (hello, second) = a.take_items(100, 0);
    assert!(!hello);
    let kinds = |items: &[GbpItem]| {
        items
            .iter()
            .filter(|i| matches!(i, GbpItem::Unary { .. } | GbpItem::ToVariable { .. }))
            .count()
    };
    // Its factors at nodes 1 (its own node: to the backup, robot 1) and 3, and the message
    // into node 2.
    assert_eq!((kinds(&first), kinds(&second)), (3, 3));
    // Digests and the relayed heartbeat of robot 1 are always taken.
    let always = |items: &[GbpItem]| {
        items
            .iter()
            .filter(|i| matches!(i, GbpItem::Digest { .. } | GbpItem::Heartbeat { .. }))
            .count() as u64
    };
    assert_eq!(always(&first), 3);
    let s = |step, seq| Stamp { step, seq };
    // The factors at nodes 1 and 3 and the message into node 2 change b's patch; robot 0's
    // beliefs of nodes 0 and 1 are carried.
    let t = b.on_items(&graph, 0, s(2, 1), false, &second);
    assert_eq!((t.accepted, t.carried, t.refused), (3, 2 + 3, 0));
    assert_eq!(second.len(), 8);
    b.update(LOCAL);
    // The older message arrives late, and the newer one again: neither changes anything (a
    // copy that never saw them iterates to the same bits).
    let mut control = b.clone();
    let late = b.on_items(&graph, 0, s(1, 0), false, &first);
    let dup = b.on_items(&graph, 0, s(2, 1), false, &second);
    assert_eq!(
        (late.accepted, late.stale),
        (0, first.len() as u64 - always(&first))
    );
    assert_eq!((dup.accepted, dup.stale, dup.carried), (0, 5, 3));
    b.update(LOCAL);
    control.update(LOCAL);
    let est = |p: &DistributedGbp| (0..4).map(|i| p.estimate(i)).collect::<Vec<Estimate>>();
    assert_eq!(est(&b), est(&control));
    assert_eq!(b.rows_at(3), vec![(0, 2, 20.0, 16.0), (1, 1, 10.0, 5.0)]);
}

#[test]
fn items_that_cannot_be_right_are_refused_not_applied() {
    let graph = crate::map::patrol_graph::test_graphs::chain(4);
    let mut b = DistributedGbp::new(&graph, 1, 2, GbpParams::default(), plain()).unwrap();
    let st = Stamp { step: 1, seq: 0 };
    let bad = [
        GbpItem::Unary {
            node: 99,
            count: 1,
            prec: 1.0,
            sum: 0.5,
        },
        GbpItem::Unary {
            node: 3,
            count: 1,
            prec: f64::NAN,
            sum: 0.5,
        },
        GbpItem::Unary {
            node: 3,
            count: 0,
            prec: 1.0,
            sum: 0.5,
        },
        // A belief whose owner is not a robot of the team, or with a negative precision.
        GbpItem::Belief {
            node: 0,
            owner: 7,
            step: 1,
            seq: 0,
            eta: 1.0,
            lam: 1.0,
            simple: None,
            weighted: None,
        },
        GbpItem::Belief {
            node: 0,
            owner: 0,
            step: 1,
            seq: 0,
            eta: 1.0,
            lam: -1.0,
            simple: None,
            weighted: None,
        },
        // A heartbeat or a relayed factor of a robot outside the team, a digest of a patch
        // that does not exist.
        GbpItem::Heartbeat { robot: 9, step: 1 },
        GbpItem::Factor {
            robot: 9,
            node: 3,
            count: 1,
            prec: 1.0,
            sum: 0.5,
        },
        GbpItem::Digest {
            patch: 9,
            owner: 0,
            held: 1,
            step: 0,
            seq: 0,
            sum: 0,
        },
        // Edge 99 does not exist; node 0 is not an end of edge 2 (2–3).
        GbpItem::ToVariable {
            edge: 99,
            node: 2,
            eta: 0.0,
            lam: 1.0,
        },
        GbpItem::ToFactor {
            edge: 2,
            node: 0,
            eta: 0.0,
            lam: 1.0,
        },
        GbpItem::ToVariable {
            edge: 1,
            node: 2,
            eta: 0.0,
            lam: -1.0,
        },
    ];
    let t = b.on_items(&graph, 0, st, false, &bad);
    assert_eq!(t.refused, bad.len() as u64);
    assert!(b.rows_at(3).is_empty());
    // A sender outside the team: everything refused.
    let t = b.on_items(&graph, 7, st, false, &bad[..1]);
    assert_eq!(t.refused, 1);
    for i in 0..4 {
        assert_eq!(b.estimate(i), Estimate::Unknown);
    }
}

#[test]
fn a_kernel_without_a_usable_threshold_is_refused() {
    let graph = crate::map::patrol_graph::test_graphs::chain(4);
    let robust = FitSettings {
        robust: RobustKernel::Huber { k: 0.0 },
        ..plain()
    };
    let e = DistributedGbp::new(&graph, 0, 2, GbpParams::default(), robust).unwrap_err();
    assert!(matches!(e, DistributedError::UnsupportedFit(_)), "{e}");
}
