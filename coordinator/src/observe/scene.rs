//! The scene of a resolved run: map image, patrol graph with true severities, team, estimators.

use swarmrank_agent::machine::EstimatorKind;
use swarmrank_record::{FRAME_FORMAT, MapImage, Scene, SceneNode};

use crate::run::ResolvedRun;

/// Recording time of one step. The world has no clock of its own (a robot moves one cell per
/// step), and a recording must not depend on the wall clock; one second per step keeps
/// Foxglove's timeline readable as "seconds = steps".
pub const STEP_PERIOD_NS: u64 = 1_000_000_000;

pub fn scene_of(run: &ResolvedRun) -> Scene {
    let graph = &run.bundle.graph;
    let truth = run.world.truth();
    let id = |i: usize| u32::try_from(i).unwrap_or(u32::MAX);
    Scene {
        format: FRAME_FORMAT,
        map: run.bundle.name.clone(),
        seed: run.config.seed,
        robots: id(run.config.agents),
        steps: run.config.steps,
        step_period_ns: STEP_PERIOD_NS,
        estimators: EstimatorKind::ALL
            .iter()
            .map(|k| k.as_str().to_string())
            .collect(),
        nodes: graph
            .nodes()
            .iter()
            .map(|n| SceneNode {
                id: id(n.id),
                x: n.x,
                y: n.y,
                truth: truth.get(n.id).copied().unwrap_or(f64::NAN),
            })
            .collect(),
        edges: graph.edges().iter().map(|e| [id(e.a), id(e.b)]).collect(),
        image: run.bundle.image.as_ref().map(|img| MapImage {
            width: img.width,
            height: img.height,
            resolution_m: run.bundle.meta.resolution,
            origin_x: run.bundle.meta.origin[0],
            origin_y: run.bundle.meta.origin[1],
            pixels: img.pixels.clone(),
        }),
    }
}
