//! Builds each step's [`StepFrame`] from what the run already computes.

use swarmrank_agent::estimate::Estimate;
use swarmrank_agent::machine::EstimatorKind;
use swarmrank_record::{
    EventFrame, EventLevel, MetricsFrame, RobotPose, StepFrame, VisitFrame, estimator_frame_after,
};
use swarmrank_sim_world::faults::{FaultAction, FaultEvent};

use crate::run::SeriesPoint;
use crate::run::evaluation::collective;
use crate::run::swarm::ClosedStep;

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
    robots: Vec<RobotPose>,
    visits: Vec<VisitFrame>,
    /// Per estimator, the ranking of the last frame: the next frame's hint (see
    /// [`swarmrank_record::order_by_mean_hinted`]).
    rankings: [Vec<u32>; 3],
}

fn id(i: usize) -> u32 {
    u32::try_from(i).unwrap_or(u32::MAX)
}

impl FrameBuilder {
    pub fn new(nodes: usize, cadence: FrameCadence) -> FrameBuilder {
        FrameBuilder {
            nodes,
            cadence,
            robots: Vec::new(),
            visits: Vec::new(),
            rankings: Default::default(),
        }
    }

    pub fn position(&mut self, agent: usize, x: f64, y: f64, target: usize) {
        self.robots.push(RobotPose {
            robot: id(agent),
            x,
            y,
            target: id(target),
            alive: true,
        });
    }

    pub fn visit(&mut self, agent: usize, node: usize, value: f64, truth: f64) {
        self.visits.push(VisitFrame {
            robot: id(agent),
            node: id(node),
            value,
            truth,
        });
    }

    /// The frame of the step that closed; positions and visits since the last one go into it.
    pub fn close(&mut self, c: &ClosedStep<'_>) -> StepFrame {
        let mut robots = std::mem::take(&mut self.robots);
        for r in &mut robots {
            r.alive = c.alive.get(r.robot as usize).copied().unwrap_or(false);
        }
        let every = self.cadence.robot_estimates_every;
        let with_robots = every > 0 && c.step.is_multiple_of(every);
        let estimates = EstimatorKind::ALL
            .iter()
            .enumerate()
            .map(|(k, kind)| {
                let views: Vec<&[Estimate]> = c.agents.iter().map(|(_, e)| e[k]).collect();
                let coll = collective(&views, self.nodes);
                let own: Vec<(u32, &[Estimate])> =
                    c.agents.iter().map(|(a, e)| (id(*a), e[k])).collect();
                let robots = with_robots.then_some(own.as_slice());
                let frame = estimator_frame_after(kind.as_str(), &coll, robots, &self.rankings[k]);
                self.rankings[k].clone_from(&frame.ranking);
                frame
            })
            .collect();
        let mut events: Vec<EventFrame> = c.faults.iter().map(fault_event).collect();
        events.extend(c.notes.iter().map(|n| EventFrame {
            level: EventLevel::Error,
            source: "process".into(),
            text: n.clone(),
        }));
        StepFrame {
            step: c.step,
            robots,
            visits: std::mem::take(&mut self.visits),
            estimates,
            metrics: c.series.iter().map(metrics_frame).collect(),
            events,
        }
    }
}

fn fault_event(e: &FaultEvent) -> EventFrame {
    let level = match e.action {
        FaultAction::Restart { .. }
        | FaultAction::Resume { .. }
        | FaultAction::PartitionHeal { .. }
        | FaultAction::SensorClear { .. } => EventLevel::Info,
        _ => EventLevel::Warning,
    };
    EventFrame {
        level,
        source: "fault".into(),
        text: e.action.to_string(),
    }
}

fn metrics_frame(p: &SeriesPoint) -> MetricsFrame {
    MetricsFrame {
        estimator: p.estimator.to_string(),
        max_std: p.max_std,
        unknown_entries: p.unknown_entries as u64,
        mse_sum: p.mse_sum,
        spearman: p.spearman,
        kendall: p.kendall,
        topk_precision: p.topk_precision,
    }
}
