//! `run.json`: the configuration, the resolved setup and every figure of one run.

use anyhow::{Context, Result};
use serde::Serialize;
use std::path::Path;

use crate::config::RunConfig;
use crate::run::RunReport;
use crate::run::setup::SetupSummary;

#[derive(Debug, Serialize)]
pub struct Versions {
    pub swarmrank: &'static str,
    pub wire_protocol: u16,
}

impl Versions {
    pub fn current() -> Self {
        Versions {
            swarmrank: env!("CARGO_PKG_VERSION"),
            wire_protocol: swarmrank_agent::wire::PROTOCOL_VERSION,
        }
    }
}

#[derive(Debug, Serialize)]
pub struct RunSummary<'a> {
    /// How the run was executed: `in-process` or `multi-process`.
    pub runtime: &'static str,
    pub versions: Versions,
    pub seed: u64,
    pub config: &'a RunConfig,
    pub setup: &'a SetupSummary,
    pub report: &'a RunReport,
}

#[derive(Serialize)]
struct Document<'a, X: Serialize> {
    #[serde(flatten)]
    summary: &'a RunSummary<'a>,
    #[serde(flatten)]
    extra: Option<&'a X>,
}

/// Writes `summary`, with the sections of `extra` (a struct, flattened) after it.
pub fn write_run_json<X: Serialize>(
    path: &Path,
    summary: &RunSummary<'_>,
    extra: Option<&X>,
) -> Result<()> {
    let doc = Document { summary, extra };
    let mut text = serde_json::to_string_pretty(&doc).context("serialising run.json")?;
    text.push('\n');
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}
