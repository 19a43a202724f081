//! Watching a run while it happens: the scene and per-step frames (`swarmrank-record`'s
//! model) built from what `run` and `launch` already compute, handed to observers — the MCAP
//! recorder, the live view and the live Foxglove server.
//!
//! One builder serves both runtimes: it listens on the [`crate::run::TraceSink`] that both
//! already feed (positions, visits and [`crate::run::swarm::ClosedStep`]), so a recording of
//! `run` and of `launch --lockstep` hold the same frames. The run's thread only copies each
//! closed step ([`snapshot`]); a recording builds and writes its frames on its own thread
//! ([`mcap_observer`]). `--rosbridge` publishes the frames to ROS ([`ros_observer`]).

pub mod foxglove_observer;
pub mod frame_builder;
pub mod mcap_observer;
pub mod observed_trace;
pub mod ros_frames;
pub mod ros_observer;
pub mod scene;
pub mod snapshot;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result};
use swarmrank_record::{
    ChunkCompression, LiveServer, Scene, StepFrame, TimeBase, TimeOrigin, WriterPriority,
};

use crate::run::ResolvedRun;

pub use foxglove_observer::FoxgloveObserver;
pub use frame_builder::{FrameBuilder, FrameCadence};
pub use mcap_observer::McapObserver;
pub use observed_trace::ObservedTrace;
pub use ros_observer::{RosObserver, RosSettings, RosSummary};
pub use scene::scene_of;
pub use snapshot::{StepCopy, StepSnapshot};

/// Something that watches a run on the run's own thread: given the scene first, then every
/// closed step's frame, then run.json.
pub trait RunObserver {
    fn scene(&mut self, scene: &Scene) -> Result<()>;
    fn step(&mut self, frame: &Arc<StepFrame>) -> Result<()>;
    /// The run's report as written to run.json (after the result folder is complete).
    fn finish(&mut self, report: &serde_json::Value) -> Result<()>;
}

/// The observers of one run (possibly none: then nothing is copied or built): those that
/// need the frame on the run's thread (the live view, which holds the run at its playback
/// gate), and the recording, which builds the frames on its own thread when nothing else
/// needs them.
#[derive(Default)]
pub struct Observers {
    list: Vec<Box<dyn RunObserver>>,
    recorder: Option<McapObserver>,
    /// `--rosbridge`: finished apart, before run.json (which says what it published).
    ros: Option<RosObserver>,
    /// The run's frame builder, for `list` and `ros`.
    builder: Option<FrameBuilder>,
    /// A snapshot to fill when the recorder does not take it (frames built here).
    spare: Box<StepSnapshot>,
}

impl Observers {
    pub fn push(&mut self, o: Box<dyn RunObserver>) {
        self.list.push(o);
    }

    pub fn is_empty(&self) -> bool {
        self.list.is_empty() && self.recorder.is_none() && self.ros.is_none()
    }

    /// Whether frames are built on the run's thread (for someone besides the recorder).
    fn builds_here(&self) -> bool {
        !self.list.is_empty() || self.ros.is_some()
    }

    pub fn scene(&mut self, scene: &Scene) -> Result<()> {
        if let Some(r) = &mut self.recorder {
            r.scene(scene)?;
        }
        if let Some(r) = &mut self.ros {
            r.scene(scene)?;
        }
        self.list.iter_mut().try_for_each(|o| o.scene(scene))
    }

    /// A snapshot for [`Self::step`] to fill.
    pub fn spare(&mut self) -> Box<StepSnapshot> {
        let here = self.builds_here();
        match &mut self.recorder {
            Some(r) if !here => r.spare(),
            _ => std::mem::take(&mut self.spare),
        }
    }

    /// A closed step: to the recorder as it is when only the recorder watches, otherwise
    /// built into a frame here for every observer.
    pub fn step(&mut self, s: Box<StepSnapshot>) -> Result<()> {
        if !self.builds_here() {
            return match &mut self.recorder {
                Some(r) => r.snapshot(s),
                None => Ok(()),
            };
        }
        let builder = self
            .builder
            .as_mut()
            .context("observers without a frame builder")?;
        let frame = Arc::new(builder.build(&s));
        self.spare = s;
        if let Some(r) = &mut self.recorder {
            r.frame(&frame)?;
        }
        if let Some(r) = &mut self.ros {
            r.step(&frame);
        }
        self.list.iter_mut().try_for_each(|o| o.step(&frame))
    }

