//! What signing costs between rovers (`crate::provenance`): Ed25519 sign and verify of one
//! claim, sealing and opening one frame of typical size (fresh: every claim signed or
//! verified; cached: a resend) with criterion, and a small swarm in fusion mode `gbp`
//! stepped with and without signatures in interleaved pairs (printed: the unsigned run is
//! the baseline, in the same `cargo bench`).
//!
//! The swarm: 4 robots on the embedded `cumberland` map, mode gbp, a hop every
//! [`HOP_STEPS`] steps with a deterministic reading, every message delivered to every other
//! robot (an ideal channel), [`STEPS`] steps. Besides the times, the bench prints the bytes
//! per robot-step on the link with and without signatures (counted, not timed).
//!
//! `cargo bench -p swarmrank-protocol --features zenoh --bench signing`

use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use swarmrank_agent::estimate::{FusionMode, GbpParams, Schedule};
use swarmrank_agent::machine::{Agent, AgentParams};
use swarmrank_agent::map::embedded;
use swarmrank_agent::patrol::{PatrolContext, PatrolKind, PatrolParams};
use swarmrank_agent::wire::{Envelope, encode};
use swarmrank_protocol::provenance::claims::claims;
use swarmrank_protocol::provenance::{Provenance, PublicKeys, SigningKey, verify};

const RUN: u64 = 0xbe7c;
const TEAM: usize = 4;
const STEPS: u64 = 400;
const HOP_STEPS: u64 = 8;

fn key(m: u16) -> SigningKey {
    SigningKey::from_seed(&[0x21 + m as u8; 32])
}

fn public_keys() -> PublicKeys {
    let mut k = PublicKeys::default();
    for m in 0..TEAM as u16 {
        k.insert(m, key(m).public());
    }
    k
}

fn agents(ctx: &Arc<PatrolContext>) -> Vec<Agent> {
    (0..TEAM as u16)
        .map(|id| {
            let params = AgentParams {
                id,
                team_size: TEAM,
                run_id: RUN,
                seed: 5,
                patrol: PatrolKind::Cgg,
                patrol_params: PatrolParams::default(),
                measurement_precision: 0.25,
                gbp: GbpParams::default(),
                fit: Default::default(),
                schedule: Schedule::PerMeasurement(3),
                relay: true,
                relay_cap: 64,
                anti_entropy_every: 50,
                anti_entropy_cap: 128,
                fusion: FusionMode::Gbp,
            };
            Agent::new(ctx, params).expect("agent")
        })
        .collect()
}

fn reading(node: usize) -> f64 {
    -70.0 + 1.5 * (node as f64 * 0.7).sin() * 10.0
}

/// Bytes on the link: the messages as sent without signatures and as sealed frames.
#[derive(Debug, Default, Clone, Copy)]
struct Traffic {
    messages: u64,
    plain: u64,
    sealed: u64,
}

/// Steps the swarm; with `signed`, every message is sealed by its sender and opened by
/// every receiver (refusals would drop items; none happen between honest robots).
fn swarm(ctx: &Arc<PatrolContext>, signed: bool) -> (Traffic, Vec<Envelope>) {
    let mut robots = agents(ctx);
    let mut seals: Vec<Provenance> = (0..TEAM as u16)
        .map(|m| Provenance::new(m, RUN, key(m), public_keys()))
        .collect();
    let n = ctx.graph().node_count();
    let mut targets = [0usize; TEAM];
    let mut traffic = Traffic::default();
    let mut sample = Vec::new();
    for step in 0..STEPS {
        for r in 0..TEAM {
            let mut out = Vec::new();
            if step == 0 {
                let node = (r * n) / TEAM;
                targets[r] = robots[r].start(0, node, Some(reading(node)), &mut out);
            } else if step % HOP_STEPS == (r as u64) % HOP_STEPS {
                let node = targets[r];
                targets[r] = robots[r].on_arrival(step, node, reading(node), &mut out);
            } else {
                robots[r].tick(step, &mut out);
            }
            for env in &out {
                let bytes = encode(env).expect("encodes");
                traffic.messages += 1;
                traffic.plain += bytes.len() as u64;
                if step == STEPS / 2 && r == 0 {
                    sample.push(env.clone());
                }
                if signed {
                    let frame = seals[r].seal(env, &bytes);
                    traffic.sealed += frame.len() as u64;
                    for o in (0..TEAM).filter(|&o| o != r) {
                        let opened = seals[o].open(&frame).expect("honest frames pass");
                        robots[o].on_bytes(step, &opened);
                    }
                } else {
                    for o in (0..TEAM).filter(|&o| o != r) {
                        robots[o].on_bytes(step, &bytes);
                    }
                }
            }
        }
    }
    for (m, p) in seals.iter().enumerate() {
        assert!(p.counts().is_empty(), "robot {m} refused an honest claim");
    }
    (traffic, sample)
}

