//! What the live view's page receives, as JSON: the scene with its colour map, frames with
//! the visits so far, history items, and run.json with how the run ended. The page reads
//! exactly these shapes (`page.html`).

use serde::Serialize;
use swarmrank_record::{
    EstimatorFrame, EventFrame, MetricsFrame, RobotPose, Scene, StepFrame, VisitFrame,
};

use crate::figures::palette::{self, ColourMap};
use crate::launch::problems::{RunEnd, end_of_run_json};

/// A frame as the page draws it: no per-robot estimates (the page shows the collective),
/// metrics and events travel as history.
#[derive(Serialize)]
struct PageFrame<'a> {
    step: u64,
    robots: &'a [RobotPose],
    visits: &'a [VisitFrame],
    /// Per node: measurements taken there up to this step.
    visit_counts: &'a [u64],
    /// The colour scale `[lo, hi]` of this frame's estimates, when the scene has no true
    /// values to set it (a rover: no ground truth); `None`: the scene's colour map's.
    colour_scale: Option<(f64, f64)>,
    estimates: Vec<PageEstimates<'a>>,
}

/// The scene as the page gets it: with the colour map of its true values.
#[derive(Serialize)]
struct PageScene<'a> {
    #[serde(flatten)]
    scene: &'a Scene,
    colour_map: ColourMap,
}

/// run.json as the page gets it: with how the run ended.
#[derive(Serialize)]
struct PageReport<'a> {
    /// `None` when run.json's launch section does not read back (then `end_error` says why).
    end: Option<RunEnd>,
    end_error: Option<String>,
    #[serde(flatten)]
    run: &'a serde_json::Value,
}

#[derive(Serialize)]
struct PageEstimates<'a> {
    estimator: &'a str,
    mean: &'a [Option<f64>],
    var: &'a [Option<f64>],
    ranking: &'a [u32],
    unknown: &'a [u32],
}

#[derive(Serialize)]
struct HistoryItem<'a> {
    step: u64,
    metrics: &'a [MetricsFrame],
    events: &'a [EventFrame],
}

/// The scene, with the colour map `map.png` gives its true values.
pub fn scene(scene: &Scene) -> String {
    let page = PageScene {
        scene,
        colour_map: ColourMap::for_values(scene.nodes.iter().map(|n| n.truth)),
    };
    serde_json::to_string(&page).unwrap_or_else(|_| "null".into())
}

/// run.json, with how the run ended by the exit code's rule.
pub fn report(report: &serde_json::Value) -> String {
    let (end, end_error) = match end_of_run_json(report) {
        Ok(e) => (Some(e), None),
        Err(e) => (None, Some(e)),
    };
    let page = PageReport {
        end,
        end_error,
        run: report,
    };
    serde_json::to_string(&page).unwrap_or_default()
}

/// A frame's metrics and events (kept whole by the hub).
pub fn history(f: &StepFrame) -> String {
    let h = HistoryItem {
        step: f.step,
        metrics: &f.metrics,
        events: &f.events,
    };
    serde_json::to_string(&h).unwrap_or_default()
}

/// A frame as the page draws it, with each node's `visit_counts` so far; `truth_known`:
/// whether the scene's true values set the colour scale.
pub fn frame(f: &StepFrame, visit_counts: &[u64], truth_known: bool) -> String {
    let estimates = f.estimates.iter().map(page_estimates).collect();
    // Without truth, every estimator's means on one scale (switching estimators keeps it).
    let colour_scale = (!truth_known).then(|| {
        let means = f.estimates.iter().flat_map(|e| e.collective.mean.iter());
        palette::severity_scale(means.map(|m| m.unwrap_or(f64::NAN)))
    });
    let pf = PageFrame {
        step: f.step,
        robots: &f.robots,
        visits: &f.visits,
        visit_counts,
        colour_scale,
        estimates,
    };
    serde_json::to_string(&pf).unwrap_or_default()
}

fn page_estimates(e: &EstimatorFrame) -> PageEstimates<'_> {
    PageEstimates {
        estimator: &e.estimator,
        mean: &e.collective.mean,
        var: &e.collective.var,
        ranking: &e.ranking,
        unknown: &e.unknown,
    }
}
