//! The one writer of a run's result files, for `swarmrank run` and `swarmrank launch` alike:
//! `run.json`, `runs.csv`, `series.csv`, `calibration.csv` and `map.png` (the traces are streamed during the run
//! by [`super::CsvTrace`]). Both runtimes hand it the same report; `launch` adds its section
//! of run.json, so the two documents differ only there and in `runtime`.

use anyhow::Result;
use serde::Serialize;
use std::path::Path;

use super::run_json::{RunSummary, Versions, write_run_json};
use super::runs_csv::{runs_rows, write_calibration_csv, write_runs_csv, write_series_csv};
use crate::config::RunConfig;
use crate::figures::map_picture::{ImagePlacement, MapPicture, draw_map};
use crate::run::RunReport;
use crate::run::setup::{ResolvedRun, SetupSummary};

/// How a run was executed (run.json's `runtime`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Runtime {
    InProcess,
    MultiProcess,
}

impl Runtime {
    pub fn as_str(self) -> &'static str {
        match self {
            Runtime::InProcess => "in-process",
            Runtime::MultiProcess => "multi-process",
        }
    }
}

/// Everything the result files are made of.
pub struct RunFiles<'a, X: Serialize> {
    pub runtime: Runtime,
    pub cfg: &'a RunConfig,
    pub run: &'a ResolvedRun,
    pub setup: &'a SetupSummary,
    pub report: &'a RunReport,
    /// Sections of run.json beyond the shared document (flattened into it; `None`: none).
    pub extra: Option<&'a X>,
    /// Every robot's path (from the trace), for the picture.
    pub paths: &'a [Vec<(f64, f64)>],
    /// Draw `map.png`.
    pub picture: bool,
}

impl<X: Serialize> RunFiles<'_, X> {
    /// Writes the files into `out` (which exists).
    pub fn write(&self, out: &Path) -> Result<()> {
        let summary = RunSummary {
            runtime: self.runtime.as_str(),
            versions: Versions::current(),
            seed: self.cfg.seed,
            config: self.cfg,
            setup: self.setup,
            report: self.report,
        };
        write_run_json(&out.join("run.json"), &summary, self.extra)?;
        let rows = runs_rows(self.cfg, self.setup, self.report);
        write_runs_csv(&out.join("runs.csv"), &rows)?;
        write_series_csv(&out.join("series.csv"), self.report)?;
        write_calibration_csv(&out.join("calibration.csv"), self.report)?;
        if self.picture {
            self.draw(&out.join("map.png"))?;
        }
        Ok(())
    }

    fn draw(&self, path: &Path) -> Result<()> {
        let b = &self.run.bundle;
        let (cfg, setup) = (self.cfg, self.setup);
        let mut title = format!(
            "{} · {} · {} agents · seed {}",
            setup.map, cfg.patrol, cfg.agents, cfg.seed
        );
        if self.runtime == Runtime::MultiProcess {
            title.push_str(" · processes");
        }
        let mut pic = MapPicture::new(&b.graph, self.run.world.truth());
        pic.image = b.image.as_ref();
        pic.placement = Some(ImagePlacement::from_meta(&b.meta));
        pic.paths = self.paths;
        pic.title = Some(&title);
        draw_map(path, &pic)
    }
}
