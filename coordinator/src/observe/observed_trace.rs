//! A [`TraceSink`] that feeds the CSV trace as before and, beside it, builds frames for the
//! observers.

use anyhow::Result;
use swarmrank_sim_world::world::Measurement;

use super::{FrameBuilder, Observers};
use crate::run::TraceSink;
use crate::run::swarm::ClosedStep;

pub struct ObservedTrace<'a> {
    inner: &'a mut dyn TraceSink,
    builder: FrameBuilder,
    observers: &'a mut Observers,
}

impl<'a> ObservedTrace<'a> {
    pub fn new(
        inner: &'a mut dyn TraceSink,
        builder: FrameBuilder,
        observers: &'a mut Observers,
    ) -> Self {
        ObservedTrace {
            inner,
            builder,
            observers,
        }
    }
}

impl TraceSink for ObservedTrace<'_> {
    fn position(&mut self, step: u64, agent: usize, x: f64, y: f64, target: usize) -> Result<()> {
        self.builder.position(agent, x, y, target);
        self.inner.position(step, agent, x, y, target)
    }

    fn visit(&mut self, m: &Measurement, truth: f64, next: usize) -> Result<()> {
        self.builder.visit(m.agent, m.node, m.value, truth);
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
        let frame = std::sync::Arc::new(self.builder.close(closed));
        self.observers.step(&frame)
    }
}
