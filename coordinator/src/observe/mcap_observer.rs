//! The MCAP recorder as an observer, on its own thread, written beside its final name and
//! renamed into place when the run finished, so a run that dies leaves no truncated file
//! that looks whole.
//!
//! Encoding and compressing a step costs about as much as running it in process; on its own
//! thread it overlaps with the run (and, under `launch`, with the waits for the agents). The
//! queue is bounded and a full queue blocks the run: a recording never drops a frame.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use anyhow::{Context, Result, anyhow};
use swarmrank_record::{McapRecorder, RecordStats, Scene, StepFrame};

use super::RunObserver;

/// Frames queued for the writer at most.
const QUEUE: usize = 256;

enum Job {
    Scene(Box<Scene>),
    Step(Arc<StepFrame>),
    Finish(Box<serde_json::Value>),
}

pub struct McapObserver {
    path: PathBuf,
    partial: PathBuf,
    jobs: Option<SyncSender<Job>>,
    writer: Option<JoinHandle<Result<RecordStats>>>,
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
        let (tx, rx) = sync_channel(QUEUE);
        let name = path.display().to_string();
        let writer = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || write_all(recorder, rx).with_context(|| name))
            .context("starting the recording's writer thread")?;
        Ok(McapObserver {
            path: path.to_path_buf(),
            partial,
            jobs: Some(tx),
            writer: Some(writer),
            stats: None,
        })
    }

    /// Queues a job; if the writer stopped, its error.
    fn send(&mut self, job: Job) -> Result<()> {
        let sent = self.jobs.as_ref().is_some_and(|tx| tx.send(job).is_ok());
        if sent {
            return Ok(());
        }
        self.jobs = None;
        Err(self.join().err().unwrap_or_else(|| {
            anyhow!("the recording {} is already finished", self.path.display())
        }))
    }

    fn join(&mut self) -> Result<RecordStats> {
        let handle = self.writer.take().with_context(|| {
            format!("the recording {} is already finished", self.path.display())
        })?;
        handle
            .join()
            .map_err(|_| anyhow!("the recording's writer thread panicked"))?
    }
}

fn write_all(
    mut rec: McapRecorder<std::io::BufWriter<std::fs::File>>,
    rx: Receiver<Job>,
) -> Result<RecordStats> {
    while let Ok(job) = rx.recv() {
        match job {
            Job::Scene(s) => rec.scene(&s)?,
            Job::Step(f) => rec.step(&f)?,
            Job::Finish(report) => return Ok(rec.finish(Some(&report))?),
        }
    }
    // The run ended without a report (it failed): the file stays `.partial`.
    Ok(rec.finish(None)?)
}

impl RunObserver for McapObserver {
    fn scene(&mut self, scene: &Scene) -> Result<()> {
        self.send(Job::Scene(Box::new(scene.clone())))
    }

    fn step(&mut self, frame: &Arc<StepFrame>) -> Result<()> {
        self.send(Job::Step(Arc::clone(frame)))
    }

    fn finish(&mut self, report: &serde_json::Value) -> Result<()> {
        self.send(Job::Finish(Box::new(report.clone())))?;
        self.jobs = None;
        let stats = self.join()?;
        std::fs::rename(&self.partial, &self.path)
            .with_context(|| format!("moving the recording to {}", self.path.display()))?;
        self.stats = Some(stats);
        Ok(())
    }
}

impl Drop for McapObserver {
    /// A run that failed: the writer closes the `.partial` file and ends.
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(h) = self.writer.take() {
            let _ = h.join();
        }
    }
}
