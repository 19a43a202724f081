//! What the run's own thread keeps of a closed step for its observers: a compact copy
//! ([`StepSnapshot`]) of the live agents' estimate tables, positions, visits and the step's
//! rare events, made by [`StepCopy`].
//!
//! Why a copy and not the frame: building a [`swarmrank_record::StepFrame`] (the collective
//! per estimator, its ranking, the per-node values) costs more than a tenth of a step's own
//! instructions; copying the tables costs a few memcpys. A recorded run hands the copy to its
//! recording thread, which builds the frame there ([`super::FrameBuilder::build`]); snapshots
//! come back to be filled again, so a step allocates nothing once the queue is warm.

use std::ops::Range;

use swarmrank_agent::estimate::Estimate;
use swarmrank_record::{EventFrame, EventLevel, MetricsFrame, RobotPose, VisitFrame};
use swarmrank_sim_world::faults::{FaultAction, FaultEvent};

use crate::run::SeriesPoint;
use crate::run::swarm::ClosedStep;

/// One closed step as its observers need it (module docs).
#[derive(Debug, Default)]
pub struct StepSnapshot {
    pub step: u64,
    /// Every robot's position this step, its `alive` from the closed step.
    pub robots: Vec<RobotPose>,
    pub visits: Vec<VisitFrame>,
    /// The live agents, in the closed step's order.
    pub agents: Vec<u32>,
    /// Their estimate tables, back to back: agent by agent, each estimator in
    /// `EstimatorKind::ALL` order ([`Self::estimates_of`]).
    estimates: Vec<Estimate>,
    /// Where each (agent, estimator) table is in `estimates`.
    spans: Vec<Range<usize>>,
    pub metrics: Vec<MetricsFrame>,
    pub events: Vec<EventFrame>,
}

/// Estimators per agent in a [`ClosedStep`].
const ESTIMATORS: usize = 3;

impl StepSnapshot {
    /// Live agent number `a`'s table of estimator `k` (`EstimatorKind::ALL` order).
    pub fn estimates_of(&self, a: usize, k: usize) -> &[Estimate] {
        self.spans
            .get(a * ESTIMATORS + k)
            .and_then(|r| self.estimates.get(r.clone()))
            .unwrap_or_default()
    }
}

fn id(i: usize) -> u32 {
    u32::try_from(i).unwrap_or(u32::MAX)
}

/// Gathers positions and visits as the step runs, and copies the step when it closes.
#[derive(Debug, Default)]
pub struct StepCopy {
    robots: Vec<RobotPose>,
    visits: Vec<VisitFrame>,
}

impl StepCopy {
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

    /// Fills `s` (a reused snapshot: its buffers keep their capacity) with the step that
    /// closed; positions and visits since the last one go into it.
    pub fn close(&mut self, c: &ClosedStep<'_>, s: &mut StepSnapshot) {
        s.step = c.step;
        s.robots.clear();
        std::mem::swap(&mut s.robots, &mut self.robots);
        for r in &mut s.robots {
            r.alive = c.alive.get(r.robot as usize).copied().unwrap_or(false);
        }
        s.visits.clear();
        std::mem::swap(&mut s.visits, &mut self.visits);
        s.agents.clear();
        s.estimates.clear();
        s.spans.clear();
        for (a, tables) in c.agents {
            s.agents.push(id(*a));
            for t in tables {
                let start = s.estimates.len();
                s.estimates.extend_from_slice(t);
                s.spans.push(start..s.estimates.len());
            }
        }
        s.metrics.clear();
        s.metrics.extend(c.series.iter().map(metrics_frame));
        s.events.clear();
        s.events.extend(c.faults.iter().map(fault_event));
        s.events.extend(c.notes.iter().map(|n| EventFrame {
            level: EventLevel::Error,
            source: "process".into(),
            text: n.clone(),
        }));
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

#[cfg(test)]
mod tests {
    use super::*;

    fn known(mean: f64) -> Estimate {
        Estimate::Known { mean, var: 1.0 }
    }

    /// A reused snapshot holds exactly the step it was last filled with: each agent's tables
    /// in order, the positions with their `alive`, nothing left from the step before.
    #[test]
    fn a_refilled_snapshot_holds_only_the_new_step() {
        let (a, b, c) = ([known(1.0), known(2.0)], [known(3.0)], [Estimate::Unknown]);
        let mut copy = StepCopy::default();
        let mut s = StepSnapshot::default();
        copy.position(0, 1.0, 2.0, 3);
        copy.position(1, 4.0, 5.0, 6);
        copy.visit(1, 6, 0.5, 0.25);
        let agents = [(0, [&a[..], &b[..], &c[..]]), (1, [&c[..], &a[..], &b[..]])];
        let notes = ["agent 1 died".to_string()];
        copy.close(
            &ClosedStep {
                step: 7,
                agents: &agents,
                alive: &[true, false],
                series: &[],
                faults: &[],
                notes: &notes,
            },
            &mut s,
        );
        assert_eq!((s.step, s.agents.as_slice()), (7, &[0, 1][..]));
        assert_eq!(s.estimates_of(0, 0), &a);
        assert_eq!(s.estimates_of(1, 2), &b);
        assert_eq!(s.estimates_of(2, 0), &[] as &[Estimate]);
        assert_eq!(
            s.robots.iter().map(|r| r.alive).collect::<Vec<_>>(),
            [true, false]
        );
        assert_eq!((s.visits.len(), s.events.len()), (1, 1));

        copy.position(1, 0.0, 0.0, 1);
        let agents = [(1, [&b[..], &c[..], &a[..]])];
        copy.close(
            &ClosedStep {
                step: 8,
                agents: &agents,
                alive: &[false, true],
                series: &[],
                faults: &[],
                notes: &[],
            },
            &mut s,
        );
        assert_eq!((s.step, s.agents.as_slice()), (8, &[1][..]));
        assert_eq!(s.estimates_of(0, 2), &a);
        assert_eq!(s.estimates_of(1, 0), &[] as &[Estimate]);
        assert_eq!(s.robots.len(), 1);
        assert!(s.robots[0].alive);
        assert!(s.visits.is_empty() && s.events.is_empty());
    }
}
