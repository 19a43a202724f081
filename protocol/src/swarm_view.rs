//! The swarm as an observer sees it through telemetry: each agent's latest snapshot and the
//! steps it was dead.
//!
//! An agent that did not report in a step did not change, so its previous snapshot is its
//! state at that step; a dead agent is left out from its death until its restart. The
//! coordinator's collector (figures) and the world process's stop at consensus both read the
//! swarm through this type, so they see the same agents with the same estimates at every step.

use crate::frames::Telemetry;
use swarmrank_agent::estimate::Estimate;
use swarmrank_agent::machine::{AgentCounters, EstimatorKind};

#[derive(Debug, Clone, Default)]
pub struct SwarmView {
    snapshots: Vec<Option<Telemetry>>,
    /// The step of each agent's snapshot.
    snapshot_step: Vec<u64>,
    /// Counters of incarnations that were killed (their work still happened).
    retired: Vec<AgentCounters>,
    /// Per agent: steps `[from, until)` it was dead (`until` None: still dead). A killed and
    /// restarted agent has a closed interval.
    dead: Vec<Vec<(u64, Option<u64>)>>,
}

impl SwarmView {
    pub fn new(agents: usize) -> SwarmView {
        SwarmView {
            snapshots: vec![None; agents],
            snapshot_step: vec![0; agents],
            retired: Vec::new(),
            dead: vec![Vec::new(); agents],
        }
    }

    pub fn agents(&self) -> usize {
        self.snapshots.len()
    }

    /// Leaves `agent` out of the views from `step` on (killed at `step`, or found dead).
    pub fn mark_dead_from(&mut self, agent: usize, step: u64) {
        if let Some(d) = self.dead.get_mut(agent)
            && d.last().is_none_or(|(_, until)| until.is_some())
        {
            d.push((step, None));
        }
    }

    /// `agent` counts again from `step` on (restarted at `step`).
    pub fn revive(&mut self, agent: usize, step: u64) {
        if let Some(d) = self.dead.get_mut(agent)
            && let Some(last) = d.last_mut()
            && last.1.is_none()
        {
            last.1 = Some(step.max(last.0));
        }
    }

    /// Whether `agent` is dead now (its last death has no restart).
    pub fn dead_now(&self, agent: usize) -> bool {
        self.dead
            .get(agent)
            .and_then(|d| d.last())
            .is_some_and(|(_, until)| until.is_none())
    }

    pub fn live_at(&self, agent: usize, step: u64) -> bool {
        self.dead.get(agent).is_some_and(|d| {
            !d.iter()
                .any(|&(from, until)| step >= from && until.is_none_or(|u| step < u))
        })
    }

    /// A new snapshot of `agent` at `step`; one of a new incarnation (the agent was restarted
    /// since the last snapshot) retires that snapshot's counters first. A snapshot of the
    /// same incarnation replaces the last — also one that arrives after its death was
    /// noticed (records lag behind the processes): its counters include the old ones, so
    /// retiring them would count them twice. Out-of-range agents are ignored (false).
    pub fn take(&mut self, agent: usize, step: u64, t: Telemetry) -> bool {
        if agent >= self.snapshots.len() {
            return false;
        }
        let before = self.snapshot_step[agent];
        let killed = self.dead[agent]
            .iter()
            .any(|&(_, until)| until.is_some_and(|u| before < u && u <= step));
        if killed && let Some(old) = self.snapshots[agent].take() {
            self.retired.push(old.counters);
        }
        self.snapshots[agent] = Some(t);
        self.snapshot_step[agent] = step;
        true
    }

    pub fn snapshot(&self, agent: usize) -> Option<&Telemetry> {
        self.snapshots.get(agent)?.as_ref()
    }

    /// Each live agent's estimates of `kind` at `step`, in agent order.
    pub fn views(&self, step: u64, kind: EstimatorKind) -> Vec<&[Estimate]> {
        self.live_snapshots(step)
            .map(|t| t.estimates(kind))
            .collect()
    }

    /// The snapshots of the agents live at `step`, in agent order.
    pub fn live_snapshots(&self, step: u64) -> impl Iterator<Item = &Telemetry> {
        self.live(step).map(|(_, t)| t)
    }

    /// [`SwarmView::live_snapshots`] with each agent's id.
    pub fn live(&self, step: u64) -> impl Iterator<Item = (usize, &Telemetry)> {
        self.snapshots
            .iter()
            .enumerate()
            .filter(move |(a, _)| self.live_at(*a, step))
            .filter_map(|(a, s)| Some((a, s.as_ref()?)))
    }

    /// The counters of every incarnation: the latest snapshots' and the retired ones.
    pub fn all_counters(&self) -> Vec<AgentCounters> {
        self.snapshots
            .iter()
            .flatten()
            .map(|t| t.counters)
            .chain(self.retired.iter().copied())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tel(m: f64) -> Telemetry {
        Telemetry {
            simple: vec![Estimate::Known { mean: m, var: 1.0 }],
            ..Telemetry::default()
        }
    }

    #[test]
    fn dead_agents_leave_the_views_until_their_restart() {
        let mut v = SwarmView::new(3);
        v.take(0, 1, tel(0.1));
        v.take(1, 1, tel(0.2));
        // Agent 2 never reported: not in the views.
        assert_eq!(v.views(1, EstimatorKind::Simple).len(), 2);
        v.mark_dead_from(1, 5);
        assert!(v.live_at(1, 4) && !v.live_at(1, 5) && v.dead_now(1));
        assert_eq!(v.views(6, EstimatorKind::Simple).len(), 1);
        v.revive(1, 9);
        assert!(!v.live_at(1, 8) && v.live_at(1, 9) && !v.dead_now(1));
        // The new incarnation's snapshot retires the old one's counters.
        v.take(1, 9, tel(0.3));
        assert_eq!(v.all_counters().len(), 3);
        assert!(!v.take(7, 9, tel(0.0)), "out of range is ignored");
    }

    fn counted(m: u64) -> Telemetry {
        let mut t = tel(0.0);
        t.counters.measurements_taken = m;
        t
    }

    fn taken(v: &SwarmView) -> u64 {
        v.all_counters().iter().map(|c| c.measurements_taken).sum()
    }

    #[test]
    fn a_late_snapshot_of_a_dead_incarnation_is_counted_once() {
        let mut v = SwarmView::new(2);
        v.take(0, 5, counted(3));
        v.take(1, 5, counted(2));
        // Agent 0 dies outside the plan; its death is noticed before the record of step 7,
        // which still carries its last telemetry (cumulative: 4 measurements).
        v.mark_dead_from(0, 6);
        v.take(0, 7, counted(4));
        assert_eq!(
            taken(&v),
            4 + 2,
            "the late snapshot replaces, it does not add"
        );
        // Restarted at 9: the new incarnation counts from zero, the old one's 4 stay.
        v.revive(0, 9);
        v.take(0, 9, counted(1));
        assert_eq!(taken(&v), 4 + 1 + 2);
        // A planned kill and restart with no late snapshot: retired once.
        v.mark_dead_from(1, 10);
        v.revive(1, 12);
        v.take(1, 12, counted(5));
        assert_eq!(taken(&v), 4 + 1 + 2 + 5);
    }
}
