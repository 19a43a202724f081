//! Fusion mode `gbp` in the in-process swarm: robots exchange GBP messages through the world's
//! channel model. On the ideal channel, once the patrol stops and the settle phase has let the
//! messages run, every robot's means equal the exact solve of *all* measurements (to 1e-6),
//! also after a robot was killed and restarted from its journal; the ledger, checked against
//! the robots that must hold each measurement, loses nothing; a learned κ and a robust
//! kernel are accepted, pose-aware attribution with pose error refused.

use swarmrank_coordinator::config::{FusionMode, KappaSetting, RunConfig};
use swarmrank_coordinator::run::{NoTrace, RunReport, Swarm, resolve};
use swarmrank_sim_world::faults::parse_fault_flag;

fn config(map: &str, agents: usize, steps: u64, faults: &[&str]) -> RunConfig {
    let mut c = RunConfig {
        map: map.into(),
        agents,
        steps,
        ..RunConfig::default()
    };
    c.estimators.fusion = FusionMode::Gbp;
    c.estimators.smoothness_kappa = KappaSetting::Fixed(450.0);
    c.consensus.stop_at_consensus = false;
    c.consensus.series_every = 0;
    c.faults = faults
        .iter()
        .map(|f| parse_fault_flag(f).expect("valid flag"))
        .collect();
    c.validate().expect("valid config");
    c
}

/// Runs to the end and the settle phase, then reports as of after settling. The settle
/// phase must have ended on its own (everything held, GBP quiet), before its bound.
fn settled(c: &RunConfig) -> (RunReport, RunReport) {
    let mut swarm = Swarm::new(resolve(c).expect("resolves")).expect("swarm");
    let at_stop = swarm.run_to_end(&mut NoTrace, |_| {}).expect("runs");
    let after = swarm.report();
    let l = at_stop.ledger.as_ref().expect("ledger");
    assert!(
        l.settle_steps > 0 && l.settle_steps < c.settle_max_steps,
        "the settle phase ran {} of at most {} steps",
        l.settle_steps,
        c.settle_max_steps
    );
    // run.json's after-settle figures are the settled swarm's.
    let a = at_stop.fusion_after_settle.as_ref().expect("after settle");
    assert_eq!(
        a.max_abs_error_vs_centralised,
        after.fusion.max_abs_error_vs_centralised
    );
    assert_eq!(
        a.kendall_vs_centralised_min,
        after.fusion.kendall_vs_centralised_min
    );
    (at_stop, after)
}

fn assert_exact(r: &RunReport, what: &str) {
    let f = &r.fusion;
    assert_eq!(f.mode, FusionMode::Gbp);
    let err = f.max_abs_error_vs_centralised.expect("some node known");
    assert!(err <= 1e-6, "{what}: max |mean - exact| = {err:e}");
    assert_eq!(f.kendall_vs_centralised_min, Some(1.0), "{what}");
    let l = r.ledger.as_ref().expect("ledger");
    assert!(l.measurements_taken > 0);
    assert_eq!(l.measurements_lost, 0, "{what}: {l:?}");
}

#[test]
fn cumberland_settles_on_the_centralised_solve_also_after_a_restart() {
    let (at_stop, settled_r) = settled(&config("cumberland", 8, 600, &[]));
    assert!(at_stop.fusion.bytes_per_robot_step_mean > 0.0);
    assert!(at_stop.fusion.peak_state_bytes_per_robot > 0);
    // The statistics mode `gbp` holds besides its fusion state are reported beside it, and
    // are sparse: below the dense R × N table the replica holds.
    let table = 8 * 40 * std::mem::size_of::<swarmrank_agent::estimate::Entry>() as u64;
    let held = at_stop.fusion.peak_table_bytes_per_robot;
    assert!(held > 0 && held < table, "{held} vs dense {table}");
    assert_exact(&settled_r, "cumberland");

    let faults = ["kill:3@200", "restart:3@260"];
    let (_, r) = settled(&config("cumberland", 8, 600, &faults));
    assert_exact(&r, "cumberland, robot 3 restarted");
}

#[test]
fn broughton_with_a_larger_team_settles_on_the_centralised_solve() {
    let (_, r) = settled(&config(
        "broughton",
        20,
        800,
        &["kill:0@300", "restart:0@400"],
    ));
    assert_exact(&r, "broughton");
}

