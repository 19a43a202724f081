//! The scene of a resolved run: map image, patrol graph with true severities, team, estimators.

use swarmrank_record::{Scene, SceneParams, ValueUnit, scene_of_map};

use crate::run::ResolvedRun;

/// Recording time of one step. The world has no clock of its own (a robot moves one cell per
/// step), and a recording must not depend on the wall clock; one second per step keeps
/// Foxglove's timeline readable as "seconds = steps".
pub const STEP_PERIOD_NS: u64 = 1_000_000_000;

pub fn scene_of(run: &ResolvedRun) -> Scene {
    let truth = run.world.truth();
    let params = SceneParams {
        seed: run.config.seed,
        robots: run.config.agents,
        steps: run.config.steps,
        step_period_ns: STEP_PERIOD_NS,
        unit: ValueUnit::Severity,
    };
    scene_of_map(
        &run.bundle,
        |i| truth.get(i).copied().unwrap_or(f64::NAN),
        params,
    )
}