    /// Ends the ROS output (the last state published, the client stopped) and says what it
    /// published, for run.json; `None` without `--rosbridge`.
    pub fn finish_ros(&mut self) -> Option<RosSummary> {
        self.ros.take().map(|mut r| r.finish())
    }

    pub fn finish(&mut self, report: &serde_json::Value) -> Result<()> {
        if let Some(r) = &mut self.recorder {
            r.finish(report)?;
        }
        self.list.iter_mut().try_for_each(|o| o.finish(report))
    }
}

/// How a run is watched (`--mcap`, and the cadence of per-robot estimates).
#[derive(Debug, Clone, Default)]
pub struct WatchOptions {
    /// Record the run as MCAP into this file.
    pub mcap: Option<PathBuf>,
    /// How the recording's chunks are compressed.
    pub compression: ChunkCompression,
    pub cadence: FrameCadence,
    /// Serve the run to the live view through this hub (also the playback gate that paces a
    /// watched run).
    pub view: Option<Arc<crate::view::ViewHub>>,
    /// Serve the run live to the Foxglove app through this server.
    pub foxglove: Option<Arc<LiveServer>>,
    /// Publish the run to a rosbridge server.
    pub rosbridge: Option<RosSettings>,
    /// What the recording's (and the Foxglove feed's) log time 0 is: fixed (step 0, the
    /// default: the same seed gives the same bytes) or the wall clock at the start.
    pub time_origin: TimeOrigin,
}

impl WatchOptions {
    /// Refuses a recording inside the result folder: the folder is replaced as a whole at
    /// the end of the run, and would either refuse or swallow a file it did not write.
    /// An existing folder of that name is refused too (the recording could never be moved
    /// to its name, and only after the whole run), and so is an existing file (or
    /// `FILE.partial`) that is not a recording swarmrank wrote: it is never overwritten.
    pub fn check(&self, out: &Path) -> Result<()> {
        if let Some(r) = &self.rosbridge {
            r.check()?;
        }
        if let Some(m) = &self.mcap {
            anyhow::ensure!(
                !m.is_dir(),
                "--mcap {}: is a folder; name the recording's file (e.g. {})",
                m.display(),
                m.join("run.mcap").display()
            );
            let parent = m.parent().filter(|p| !p.as_os_str().is_empty());
            let parent = parent.map_or_else(|| Path::new(".").to_path_buf(), Path::to_path_buf);
            let inside = match (parent.canonicalize(), out.canonicalize()) {
                (Ok(p), Ok(o)) => p.starts_with(o),
                _ => parent.starts_with(out),
            };
            anyhow::ensure!(
                !inside,
                "--mcap {}: the recording cannot go inside the result folder {} (it is \
                 replaced as a whole); put it beside it",
                m.display(),
                out.display()
            );
            swarmrank_record::check_replaceable(m).context("--mcap")?;
        }
        Ok(())
    }

    /// The observers of a run, each given the scene, with the frame builder they need; a
    /// recording's thread at `writer` priority.
    pub fn start(&self, run: &ResolvedRun, writer: WriterPriority) -> Result<Observers> {
        let builder = || FrameBuilder::new(run.bundle.graph.node_count(), self.cadence);
        let mut observers = Observers::default();
        if let Some(path) = &self.mcap {
            let config = serde_json::to_value(&run.config).context("the run's configuration")?;
            let rec = McapObserver::create(path, writer, self.compression, builder(), config)?;
            observers.recorder = Some(rec);
        }
        if let Some(server) = &self.foxglove {
            observers.push(Box::new(FoxgloveObserver::new(server, writer)?));
        }
        if let Some(hub) = &self.view {
            observers.push(Box::new(crate::view::ViewObserver::new(Arc::clone(hub))));
        }
        if let Some(r) = &self.rosbridge {
            observers.ros = Some(RosObserver::new(r));
        }
        if observers.builds_here() {
            observers.builder = Some(builder());
        }
        if !observers.is_empty() {
            let mut scene = scene_of(run);
            scene.time_base = TimeBase::at(self.time_origin, std::time::SystemTime::now());
            observers.scene(&scene)?;
        }
        Ok(observers)
    }
}

/// Gives the observers the run's report, read back from the run.json just written in `out`
/// (so a recording holds exactly that document).
pub fn finish_observers(observers: &mut Observers, out: &Path) -> Result<()> {
    if observers.is_empty() {
        return Ok(());
    }
    let path = out.join("run.json");
    let text = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
    let report: serde_json::Value =
        serde_json::from_slice(&text).with_context(|| format!("parsing {}", path.display()))?;
    observers.finish(&report)
}