#[test]
fn a_learned_kappa_and_a_robust_kernel_are_accepted_with_gbp() {
    let mut c = config("cumberland", 8, 100, &[]);
    c.estimators.smoothness_kappa = KappaSetting::default();
    c.estimators.robust = swarmrank_coordinator::config::RobustName::Huber;
    c.validate()
        .expect("mode gbp learns κ by epochs and re-weighs rows at their owners");
    c.pose.sigma_m = 0.5;
    c.estimators.attribution = swarmrank_agent::estimate::Attribution::PoseAware;
    let e = c.validate().expect_err("pose-aware refused").to_string();
    // The one home's refusal names what mode gbp needs and the key it was read from.
    let needs = swarmrank_agent::estimate::GbpUnsupported::PoseAware.describe();
    assert!(e.contains(needs), "{e}");
    assert!(e.contains("`estimators.attribution`"), "{e}");
}

#[test]
fn replica_runs_report_their_fusion_figures_too() {
    let mut c = config("cumberland", 8, 400, &[]);
    c.estimators.fusion = FusionMode::Replica;
    let (at_stop, _) = settled(&c);
    let f = &at_stop.fusion;
    assert_eq!(f.mode, FusionMode::Replica);
    assert_eq!(
        f.peak_table_bytes_per_robot, 0,
        "the table is the replica's state"
    );
    assert!(f.bytes_per_robot_step_mean > 0.0 && f.bytes_per_robot_step_max > 0.0);
    assert!(f.kendall_vs_centralised_mean.is_some());
}

/// Half the messages lost until the last step: the settle phase (still losing half) ends on
/// its own once every owner holds every factor it must and the GBP messages stopped
/// changing anything, before the bound, with nothing lost.
#[test]
fn at_half_loss_the_settle_phase_ends_before_its_bound_with_nothing_lost() {
    let mut c = config("cumberland", 8, 500, &[]);
    c.comms.loss = 0.5;
    // A step of latency, so the last steps' messages are still travelling at the stop (mode
    // gbp's exchange rounds deliver a latency-free message within its own step).
    c.comms.latency_steps = 1;
    c.validate().expect("valid config");
    let (at_stop, after) = settled(&c);
    let l = at_stop.ledger.as_ref().expect("ledger");
    assert!(l.measurements_taken > 0);
    assert!(
        l.measurements_pending_at_stop > Some(0),
        "nothing was pending at the stop: {l:?}"
    );
    assert_eq!(l.measurements_lost, 0, "{l:?}");
    assert!(after.fusion.max_abs_error_vs_centralised.is_some());
}

/// An owner killed for good: once its peers suspect it, its patch goes to its backup, which
/// held its own factors; after settling every survivor's means are the centralised solve of
/// *all* measurements (the dead robot's included) and the ledger — measurer, owner, backup
/// among the survivors — loses nothing.
#[test]
fn an_owner_killed_for_good_is_taken_over_and_loses_no_measurement() {
    let (_, r) = settled(&config("cumberland", 8, 1500, &["kill:3@300"]));
    assert_exact(&r, "cumberland, robot 3 killed for good");
    let l = r.ledger.as_ref().expect("ledger");
    assert_eq!(l.surviving_agents.len(), 7, "{l:?}");
}

/// The same on a map these tests were not tuned on, and with the owner restarted after its
/// patch was taken over (it gets it back).
#[test]
fn a_held_out_map_is_exact_after_a_takeover_and_after_the_owner_restarts() {
    let (_, r) = settled(&config("DIAG_floor1", 12, 1200, &["kill:0@200"]));
    assert_exact(&r, "DIAG_floor1, robot 0 killed for good");
    let faults = ["kill:0@200", "restart:0@700"];
    let (_, r) = settled(&config("DIAG_floor1", 12, 1200, &faults));
    assert_exact(&r, "DIAG_floor1, robot 0 restarted after the takeover");
    let faults = ["kill:3@200", "restart:3@600"];
    let (_, r) = settled(&config("cumberland", 8, 1000, &faults));
    assert_exact(&r, "cumberland, robot 3 restarted after the takeover");
}
