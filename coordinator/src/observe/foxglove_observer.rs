//! The live Foxglove server as an observer: every frame goes to a [`Recorder`] on its own
//! thread whose sink is the server ([`swarmrank_record::foxglove_live`]), so the Foxglove app
//! sees the channels and messages a recording holds. Unlike a recording it may drop: a frame
//! that finds the queue full is counted and left out, and the run never waits for a viewer.

use std::sync::Arc;

use anyhow::{Context, Result, anyhow};
use swarmrank_record::{LiveServer, Recorder, Scene, StepFrame, ThreadedRecorder, WriterPriority};

use super::RunObserver;

/// Frames queued in front of the server at most (then frames are dropped, never waited for).
const QUEUE_FRAMES: usize = 256;

pub struct FoxgloveObserver {
    /// `None` once finished.
    thread: Option<ThreadedRecorder>,
    /// Kept so the server outlives the run's frames.
    _server: Arc<LiveServer>,
    /// Frames left out because the queue was full.
    pub dropped: u64,
}

impl FoxgloveObserver {
    /// Feeds `server` from a thread at `priority` (as a recording's writer).
    pub fn new(server: &Arc<LiveServer>, priority: WriterPriority) -> Result<FoxgloveObserver> {
        let recorder = Recorder::to_sink(server.sink());
        let thread = ThreadedRecorder::spawn(recorder, "foxglove-live", QUEUE_FRAMES, priority)
            .context("starting the Foxglove server's writer thread")?;
        Ok(FoxgloveObserver {
            thread: Some(thread),
            _server: Arc::clone(server),
            dropped: 0,
        })
    }

    fn thread(&mut self) -> Result<&mut ThreadedRecorder> {
        self.thread
            .as_mut()
            .ok_or_else(|| anyhow!("the Foxglove server's feed is already finished"))
    }
}

impl RunObserver for FoxgloveObserver {
    fn scene(&mut self, scene: &Scene) -> Result<()> {
        self.thread()?
            .scene(scene)
            .context("the Foxglove server's feed")
    }

    fn step(&mut self, frame: &Arc<StepFrame>) -> Result<()> {
        let queued = self
            .thread()?
            .try_step(Arc::clone(frame))
            .context("the Foxglove server's feed")?;
        if !queued {
            self.dropped += 1;
        }
        Ok(())
    }

    fn finish(&mut self, report: &serde_json::Value) -> Result<()> {
        let thread = self
            .thread
            .take()
            .ok_or_else(|| anyhow!("the Foxglove server's feed is already finished"))?;
        thread
            .finish(Some(report))
            .context("finishing the Foxglove server's feed")?;
        if self.dropped > 0 {
            eprintln!(
                "foxglove: {} frames were left out (the server's queue was full)",
                self.dropped
            );
        }
        Ok(())
    }
}
