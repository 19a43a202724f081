//! One 10 000-step, 8-agent cumberland run: the patrol layer alone (grid movement + SEBS/CGG
//! decisions + visit messages) and the whole in-process swarm with all estimators.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use swarmrank_agent::patrol::make_strategy;
use swarmrank_agent::rng::{Stream, rng_for};
use swarmrank_coordinator::config::RunConfig;
use swarmrank_coordinator::run::setup::{ResolvedRun, resolve};
use swarmrank_coordinator::run::{NoTrace, Swarm};

const STEPS: u64 = 10_000;

fn config(patrol: &str) -> RunConfig {
    let mut c = RunConfig {
        patrol: patrol.into(),
        steps: STEPS,
        ..RunConfig::default()
    };
    c.consensus.stop_at_consensus = false;
    c
}

/// The patrol layer alone: what the world and the strategies cost without any estimator.
fn patrol_layer(mut run: ResolvedRun) -> u64 {
    let n = run.config.agents;
    let mut strategies: Vec<_> = (0..n)
        .map(|a| {
            make_strategy(
                run.patrol,
                &run.ctx,
                a as u32,
                &run.agent_params[a].patrol_params,
            )
            .expect("strategy")
        })
        .collect();
    let mut rngs: Vec<_> = (0..n)
        .map(|a| rng_for(1, Stream::Patrol { agent: a as u32 }))
        .collect();
    for a in 0..n {
        let t = strategies[a].first_target(run.start_nodes[a], 0, &mut rngs[a]);
        run.world.set_target(a, t).expect("target");
    }
    let mut visits = 0;
    let mut announced: Vec<(usize, usize, usize)> = Vec::new();
    for step in 1..=STEPS {
        for &(from, node, next) in &announced {
            for (b, s) in strategies.iter_mut().enumerate() {
                if b != from {
                    s.on_peer_visit(from as u32, node, next, step);
                }
            }
        }
        announced.clear();
        let arrivals: Vec<(usize, usize)> =
            run.world.step().iter().map(|m| (m.agent, m.node)).collect();
        for (a, node) in arrivals {
            let next = strategies[a].on_arrival(node, step, &mut rngs[a]);
            run.world.set_target(a, next).expect("target");
            announced.push((a, node, next));
            visits += 1;
        }
    }
    visits
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("cumberland_8_agents_10k_steps");
    g.sample_size(10);
    for patrol in ["sebs", "cgg"] {
        g.bench_function(format!("patrol_layer_{patrol}"), |b| {
            b.iter_batched(
                || resolve(&config(patrol)).expect("resolves"),
                |run| black_box(patrol_layer(run)),
                BatchSize::LargeInput,
            )
        });
        g.bench_function(format!("full_run_all_estimators_{patrol}"), |b| {
            b.iter_batched(
                || Swarm::new(resolve(&config(patrol)).expect("resolves")).expect("swarm"),
                |mut s| black_box(s.run_to_end(&mut NoTrace, |_| {}).expect("runs").steps_run),
                BatchSize::LargeInput,
            )
        });
    }
    g.bench_function("setup_resolve_cumberland", |b| {
        b.iter(|| {
            black_box(
                resolve(&config("sebs"))
                    .expect("resolves")
                    .start_nodes
                    .len(),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