fn context() -> Arc<PatrolContext> {
    let g = embedded::load("cumberland").expect("embedded map").graph;
    let costs: Vec<f64> = g.edges().iter().map(|_| HOP_STEPS as f64).collect();
    PatrolContext::new(&g, &costs, TEAM).expect("context")
}

fn bench(c: &mut Criterion) {
    let ctx = context();
    let (traffic, sample) = swarm(&ctx, true);
    let robot_steps = (TEAM as u64 * STEPS) as f64;
    let frame = sample
        .iter()
        .max_by_key(|e| claims(e).len())
        .expect("robot 0 spoke mid-run")
        .clone();
    let bytes = encode(&frame).expect("encodes");
    eprintln!(
        "signing: {} messages in {} robot-steps; {:.1} B per robot-step unsigned, {:.1} signed \
         (+{:.1}, +{:.0} %); {:.1} B per message unsigned, {:.1} signed; the frame benched: \
         {} B, {} claims",
        traffic.messages,
        robot_steps,
        traffic.plain as f64 / robot_steps,
        traffic.sealed as f64 / robot_steps,
        (traffic.sealed - traffic.plain) as f64 / robot_steps,
        100.0 * (traffic.sealed as f64 / traffic.plain as f64 - 1.0),
        traffic.plain as f64 / traffic.messages as f64,
        traffic.sealed as f64 / traffic.messages as f64,
        bytes.len(),
        claims(&frame).len(),
    );

    let claim = claims(&frame)[0].bytes.clone();
    let k = key(0);
    let sig = k.sign(&claim);
    let public = k.public();
    c.bench_function("item/sign", |b| {
        b.iter(|| black_box(k.sign(black_box(&claim))))
    });
    c.bench_function("item/verify", |b| {
        b.iter(|| black_box(verify(&public, black_box(&claim), &sig)))
    });

    c.bench_function("frame/encode (signing off)", |b| {
        b.iter(|| black_box(encode(black_box(&frame)).expect("encodes")))
    });
    c.bench_function("frame/seal fresh", |b| {
        b.iter_batched(
            || Provenance::new(0, RUN, key(0), public_keys()),
            |mut p| black_box(p.seal(&frame, &bytes)),
            criterion::BatchSize::SmallInput,
        )
    });
    let mut sender = Provenance::new(0, RUN, key(0), public_keys());
    let sealed = sender.seal(&frame, &bytes);
    c.bench_function("frame/seal cached (resend)", |b| {
        b.iter(|| black_box(sender.seal(&frame, &bytes)))
    });
    c.bench_function("frame/open fresh", |b| {
        b.iter_batched(
            || Provenance::new(1, RUN, key(1), public_keys()),
            |mut p| black_box(p.open(&sealed).map(|c| c.len())),
            criterion::BatchSize::SmallInput,
        )
    });
    let mut receiver = Provenance::new(1, RUN, key(1), public_keys());
    receiver.open(&sealed);
    c.bench_function("frame/open cached (resend)", |b| {
        b.iter(|| black_box(receiver.open(&sealed).map(|c| c.len())))
    });

    swarm_pairs(&ctx);
}

/// The whole swarm with signing off and on, in interleaved pairs (off, on, off, on, ...),
/// so both see the same load; prints the medians and ranges per robot-step.
fn swarm_pairs(ctx: &Arc<PatrolContext>) {
    const PAIRS: usize = 5;
    let robot_steps = (TEAM as u64 * STEPS) as f64;
    let mut off = Vec::new();
    let mut on = Vec::new();
    for _ in 0..PAIRS {
        for (signed, into) in [(false, &mut off), (true, &mut on)] {
            let t = std::time::Instant::now();
            black_box(swarm(ctx, signed));
            into.push(t.elapsed().as_secs_f64() * 1e6 / robot_steps);
        }
    }
    let (off_m, off_lo, off_hi) = median_range(&mut off);
    let (on_m, on_lo, on_hi) = median_range(&mut on);
    eprintln!(
        "signing: swarm per robot-step, {PAIRS} interleaved pairs: off {off_m:.1} us \
         [{off_lo:.1} - {off_hi:.1}], on {on_m:.1} us [{on_lo:.1} - {on_hi:.1}]"
    );
}

fn median_range(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v[0], v[v.len() - 1])
}

criterion_group!(benches, bench);
criterion_main!(benches);
