//! The scene of a run on a map: the one builder for `run`/`launch` and the rover bridge.

use swarmrank_agent::machine::EstimatorKind;
use swarmrank_agent::map::MapBundle;

use crate::frame::{FRAME_FORMAT, MapImage, Scene, SceneNode, ValueUnit};

/// What a scene needs beyond the map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneParams {
    pub seed: u64,
    pub robots: usize,
    /// The step limit (0: none, a rover patrols until stopped).
    pub steps: u64,
    pub step_period_ns: u64,
    /// What the measured values are.
    pub unit: ValueUnit,
}

/// The scene of `bundle` with node `i`'s true severity `truth(i)` (NaN where unknown).
pub fn scene_of_map(bundle: &MapBundle, truth: impl Fn(usize) -> f64, p: SceneParams) -> Scene {
    let graph = &bundle.graph;
    let id = |i: usize| u32::try_from(i).unwrap_or(u32::MAX);
    Scene {
        format: FRAME_FORMAT,
        map: bundle.name.clone(),
        seed: p.seed,
        robots: id(p.robots),
        steps: p.steps,
        step_period_ns: p.step_period_ns,
        time_base: crate::time_origin::TimeBase::FIXED,
        unit: p.unit,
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
                truth: truth(n.id),
            })
            .collect(),
        edges: graph.edges().iter().map(|e| [id(e.a), id(e.b)]).collect(),
        image: bundle.image.as_ref().map(|img| MapImage {
            width: img.width,
            height: img.height,
            resolution_m: bundle.meta.resolution,
            origin_x: bundle.meta.origin[0],
            origin_y: bundle.meta.origin[1],
            pixels: img.pixels.clone(),
        }),
    }
}
