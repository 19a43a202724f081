//! The MCAP recorder as an observer: [`ThreadedRecorder`] (its own writer thread, low
//! priority under `launch`, `FILE.partial` until the run finished) fed every frame. A full queue blocks the
//! run: a recording never drops a frame.

use std::path::Path;
use std::sync::Arc;

use anyhow::{Context, Result, anyhow};
use swarmrank_record::{
    ChunkCompression, QUEUE_FRAMES, RecordStats, Scene, StepFrame, ThreadedRecorder, WriterPriority,
};

use super::RunObserver;

pub struct McapObserver {
    /// `None` once finished.
    recorder: Option<ThreadedRecorder>,
    name: String,
    /// What was written, once finished.
    pub stats: Option<RecordStats>,
}

impl McapObserver {
    /// Starts `path` (as `path.partial` until the run finished), its writer at `priority`
    /// (low for `launch`, normal in process: see [`WriterPriority`]).
    pub fn create(
        path: &Path,
        priority: WriterPriority,
        compression: ChunkCompression,
    ) -> Result<McapObserver> {
        let name = path.display().to_string();
        let recorder = ThreadedRecorder::create_with(path, QUEUE_FRAMES, priority, compression)
            .with_context(|| format!("starting the recording {name}"))?;
        Ok(McapObserver {
            recorder: Some(recorder),
            name,
            stats: None,
        })
    }

    fn recorder(&mut self) -> Result<&mut ThreadedRecorder> {
        self.recorder
            .as_mut()
            .ok_or_else(|| anyhow!("the recording {} is already finished", self.name))
    }
}

impl RunObserver for McapObserver {
    fn scene(&mut self, scene: &Scene) -> Result<()> {
        let name = self.name.clone();
        self.recorder()?.scene(scene).with_context(|| name)
    }

    fn step(&mut self, frame: &Arc<StepFrame>) -> Result<()> {
        let name = self.name.clone();
        self.recorder()?
            .step(Arc::clone(frame))
            .with_context(|| name)
    }

    fn finish(&mut self, report: &serde_json::Value) -> Result<()> {
        let recorder = self
            .recorder
            .take()
            .ok_or_else(|| anyhow!("the recording {} is already finished", self.name))?;
        let stats = recorder
            .finish(Some(report))
            .with_context(|| format!("finishing the recording {}", self.name))?;
        self.stats = Some(stats);
        Ok(())
    }
}
