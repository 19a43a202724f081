//! The MCAP recording of `run` and `launch`: a recording thread of its own that builds each
//! step's frame from the run's [`StepSnapshot`] and writes it into an [`McapFile`]
//! (`FILE.partial` until the run finished). Under `launch` it runs at low priority (see
//! [`WriterPriority`]); the run's own thread only copies the step.
//!
//! The queue is bounded: when the thread falls [`QUEUE_FRAMES`] steps behind, the run waits
//! (a recording never drops a frame). A snapshot of 8 agents on a 40-node map is about 23 kB
//! (8 × 3 tables × 40 estimates of 24 bytes), so a full queue holds about 24 MB. Used snapshots come back through a second channel to
//! be filled again. With the live view watching too, the frame is built on the run's thread
//! (the view needs it there) and the thread is given the frame instead.

use std::path::Path;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, SyncSender, channel, sync_channel};
use std::thread::JoinHandle;

use anyhow::{Context, Result, anyhow};
use swarmrank_record::{
    ChunkCompression, McapFile, QUEUE_FRAMES, RecordError, RecordStats, Scene, StepFrame,
    WriterPriority,
};

use super::{FrameBuilder, StepSnapshot};

enum Job {
    Scene(Box<Scene>),
    Snapshot(Box<StepSnapshot>),
    Frame(Arc<StepFrame>),
    Finish(Box<serde_json::Value>),
}

type Writer = JoinHandle<Result<RecordStats, RecordError>>;

pub struct McapObserver {
    /// `None` once finished (or the thread stopped).
    jobs: Option<SyncSender<Job>>,
    /// Snapshots the thread is done with.
    spare: Receiver<Box<StepSnapshot>>,
    writer: Option<Writer>,
    name: String,
    /// What was written, once finished.
    pub stats: Option<RecordStats>,
}

impl McapObserver {
    /// Starts `path` (as `path.partial` until the run finished), its thread at `priority`
    /// building frames with `builder`.
    pub fn create(
        path: &Path,
        priority: WriterPriority,
        compression: ChunkCompression,
        builder: FrameBuilder,
    ) -> Result<McapObserver> {
        let name = path.display().to_string();
        let file = McapFile::create(path, compression)
            .with_context(|| format!("starting the recording {name}"))?;
        let (tx, rx) = sync_channel(QUEUE_FRAMES);
        let (spare_tx, spare) = channel();
        let writer = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || {
                priority.apply();
                record_all(file, builder, rx, spare_tx)
            })
            .with_context(|| format!("starting the recording thread of {name}"))?;
        Ok(McapObserver {
            jobs: Some(tx),
            spare,
            writer: Some(writer),
            name,
            stats: None,
        })
    }

    /// A snapshot to fill: one the thread is done with, or a new one.
    pub fn spare(&mut self) -> Box<StepSnapshot> {
        self.spare.try_recv().unwrap_or_default()
    }

    pub fn scene(&mut self, scene: &Scene) -> Result<()> {
        self.send(Job::Scene(Box::new(scene.clone())))
    }

    /// Queues a closed step (the thread builds its frame), waiting while the queue is full.
    pub fn snapshot(&mut self, s: Box<StepSnapshot>) -> Result<()> {
        self.send(Job::Snapshot(s))
    }

    /// Queues a frame built already (for the live view).
    pub fn frame(&mut self, frame: &Arc<StepFrame>) -> Result<()> {
        self.send(Job::Frame(Arc::clone(frame)))
    }

    /// Writes the report after the last frame, closes the file and moves it to its name.
    pub fn finish(&mut self, report: &serde_json::Value) -> Result<()> {
        self.send(Job::Finish(Box::new(report.clone())))?;
        self.jobs = None;
        let stats = self
            .join()
            .with_context(|| format!("finishing the recording {}", self.name))?;
        self.stats = Some(stats);
        Ok(())
    }

    fn send(&mut self, job: Job) -> Result<()> {
        let sent = self.jobs.as_ref().is_some_and(|tx| tx.send(job).is_ok());
        if sent {
            return Ok(());
        }
        // The thread stopped: on an error, or finished already.
        self.jobs = None;
        Err(match self.join() {
            Err(e) => anyhow::Error::new(e).context(self.name.clone()),
            Ok(_) => anyhow!("the recording {} is already finished", self.name),
        })
    }

    fn join(&mut self) -> Result<RecordStats, RecordError> {
        let handle = self.writer.take().ok_or(RecordError::Finished)?;
        handle.join().map_err(|_| RecordError::WriterPanicked)?
    }
}

impl Drop for McapObserver {
    /// Not finished (the run failed): the thread closes the `.partial` file and ends.
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(h) = self.writer.take() {
            let _ = h.join();
        }
    }
}

fn record_all(
    mut file: McapFile,
    mut builder: FrameBuilder,
    rx: Receiver<Job>,
    spare: Sender<Box<StepSnapshot>>,
) -> Result<RecordStats, RecordError> {
    while let Ok(job) = rx.recv() {
        match job {
            Job::Scene(s) => file.scene(&s)?,
            Job::Snapshot(s) => {
                file.step(&builder.build(&s))?;
                // The run may have finished already; the snapshot is then just dropped.
                let _ = spare.send(s);
            }
            Job::Frame(f) => file.step(&f)?,
            Job::Finish(report) => return file.finish(Some(&report)),
        }
    }
    // Dropped without a finish: the file is closed whole but stays `.partial`.
    file.abandon()
}
