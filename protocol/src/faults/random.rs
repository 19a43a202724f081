//! The draws of random fault families (`random-kill`, `random-pause`).
//!
//! One generator, `rng_for(seed, Stream::Faults)`, serves every random spec of a plan, in spec
//! order; per spec, first the agents (a partial Fisher–Yates shuffle of the available agents in
//! ascending order), then one start step per drawn agent in draw order. So the same seed and
//! specs give the same plan, and a random spec's draws only depend on the random specs before it
//! and on which agents are available.

use rand::RngExt;
use swarmrank_agent::rng::SimRng;

/// `count` distinct agents of `pool`, uniformly, in draw order. `count <= pool.len()`.
pub(super) fn pick_agents(rng: &mut SimRng, pool: &[usize], count: usize) -> Vec<usize> {
    let mut pool = pool.to_vec();
    let count = count.min(pool.len());
    for i in 0..count {
        let j = rng.random_range(i..pool.len());
        pool.swap(i, j);
    }
    pool.truncate(count);
    pool
}

/// A uniform step in `from..until` (`from < until`).
pub(super) fn pick_step(rng: &mut SimRng, from: u64, until: u64) -> u64 {
    rng.random_range(from..until)
}
