//! A frame writer on a thread of its own ([`ThreadedRecorder`]), at low CPU priority: an
//! [`McapFile`] (`FILE.partial` until finished) for the rover bridge, or a [`Recorder`] whose
//! sink is the live Foxglove server (`swarmrank run|launch --foxglove`, which drop frames
//! with [`ThreadedRecorder::try_step`] rather than wait), or, for `swarmrank run|launch
//! --mcap`, a writer that also builds each frame from the step the run's thread copied (the
//! coordinator's `observe::mcap_observer`).
//!
//! Why a thread, and why a low priority ([`WriterPriority::Low`]): encoding and compressing
//! a step costs about as much CPU as the step itself in process. `launch --lockstep` keeps
//! the two cores of a small machine only half busy (the world and the agents wait for each
//! other), so a writer that runs only on otherwise idle cycles costs the swarm little; at
//! normal priority the scheduler gives it the cores the world and the agents are waiting
//! for. The in-process `run` keeps one core busy and its writer has the other: there a low
//! priority only starves the writer on a loaded machine, so `run` writes at normal priority. The queue is
//! bounded: when the writer falls that far behind, [`ThreadedRecorder::step`] blocks (a
//! recording never drops a frame), and [`ThreadedRecorder::try_step`] refuses the frame (for
//! a robot's control loop, which must not wait for its film).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;

use crate::compression::ChunkCompression;
use crate::error::RecordError;
use crate::frame::{Scene, StepFrame};
use crate::mcap_file::McapFile;
use crate::mcap_writer::{RecordStats, Recorder};
use crate::sink::MessageSink;

/// Frames queued for the writer at most by default: enough to ride out a burst of busy
/// steps (a frame of 8 robots on a 40-node map is about 10 kB in memory).
pub const QUEUE_FRAMES: usize = 1024;

/// The writer thread's nice value (Linux: per thread). 19 is the lowest priority that still
/// gets some CPU when every core is busy, so a loaded machine slows a recording down
/// without stopping it.
const WRITER_NICE: i32 = 19;

/// The writer thread's CPU priority (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WriterPriority {
    Normal,
    /// Nice 19 (Linux; elsewhere normal).
    Low,
}

enum Job<S> {
    Scene(Box<Scene>),
    Step(S),
    Finish(Option<Box<serde_json::Value>>),
}

type Writer = JoinHandle<Result<RecordStats, RecordError>>;

/// What a writer thread writes frames into: a recording file ([`McapFile`]), a [`Recorder`]
/// over another sink (the live Foxglove server), or a writer that builds each frame itself
/// from what the run's thread copied (the coordinator's recording).
pub trait FrameWriter: Send + 'static {
    /// What one step arrives as: a built frame, or what the writer builds it from.
    type Step: Send + 'static;
    fn scene(&mut self, scene: &Scene) -> Result<(), RecordError>;
    fn step(&mut self, step: Self::Step) -> Result<(), RecordError>;
    /// Writes `report` after the last frame and ends the output.
    fn finish(self, report: Option<&serde_json::Value>) -> Result<RecordStats, RecordError>;
    /// Ends the output of a run that did not finish (a file stays `.partial`).
    fn abandon(self) -> Result<RecordStats, RecordError>;
}

impl FrameWriter for McapFile {
    type Step = Arc<StepFrame>;
    fn scene(&mut self, scene: &Scene) -> Result<(), RecordError> {
        McapFile::scene(self, scene)
    }
    fn step(&mut self, frame: Arc<StepFrame>) -> Result<(), RecordError> {
        McapFile::step(self, &frame)
    }
    fn finish(self, report: Option<&serde_json::Value>) -> Result<RecordStats, RecordError> {
        McapFile::finish(self, report)
    }
    fn abandon(self) -> Result<RecordStats, RecordError> {
        McapFile::abandon(self)
    }
}

