//! The MCAP recording of `run` and `launch`: a recording thread of its own (the record
//! crate's [`ThreadedRecorder`]) that builds each step's frame from the run's
//! [`StepSnapshot`] and writes it into an [`McapFile`] (`FILE.partial` until the run
//! finished). Under `launch` it runs at low priority (see [`WriterPriority`]); the run's own
//! thread only copies the step.
//!
//! The queue is bounded: when the thread falls [`QUEUE_FRAMES`] steps behind, the run waits
//! (a recording never drops a frame). A snapshot of 8 agents on a 40-node map is about 23 kB
//! (8 × 3 tables × 40 estimates of 24 bytes), so a full queue holds about 24 MB. Used
//! snapshots come back through a second channel to be filled again. With the live view
//! watching too, the frame is built on the run's thread (the view needs it there) and the
//! thread is given the frame instead.

use std::path::Path;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};

use anyhow::{Context, Result, anyhow};
use swarmrank_record::{
    ChunkCompression, FrameWriter, McapFile, QUEUE_FRAMES, RecordError, RecordStats, Scene,
    StepFrame, ThreadedRecorder, WriterPriority,
};

use super::{FrameBuilder, StepSnapshot};

/// A step as the run's thread hands it over.
enum ObservedStep {
    /// Copied only: the recording thread builds the frame.
    Snapshot(Box<StepSnapshot>),
    /// Built already (for the live view).
    Frame(Arc<StepFrame>),
}

/// The recording thread's writer: the file, and the builder of frames from snapshots.
struct SnapshotRecording {
    file: McapFile,
    builder: FrameBuilder,
    /// Snapshots done with, back to the run's thread.
    spare: Sender<Box<StepSnapshot>>,
}

impl FrameWriter for SnapshotRecording {
    type Step = ObservedStep;

    fn scene(&mut self, scene: &Scene) -> Result<(), RecordError> {
        self.file.scene(scene)
    }

    fn step(&mut self, step: ObservedStep) -> Result<(), RecordError> {
        match step {
            ObservedStep::Snapshot(s) => {
                self.file.step(&self.builder.build(&s))?;
                // The run may have finished already; the snapshot is then just dropped.
                let _ = self.spare.send(s);
                Ok(())
            }
            ObservedStep::Frame(f) => self.file.step(&f),
        }
    }

    fn finish(self, report: Option<&serde_json::Value>) -> Result<RecordStats, RecordError> {
        self.file.finish(report)
    }

    fn abandon(self) -> Result<RecordStats, RecordError> {
        self.file.abandon()
    }
}

pub struct McapObserver {
    /// `None` once finished.
    thread: Option<ThreadedRecorder<ObservedStep>>,
    /// Snapshots the thread is done with.
    spare: Receiver<Box<StepSnapshot>>,
    name: String,
    /// What was written, once finished.
    pub stats: Option<RecordStats>,
}

impl McapObserver {
    /// Starts `path` (as `path.partial` until the run finished), its thread at `priority`
    /// building frames with `builder`; `config` (the run's, as JSON) goes into the
    /// recording's metadata.
    pub fn create(
        path: &Path,
        priority: WriterPriority,
        compression: ChunkCompression,
        builder: FrameBuilder,
        config: serde_json::Value,
    ) -> Result<McapObserver> {
        let name = path.display().to_string();
        let file = McapFile::create(path, compression)
            .with_context(|| format!("starting the recording {name}"))?
            .with_config(config);
        let (spare_tx, spare) = channel();
        let writer = SnapshotRecording {
            file,
            builder,
            spare: spare_tx,
        };
        let thread = ThreadedRecorder::spawn(writer, "mcap-writer", QUEUE_FRAMES, priority)
            .with_context(|| format!("starting the recording thread of {name}"))?;
        Ok(McapObserver {
            thread: Some(thread),
            spare,
            name,
            stats: None,
        })
    }

    /// A snapshot to fill: one the thread is done with, or a new one.
    pub fn spare(&mut self) -> Box<StepSnapshot> {
        self.spare.try_recv().unwrap_or_default()
    }

    fn thread(&mut self) -> Result<&mut ThreadedRecorder<ObservedStep>> {
        self.thread
            .as_mut()
            .ok_or_else(|| anyhow!("the recording {} is already finished", self.name))
    }

    pub fn scene(&mut self, scene: &Scene) -> Result<()> {
        let name = self.name.clone();
        self.thread()?.scene(scene).context(name)
    }

    /// Queues a closed step (the thread builds its frame), waiting while the queue is full.
    pub fn snapshot(&mut self, s: Box<StepSnapshot>) -> Result<()> {
        let name = self.name.clone();
        self.thread()?.step(ObservedStep::Snapshot(s)).context(name)
    }

    /// Queues a frame built already (for the live view).
    pub fn frame(&mut self, frame: &Arc<StepFrame>) -> Result<()> {
        let name = self.name.clone();
        let step = ObservedStep::Frame(Arc::clone(frame));
        self.thread()?.step(step).context(name)
    }

    /// Writes the report after the last frame, closes the file and moves it to its name.
    pub fn finish(&mut self, report: &serde_json::Value) -> Result<()> {
        let thread = self
            .thread
            .take()
            .ok_or_else(|| anyhow!("the recording {} is already finished", self.name))?;
        let stats = thread
            .finish(Some(report))
            .with_context(|| format!("finishing the recording {}", self.name))?;
        self.stats = Some(stats);
        Ok(())
    }
}
