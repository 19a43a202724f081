//! The MCAP recorder as an observer: written beside its final name and renamed into place
//! when the run finished, so a run that dies leaves no truncated file that looks whole.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use swarmrank_record::{McapRecorder, RecordStats, Scene, StepFrame};

use super::RunObserver;

pub struct McapObserver {
    path: PathBuf,
    partial: PathBuf,
    recorder: Option<McapRecorder<BufWriter<File>>>,
    /// What was written, once finished.
    pub stats: Option<RecordStats>,
}

impl McapObserver {
    /// Starts `path` (as `path.partial` until the run finished).
    pub fn create(path: &Path) -> Result<McapObserver> {
        let mut partial = path.as_os_str().to_owned();
        partial.push(".partial");
        let partial = PathBuf::from(partial);
        let recorder = McapRecorder::create(&partial)
            .with_context(|| format!("starting the recording {}", path.display()))?;
        Ok(McapObserver {
            path: path.to_path_buf(),
            partial,
            recorder: Some(recorder),
            stats: None,
        })
    }

    fn recorder(&mut self) -> Result<&mut McapRecorder<BufWriter<File>>> {
        self.recorder
            .as_mut()
            .with_context(|| format!("{} is already finished", self.path.display()))
    }
}

impl RunObserver for McapObserver {
    fn scene(&mut self, scene: &Scene) -> Result<()> {
        let path = self.path.display().to_string();
        self.recorder()?.scene(scene).with_context(|| path)
    }

    fn step(&mut self, frame: &StepFrame) -> Result<()> {
        let path = self.path.display().to_string();
        self.recorder()?.step(frame).with_context(|| path)
    }

    fn finish(&mut self, report: &serde_json::Value) -> Result<()> {
        let rec = self
            .recorder
            .take()
            .with_context(|| format!("{} is already finished", self.path.display()))?;
        let stats = rec
            .finish(Some(report))
            .with_context(|| self.path.display().to_string())?;
        std::fs::rename(&self.partial, &self.path)
            .with_context(|| format!("moving the recording to {}", self.path.display()))?;
        self.stats = Some(stats);
        Ok(())
    }
}