impl<S: MessageSink + Send + 'static> FrameWriter for Recorder<S> {
    type Step = Arc<StepFrame>;
    fn scene(&mut self, scene: &Scene) -> Result<(), RecordError> {
        Recorder::scene(self, scene)
    }
    fn step(&mut self, frame: Arc<StepFrame>) -> Result<(), RecordError> {
        Recorder::step(self, &frame)
    }
    fn finish(self, report: Option<&serde_json::Value>) -> Result<RecordStats, RecordError> {
        self.finish_into(report).map(|(stats, _)| stats)
    }
    fn abandon(self) -> Result<RecordStats, RecordError> {
        self.finish_into(None).map(|(stats, _)| stats)
    }
}

/// A [`FrameWriter`] on a thread of its own, fed through a bounded queue; `S` is what a step
/// is handed over as.
pub struct ThreadedRecorder<S = Arc<StepFrame>> {
    /// The file, for a recording ([`Self::create`]).
    path: Option<PathBuf>,
    jobs: Option<SyncSender<Job<S>>>,
    writer: Option<Writer>,
}

impl ThreadedRecorder {
    /// Starts `path` (as `path.partial` until finished) with a queue of `queue` frames,
    /// LZ4-compressed.
    pub fn create(
        path: &Path,
        queue: usize,
        priority: WriterPriority,
    ) -> Result<ThreadedRecorder, RecordError> {
        ThreadedRecorder::create_with(path, queue, priority, ChunkCompression::default())
    }

    /// [`Self::create`] with chunks compressed with `compression`.
    pub fn create_with(
        path: &Path,
        queue: usize,
        priority: WriterPriority,
        compression: ChunkCompression,
    ) -> Result<ThreadedRecorder, RecordError> {
        let file = McapFile::create(path, compression)?;
        let mut rec =
            ThreadedRecorder::spawn(file, "mcap-writer", queue, priority).map_err(|source| {
                RecordError::Io {
                    path: path.to_path_buf(),
                    source,
                }
            })?;
        rec.path = Some(path.to_path_buf());
        Ok(rec)
    }
}

impl<S: Send + 'static> ThreadedRecorder<S> {
    /// Starts `writer` on a thread named `name` with a queue of `queue` frames.
    pub fn spawn<F: FrameWriter<Step = S>>(
        writer: F,
        name: &str,
        queue: usize,
        priority: WriterPriority,
    ) -> std::io::Result<ThreadedRecorder<S>> {
        let (tx, rx) = sync_channel(queue.max(1));
        let writer = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || {
                priority.apply();
                write_all(writer, rx)
            })?;
        Ok(ThreadedRecorder {
            path: None,
            jobs: Some(tx),
            writer: Some(writer),
        })
    }

    /// The recording's file (none for a writer that is not a file).
    pub fn path(&self) -> Option<&Path> {
        self.path.as_deref()
    }

    /// The scene; must come first.
    pub fn scene(&mut self, scene: &Scene) -> Result<(), RecordError> {
        self.send(Job::Scene(Box::new(scene.clone())))
    }

    /// Queues a step, waiting while the queue is full.
    pub fn step(&mut self, step: S) -> Result<(), RecordError> {
        self.send(Job::Step(step))
    }

    /// Queues a step unless the queue is full; whether it was queued.
    pub fn try_step(&mut self, step: S) -> Result<bool, RecordError> {
        let Some(tx) = &self.jobs else {
            return Err(self.stopped());
        };
        match tx.try_send(Job::Step(step)) {
            Ok(()) => Ok(true),
            Err(TrySendError::Full(_)) => Ok(false),
            Err(TrySendError::Disconnected(_)) => Err(self.stopped()),
        }
    }

    /// Writes `report` after the last frame, closes the file and moves it to its name.
    pub fn finish(
        mut self,
        report: Option<&serde_json::Value>,
    ) -> Result<RecordStats, RecordError> {
        self.send(Job::Finish(report.map(|r| Box::new(r.clone()))))?;
        self.jobs = None;
        self.join()
    }

    fn send(&mut self, job: Job<S>) -> Result<(), RecordError> {
        let sent = self.jobs.as_ref().is_some_and(|tx| tx.send(job).is_ok());
        if sent { Ok(()) } else { Err(self.stopped()) }
    }

    /// The writer's error once it stopped (it stops only on an error or when finished).
    fn stopped(&mut self) -> RecordError {
        self.jobs = None;
        match self.join() {
            Err(e) => e,
            Ok(_) => RecordError::Finished,
        }
    }

    fn join(&mut self) -> Result<RecordStats, RecordError> {
        let handle = self.writer.take().ok_or(RecordError::Finished)?;
        handle.join().map_err(|_| RecordError::WriterPanicked)?
    }
}

