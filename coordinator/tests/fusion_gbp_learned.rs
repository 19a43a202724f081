//! Fusion mode `gbp` with a learned κ (`smoothness_kappa = "auto"`) in the in-process swarm:
//! after the settle phase every robot holds the same epoch, κ and noise scales, and every
//! robot's means equal the exact solve of that learned model (κ, and every robot's readings
//! at its learned noise scale) to 1e-6, also with a robot killed and restarted mid-run, and
//! with an owner killed for good: the survivors take its patch over, the epochs go on
//! without it, and nothing it measured is lost (on cumberland and on DIAG_labs, a map no
//! other test of the fusion modes runs on).

use std::collections::BTreeSet;

use swarmrank_agent::estimate::{Estimate, exact_solve};
use swarmrank_coordinator::config::{FusionMode, KappaSetting, RunConfig};
use swarmrank_coordinator::run::{NoTrace, Swarm, resolve};
use swarmrank_sim_world::faults::{FaultSpec, parse_fault_flag};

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

/// Runs and settles; checks agreement and exactness; returns the learned κ. The oracle's
/// data are the world's: every measurement it handed out (a robot killed for good
/// included), each at its robot's precision and learned noise scale.
fn learned_and_exact(c: &RunConfig) -> f64 {
    let precision: Vec<f64> = resolve(c)
        .expect("resolves")
        .agent_params
        .iter()
        .map(|p| p.measurement_precision)
        .collect();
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
    for m in swarm.world().ledger() {
        let p = precision[m.agent] / first.scales()[m.agent];
        unaries[m.node].0 += p;
        unaries[m.node].1 += p * m.value;
    }
    let survivors = c.agents - kept_dead(c);
    assert_eq!(agents.len(), survivors, "live agents after settle");
    assert_eq!(
        l.surviving_agents.len(),
        survivors,
        "the ledger checked every survivor: {l:?}"
    );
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
    eprintln!(
        "{} {} robots {:?}: epoch {}, κ {}, settled in {} steps, max |mean - exact| {worst:e}",
        c.map,
        c.agents,
        c.faults,
        first.epoch(),
        first.model().kappa,
        l.settle_steps
    );
    first.model().kappa
}

/// Robots killed and never restarted by `c`'s fault plan.
fn kept_dead(c: &RunConfig) -> usize {
    let agent = |f: &FaultSpec, kill: bool| match f {
        FaultSpec::Kill(a) if kill => Some(a.agent),
        FaultSpec::Restart(a) if !kill => Some(a.agent),
        _ => None,
    };
    let killed: BTreeSet<_> = c.faults.iter().filter_map(|f| agent(f, true)).collect();
    let back: BTreeSet<_> = c.faults.iter().filter_map(|f| agent(f, false)).collect();
    killed.difference(&back).count()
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

/// An owner killed for good while the swarm is learning: its peers suspect it, its patch
/// goes to its backup, the epochs go on without its record, and after settling every
/// survivor holds one model whose exact solve — of every measurement the world handed out,
/// the dead robot's included — its means equal to 1e-6; the ledger loses nothing.
#[test]
fn an_owner_killed_for_good_while_learning_is_taken_over_and_the_survivors_are_exact() {
    let k = learned_and_exact(&config("cumberland", 8, 1500, &["kill:3@300"]));
    let h = learned_and_exact(&config("DIAG_labs", 6, 1500, &["kill:0@250"]));
    eprintln!("learned κ after a permanent kill: cumberland {k}, DIAG_labs {h}");
}
