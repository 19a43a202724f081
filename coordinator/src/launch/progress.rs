//! Live progress of a launch on a terminal: the step and each estimator's consensus.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressStyle};

use super::collector::Collector;

/// Live progress on a terminal: step and consensus per estimator.
pub struct Progress {
    bar: ProgressBar,
}

impl Progress {
    pub fn new(enabled: bool, steps: u64) -> Progress {
        let bar = if enabled && std::io::stderr().is_terminal() {
            let b = ProgressBar::new(steps);
            b.set_style(
                ProgressStyle::with_template("{bar:30} {pos}/{len} steps {elapsed_precise}  {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b
        } else {
            ProgressBar::hidden()
        };
        Progress { bar }
    }

    pub fn draw(&self, c: &Collector) {
        if self.bar.is_hidden() {
            return;
        }
        self.bar.set_position(c.last_step().unwrap_or(0));
        let status: Vec<String> = c
            .consensus_status()
            .iter()
            .map(|(k, s)| match s {
                Some(s) => format!("{} ✓{s}", k.as_str()),
                None => format!("{} …", k.as_str()),
            })
            .collect();
        self.bar.set_message(status.join("  "));
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