impl<S> Drop for ThreadedRecorder<S> {
    /// Not finished (the run failed): the writer closes the `.partial` file and ends.
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(h) = self.writer.take() {
            let _ = h.join();
        }
    }
}

fn write_all<F: FrameWriter>(
    mut out: F,
    rx: Receiver<Job<F::Step>>,
) -> Result<RecordStats, RecordError> {
    while let Ok(job) = rx.recv() {
        match job {
            Job::Scene(s) => out.scene(&s)?,
            Job::Step(step) => out.step(step)?,
            Job::Finish(report) => return out.finish(report.as_deref()),
        }
    }
    // Dropped without a finish: a file is closed whole but stays `.partial`.
    out.abandon()
}

impl WriterPriority {
    /// Gives the calling thread this priority. Best effort: a writer at normal priority is
    /// slower for the run, never wrong.
    pub fn apply(self) {
        #[cfg(target_os = "linux")]
        if self == WriterPriority::Low {
            // SAFETY: setpriority takes no pointers; on Linux, `who` = 0 with PRIO_PROCESS is
            // the calling thread only (nice values are per thread).
            unsafe {
                libc::setpriority(libc::PRIO_PROCESS, 0, WRITER_NICE);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{SceneNode, VisitFrame};

    fn scene() -> Scene {
        Scene {
            format: crate::frame::FRAME_FORMAT,
            map: "m".into(),
            seed: 1,
            robots: 1,
            steps: 3,
            step_period_ns: 10,
            time_base: crate::TimeBase::FIXED,
            unit: crate::frame::ValueUnit::Severity,
            estimators: vec!["gbp".into()],
            nodes: vec![SceneNode {
                id: 0,
                x: 0.0,
                y: 0.0,
                truth: 0.5,
            }],
            edges: Vec::new(),
            image: None,
        }
    }

    fn frame(step: u64) -> Arc<StepFrame> {
        Arc::new(StepFrame {
            step,
            visits: vec![VisitFrame {
                robot: 0,
                node: 0,
                value: step as f64,
                truth: 0.5,
            }],
            ..StepFrame::default()
        })
    }

    /// Frames and the report reach the file in order, and the file appears only when
    /// finished; a recorder dropped unfinished leaves its `.partial`.
    #[test]
    fn a_finished_recording_holds_every_frame_and_the_report() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.mcap");
        let mut r = ThreadedRecorder::create(&path, 1, WriterPriority::Low).unwrap();
        r.scene(&scene()).unwrap();
        for s in 1..=3 {
            r.step(frame(s)).unwrap();
        }
        assert!(!path.exists());
        let report = serde_json::json!({"done": true});
        let stats = r.finish(Some(&report)).unwrap();
        assert!(stats.messages >= 5);
        let back = crate::read_recording(&path).unwrap();
        let steps: Vec<u64> = back.frames.iter().map(|f| f.step).collect();
        assert_eq!(steps, [1, 2, 3]);
        assert_eq!(back.report, Some(report));

        let other = dir.path().join("o.mcap");
        let mut r = ThreadedRecorder::create(&other, 4, WriterPriority::Normal).unwrap();
        r.scene(&scene()).unwrap();
        assert!(r.try_step(frame(1)).unwrap());
        drop(r);
        assert!(!other.exists());
        let partial = crate::read_recording(&dir.path().join("o.mcap.partial")).unwrap();
        assert_eq!(partial.frames.len(), 1);
        assert!(partial.report.is_none());
    }

    #[test]
    fn a_file_that_cannot_be_created_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let bad = dir.path().join("no/such/dir/r.mcap");
        assert!(matches!(
            ThreadedRecorder::create(&bad, 4, WriterPriority::Normal),
            Err(RecordError::Io { .. })
        ));
    }
}
