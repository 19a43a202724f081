//! A recording on disk, written beside its final name (`FILE.partial`) and moved into place
//! only when finished, so a run that dies leaves no truncated file that looks whole. Every
//! recording's writer thread ([`crate::ThreadedRecorder`]: the rover bridge's, and the
//! coordinator's, which builds its frames there) writes through it.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::compression::ChunkCompression;
use crate::error::RecordError;
use crate::frame::{Scene, StepFrame};
use crate::mcap_writer::{McapRecorder, RecordStats};

pub struct McapFile {
    rec: McapRecorder<BufWriter<File>>,
    path: PathBuf,
    partial: PathBuf,
}

impl McapFile {
    /// Starts `path` as `path.partial`, chunks compressed with `compression`.
    pub fn create(path: &Path, compression: ChunkCompression) -> Result<McapFile, RecordError> {
        let mut partial = path.as_os_str().to_owned();
        partial.push(".partial");
        let partial = PathBuf::from(partial);
        Ok(McapFile {
            rec: McapRecorder::create_with(&partial, compression)?,
            path: path.to_path_buf(),
            partial,
        })
    }

    /// Puts the run's configuration (JSON) into the recording's metadata record.
    pub fn with_config(mut self, config: serde_json::Value) -> Self {
        self.rec = self.rec.with_config(config);
        self
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The scene; must come first.
    pub fn scene(&mut self, scene: &Scene) -> Result<(), RecordError> {
        self.rec.scene(scene)
    }

    pub fn step(&mut self, frame: &StepFrame) -> Result<(), RecordError> {
        self.rec.step(frame)
    }

    /// Writes `report` after the last frame, closes the file and moves it to its name.
    pub fn finish(self, report: Option<&serde_json::Value>) -> Result<RecordStats, RecordError> {
        let stats = self.rec.finish(report)?;
        std::fs::rename(&self.partial, &self.path).map_err(|source| RecordError::Io {
            path: self.path.clone(),
            source,
        })?;
        Ok(stats)
    }

    /// Closes the file whole but leaves it `.partial` (the run did not finish).
    pub fn abandon(self) -> Result<RecordStats, RecordError> {
        self.rec.finish(None)
    }
}
