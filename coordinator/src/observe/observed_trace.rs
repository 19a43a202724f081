//! A [`TraceSink`] that feeds the CSV trace as before and, beside it, copies each closed
//! step for the observers.

use anyhow::Result;
use swarmrank_sim_world::world::Measurement;

use super::{Observers, StepCopy};
use crate::run::TraceSink;
use crate::run::swarm::ClosedStep;

pub struct ObservedTrace<'a> {
    inner: &'a mut dyn TraceSink,
    copy: StepCopy,
    observers: &'a mut Observers,
}

impl<'a> ObservedTrace<'a> {
    pub fn new(inner: &'a mut dyn TraceSink, observers: &'a mut Observers) -> Self {
        ObservedTrace {
            inner,
            copy: StepCopy::default(),
            observers,
        }
    }
}

impl TraceSink for ObservedTrace<'_> {
    fn position(&mut self, step: u64, agent: usize, x: f64, y: f64, target: usize) -> Result<()> {
        self.copy.position(agent, x, y, target);
        self.inner.position(step, agent, x, y, target)
    }

    fn visit(&mut self, m: &Measurement, truth: f64, next: usize) -> Result<()> {
        self.copy.visit(m.agent, m.node, m.value, truth);
        self.inner.visit(m, truth, next)
    }

    fn wants_steps(&self) -> bool {
        !self.observers.is_empty() || self.inner.wants_steps()
    }

    fn step_closed(&mut self, closed: &ClosedStep<'_>) -> Result<()> {
        self.inner.step_closed(closed)?;
        if self.observers.is_empty() {
            return Ok(());
        }
        let mut snapshot = self.observers.spare();
        self.copy.close(closed, &mut snapshot);
        self.observers.step(snapshot)
    }
}
