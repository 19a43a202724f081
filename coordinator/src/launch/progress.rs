//! A launch's progress: the step the collector has reached and each estimator's consensus,
//! through the shared [`crate::progress::Progress`] (a bar on a terminal, plain lines
//! otherwise), with the unplanned deaths seen so far.

use super::collector::Collector;
use crate::progress::{self, consensus_note};

/// Live progress of a launch.
pub struct Progress {
    inner: progress::Progress,
}

impl Progress {
    pub fn new(enabled: bool, steps: u64) -> Progress {
        Progress {
            inner: progress::Progress::new("launch", "steps", steps, enabled),
        }
    }

    /// `deaths`: agents that died outside the plan so far (the problems a watcher can act on
    /// before the run's end; the full list is run.json's `launch.problems`).
    pub fn draw(&self, c: &Collector, deaths: usize) {
        let mut note = consensus_note(&c.consensus_status());
        if deaths > 0 {
            note.push_str(&format!("  {deaths} unplanned deaths so far"));
        }
        self.inner.set(c.last_step().unwrap_or(0), &note);
    }

    /// Ends at the step the collector reached.
    pub fn finish(&self, c: &Collector) {
        self.inner.finish_at(c.last_step().unwrap_or(0));
    }
}
