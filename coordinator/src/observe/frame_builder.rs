//! Builds each step's [`StepFrame`] from its [`StepSnapshot`]: the collective estimate and
//! ranking per estimator, and every few steps each robot's own values. It runs on the
//! recording thread when only a recording watches, on the run's thread for the live view.

use swarmrank_agent::estimate::Estimate;
use swarmrank_agent::machine::EstimatorKind;
use swarmrank_record::{StepFrame, estimator_frame_after};

use super::snapshot::StepSnapshot;
use crate::run::evaluation::collective;

/// How often the frames carry every robot's own estimates (the collective and the ranking
/// are in every frame). Each robot's estimates are most of a frame's bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameCadence {
    /// Every this many steps (0: never).
    pub robot_estimates_every: u64,
}

impl Default for FrameCadence {
    fn default() -> Self {
        FrameCadence {
            robot_estimates_every: 10,
        }
    }
}

pub struct FrameBuilder {
    nodes: usize,
    cadence: FrameCadence,
    /// Per estimator, the ranking of the last frame: the next frame's hint (see
    /// [`swarmrank_record::order_by_mean_hinted`]).
    rankings: [Vec<u32>; 3],
}

impl FrameBuilder {
    pub fn new(nodes: usize, cadence: FrameCadence) -> FrameBuilder {
        FrameBuilder {
            nodes,
            cadence,
            rankings: Default::default(),
        }
    }

    /// The frame of a closed step, from its snapshot. Frames must be built in step order
    /// (each ranking starts from the last one's order; the result does not depend on it).
    pub fn build(&mut self, s: &StepSnapshot) -> StepFrame {
        let every = self.cadence.robot_estimates_every;
        let with_robots = every > 0 && s.step.is_multiple_of(every);
        let estimates = EstimatorKind::ALL
            .iter()
            .enumerate()
            .map(|(k, kind)| {
                let views: Vec<&[Estimate]> =
                    (0..s.agents.len()).map(|a| s.estimates_of(a, k)).collect();
                let coll = collective(&views, self.nodes);
                let own: Vec<(u32, &[Estimate])> = s.agents.iter().copied().zip(views).collect();
                let robots = with_robots.then_some(own.as_slice());
                let frame = estimator_frame_after(kind.as_str(), &coll, robots, &self.rankings[k]);
                self.rankings[k].clone_from(&frame.ranking);
                frame
            })
            .collect();
        StepFrame {
            step: s.step,
            robots: s.robots.clone(),
            visits: s.visits.clone(),
            estimates,
            metrics: s.metrics.clone(),
            events: s.events.clone(),
            readings: Vec::new(),
        }
    }
}
