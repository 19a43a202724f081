//! `trace.csv` (every robot's position every `trace_every` steps) and `visits.csv` (every
//! visit with its measurement; a superset of patrolling_sim's `_idleness.csv`).

use anyhow::{Context, Result};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use swarmrank_sim_world::world::Measurement;

use crate::run::TraceSink;

pub struct CsvTrace {
    positions: csv::Writer<BufWriter<File>>,
    visits: csv::Writer<BufWriter<File>>,
    /// Robots' paths in metres, kept for the map picture.
    pub paths: Vec<Vec<(f64, f64)>>,
}

fn writer(path: &Path, header: &[&str]) -> Result<csv::Writer<BufWriter<File>>> {
    let f = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = csv::Writer::from_writer(BufWriter::new(f));
    w.write_record(header)?;
    Ok(w)
}

impl CsvTrace {
    pub fn create(dir: &Path, agents: usize) -> Result<Self> {
        Ok(CsvTrace {
            positions: writer(
                &dir.join("trace.csv"),
                &["step", "robot", "x_m", "y_m", "target"],
            )?,
            visits: writer(
                &dir.join("visits.csv"),
                &["step", "robot", "node", "value", "true_value", "next"],
            )?,
            paths: vec![Vec::new(); agents],
        })
    }

    pub fn finish(mut self) -> Result<Vec<Vec<(f64, f64)>>> {
        self.positions.flush().context("writing trace.csv")?;
        self.visits.flush().context("writing visits.csv")?;
        Ok(self.paths)
    }
}

impl TraceSink for CsvTrace {
    fn position(&mut self, step: u64, agent: usize, x: f64, y: f64, target: usize) -> Result<()> {
        if let Some(p) = self.paths.get_mut(agent) {
            p.push((x, y));
        }
        self.positions
            .write_record([
                step.to_string(),
                agent.to_string(),
                format!("{x:.3}"),
                format!("{y:.3}"),
                target.to_string(),
            ])
            .context("writing trace.csv")
    }

    fn visit(&mut self, m: &Measurement, truth: f64, next: usize) -> Result<()> {
        self.visits
            .write_record([
                m.step.to_string(),
                m.agent.to_string(),
                m.node.to_string(),
                format!("{}", m.value),
                format!("{truth}"),
                next.to_string(),
            ])
            .context("writing visits.csv")
    }
}
