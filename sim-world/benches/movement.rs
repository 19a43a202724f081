//! Cost of the grid world's multi-agent step at the paper's size: cumberland at the default
//! cell size, 8 agents from patrolling_sim's `cumberland_8` start vertices, 10 000 steps, each
//! agent heading for a random neighbour of the node it just reached (a random-walk patrol, so
//! the measurement includes arrivals and re-targeting like the patrol layer's). Prints ns per
//! agent-step once, so a release run also reports the figure.

use std::hint::black_box;
use std::time::Instant;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use rand::RngExt;
use swarmrank_agent::map::{PatrolGraph, embedded, initial_poses};
use swarmrank_agent::rng::{SimRng, Stream, rng_for};
use swarmrank_sim_world::grid::{GridConfig, GridWorld};

const STEPS: usize = 10_000;
const AGENTS: usize = 8;

fn world() -> (GridWorld, PatrolGraph) {
    let bundle = match embedded::load("cumberland") {
        Ok(b) => b,
        Err(e) => panic!("embedded map: {e}"),
    };
    let image = bundle.image.as_ref().map(|img| (img, &bundle.meta));
    let mut world = match GridWorld::build(&bundle.graph, image, &GridConfig::default()) {
        Ok(w) => w,
        Err(e) => panic!("cumberland grid: {e}"),
    };
    let starts = initial_poses::start_vertices("cumberland", AGENTS, &bundle.graph)
        .unwrap_or_else(|| (0..AGENTS).collect());
    if let Err(e) = world.place_agents(&starts) {
        panic!("placement: {e}");
    }
    (world, bundle.graph)
}

/// Runs the patrol loop; returns the number of arrivals (kept alive by the caller).
fn run(
    world: &mut GridWorld,
    graph: &PatrolGraph,
    move_rng: &mut SimRng,
    patrol: &mut SimRng,
) -> usize {
    let mut arrivals = 0;
    let mut arrived = [0usize; AGENTS];
    for _ in 0..STEPS {
        let got = world.step(move_rng);
        let n = got.len();
        arrived[..n].copy_from_slice(got);
        for &a in &arrived[..n] {
            let here = world.target(a);
            let nbs = graph.neighbours(here);
            let next = nbs[patrol.random_range(0..nbs.len())].node;
            // Ids come from the world itself, so this cannot fail.
            let _ = world.set_target(a, next);
        }
        arrivals += n;
    }
    arrivals
}

fn report_once(base: &GridWorld, graph: &PatrolGraph) {
    let mut w = base.clone();
    let (mut m, mut p) = (
        rng_for(1, Stream::Movement),
        rng_for(1, Stream::Patrol { agent: 0 }),
    );
    let t = Instant::now();
    let arrivals = run(&mut w, graph, &mut m, &mut p);
    let dt = t.elapsed();
    println!(
        "cumberland {} x {} cells at {} m: {STEPS} steps x {AGENTS} agents in {:.2} ms = {:.0} ns per agent-step ({arrivals} arrivals)",
        base.grid().width(),
        base.grid().height(),
        base.cell_m(),
        dt.as_secs_f64() * 1e3,
        dt.as_secs_f64() * 1e9 / (STEPS * AGENTS) as f64
    );
}

fn bench(c: &mut Criterion) {
    let (base, graph) = world();
    report_once(&base, &graph);
    c.bench_function("cumberland_8_agents_10k_steps", |b| {
        b.iter_batched(
            || {
                (
                    base.clone(),
                    rng_for(1, Stream::Movement),
                    rng_for(1, Stream::Patrol { agent: 0 }),
                )
            },
            |(mut w, mut m, mut p)| black_box(run(&mut w, &graph, &mut m, &mut p)),
            BatchSize::LargeInput,
        )
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
