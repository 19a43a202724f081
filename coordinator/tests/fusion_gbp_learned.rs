//! Fusion mode `gbp` with a learned κ (`smoothness_kappa = "auto"`) in the in-process swarm:
//! after the settle phase every robot holds the same epoch, κ and noise scales, and every
//! robot's means equal the exact solve of that learned model (κ, and every robot's readings
//! at its learned noise scale) to 1e-6, also with a robot killed and restarted mid-run.

use swarmrank_agent::estimate::{Estimate, exact_solve};
use swarmrank_coordinator::config::{FusionMode, KappaSetting, RunConfig};
use swarmrank_coordinator::run::{NoTrace, Swarm, resolve};
use swarmrank_sim_world::faults::parse_fault_flag;

fn config(map: &str, agents: usize, steps: u64, faults: &[&str]) -> RunConfig {
    let mut c = RunConfig {
        map: map.into(),
        agents,
        steps,
        ..RunConfig::default()
    };
    c.estimators.fusion = FusionMode::Gbp;
    c.estimators.smoothness_kappa = KappaSetting::default();
    c.consensus.stop_at_consensus = false;
    c.consensus.series_every = 0;
    c.faults = faults
        .iter()
        .map(|f| parse_fault_flag(f).expect("valid flag"))
        .collect();
    c.validate().expect("valid config");
    c
}

/// Runs and settles; checks agreement and exactness; returns the learned κ.
fn learned_and_exact(c: &RunConfig) -> f64 {
    let mut swarm = Swarm::new(resolve(c).expect("resolves")).expect("swarm");
    let at_stop = swarm.run_to_end(&mut NoTrace, |_| {}).expect("runs");
    let l = at_stop.ledger.as_ref().expect("ledger");
    assert!(
        l.settle_steps > 0 && l.settle_steps < c.settle_max_steps,
        "the settle phase ran {} of at most {} steps",
        l.settle_steps,
        c.settle_max_steps
    );
    assert_eq!(l.measurements_lost, 0, "{l:?}");
    let agents: Vec<_> = swarm.agents().map(|(_, a)| a).collect();
    let learner = |a: &swarmrank_agent::machine::Agent| {
        a.distributed()
            .and_then(|d| d.learner())
            .expect("mode gbp with a learned κ")
            .clone()
    };
    let first = learner(agents[0]);
    assert!(
        first.epoch() > 1 && first.model().settled,
        "{:?}",
        first.model()
    );
    for a in &agents {
        let l = learner(a);
        assert_eq!((l.epoch(), l.model()), (first.epoch(), first.model()));
        assert_eq!(l.scales(), first.scales());
        assert_eq!(a.fit().params().kappa, first.model().kappa, "reported κ");
    }
    let bundle = swarmrank_agent::map::embedded::load(&c.map).expect("embedded map");
    let graph = &bundle.graph;
    let n = graph.node_count();
    let mut unaries = vec![(0.0, 0.0); n];
    for a in &agents {
        let d = a.distributed().expect("mode gbp");
        let f = 1.0 / first.scales()[usize::from(a.id())];
        for (i, u) in unaries.iter_mut().enumerate() {
            let (_, p, s) = d.own_unary(i);
            u.0 += f * p;
            u.1 += f * s;
        }
    }
    let exact = exact_solve(graph, &first.params(), &unaries).expect("solves");
    let mut worst = 0.0f64;
    for a in &agents {
        let d = a.distributed().expect("mode gbp");
        for (i, x) in exact.iter().enumerate() {
            if let (Estimate::Known { mean, .. }, Estimate::Known { mean: m, .. }) =
                (d.estimate(i), x)
            {
                worst = worst.max((mean - m).abs());
            }
        }
    }
    assert!(
        worst <= 1e-6,
        "max |mean - exact of the learned model| = {worst:e}"
    );
    first.model().kappa
}

#[test]
fn cumberland_learns_one_kappa_and_settles_on_its_exact_solve_also_after_a_restart() {
    let k = learned_and_exact(&config("cumberland", 8, 600, &[]));
    let r = learned_and_exact(&config(
        "cumberland",
        8,
        600,
        &["kill:3@200", "restart:3@260"],
    ));
    eprintln!("cumberland learned κ {k}, with a restart {r}");
}
