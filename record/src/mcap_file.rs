//! A recording on disk, written beside its final name (`FILE.partial`) and moved into place
//! only when finished, so a run that dies leaves no truncated file that looks whole. Every
//! recording's writer thread ([`crate::ThreadedRecorder`]: the rover bridge's, and the
//! coordinator's, which builds its frames there) writes through it.
//!
//! A file already at either name is replaced only when it is a recording swarmrank wrote (the
//! MCAP header's library says so, finished or `.partial`), as `--out` replaces only a folder
//! that holds a run's files: anything else is refused, naming it, before a byte is written
//! ([`check_replaceable`]).

use std::fs::File;
use std::io::{BufWriter, Read};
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
    /// Refuses (before writing anything) a file at either name that swarmrank did not write.
    pub fn create(path: &Path, compression: ChunkCompression) -> Result<McapFile, RecordError> {
        check_replaceable(path)?;
        let partial = partial_of(path);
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

/// Where `path` is written until it is finished.
fn partial_of(path: &Path) -> PathBuf {
    let mut partial = path.as_os_str().to_owned();
    partial.push(".partial");
    PathBuf::from(partial)
}

/// The start of the MCAP header (magic, then the header record's opcode) and the library
/// name every swarmrank recording's header gives ([`crate::sink::McapSink`]).
const MAGIC: &[u8] = b"\x89MCAP0\r\n\x01";
pub(crate) const LIBRARY_PREFIX: &str = "swarmrank-record ";

/// Whether a recording may be written at `path`: nothing is there or at `path.partial`, or
/// what is there is a recording swarmrank wrote (module docs). Reads at most the files'
/// headers; changes nothing.
pub fn check_replaceable(path: &Path) -> Result<(), RecordError> {
    for p in [path.to_path_buf(), partial_of(path)] {
        let file = match File::open(&p) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound && !is_link(&p) => continue,
            Err(_) => return Err(RecordError::Foreign { path: p }),
        };
        if !file.metadata().is_ok_and(|m| m.is_file()) || !written_by_us(file) {
            return Err(RecordError::Foreign { path: p });
        }
    }
    Ok(())
}

/// A (dangling) symbolic link: not ours, whatever it points to.
fn is_link(p: &Path) -> bool {
    std::fs::symlink_metadata(p).is_ok()
}

/// Whether the file starts with an MCAP header whose library is swarmrank's.
fn written_by_us(file: File) -> bool {
    let mut head = Vec::with_capacity(256);
    if file.take(256).read_to_end(&mut head).is_err() {
        return false;
    }
    let Some(rest) = head.strip_prefix(MAGIC) else {
        return false;
    };
    // The header record: its length (u64), then profile and library as (u32 length, bytes).
    let string_at = |b: &[u8], at: usize| -> Option<(Vec<u8>, usize)> {
        let len = u32::from_le_bytes(b.get(at..at + 4)?.try_into().ok()?) as usize;
        Some((b.get(at + 4..at + 4 + len)?.to_vec(), at + 4 + len))
    };
    let Some((_, after_profile)) = string_at(rest, 8) else {
        return false;
    };
    string_at(rest, after_profile)
        .is_some_and(|(library, _)| library.starts_with(LIBRARY_PREFIX.as_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{FRAME_FORMAT, Scene, ValueUnit};

    fn scene() -> Scene {
        Scene {
            format: FRAME_FORMAT,
            map: "m".into(),
            seed: 1,
            robots: 1,
            steps: 1,
            step_period_ns: 1,
            time_base: crate::TimeBase::FIXED,
            unit: ValueUnit::Severity,
            estimators: vec![],
            nodes: vec![],
            edges: vec![],
            image: None,
        }
    }

    fn record(path: &Path) {
        let mut f = McapFile::create(path, ChunkCompression::None).expect("create");
        f.scene(&scene()).expect("scene");
        f.finish(None).expect("finish");
    }

    #[test]
    fn only_a_recording_swarmrank_wrote_is_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.mcap");
        check_replaceable(&path).expect("nothing there");
        record(&path);
        check_replaceable(&path).expect("our own recording");
        record(&path);
        // An abandoned `.partial` of ours is replaced too.
        std::fs::copy(&path, partial_of(&path)).unwrap();
        check_replaceable(&path).expect("our own partial");
        std::fs::remove_file(partial_of(&path)).unwrap();

        // Someone else's files, at either name: refused, named, untouched.
        let mut other = MAGIC.to_vec();
        other.extend_from_slice(&[8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 4, 0, 0, 0]);
        other.extend_from_slice(b"rosb");
        for (name, bytes) in [
            ("notes.mcap", b"my notes".to_vec()),
            ("bag.mcap", other),
            ("empty.mcap", Vec::new()),
        ] {
            let p = dir.path().join(name);
            std::fs::write(&p, &bytes).unwrap();
            let err = McapFile::create(&p, ChunkCompression::None)
                .err()
                .expect("refused");
            assert!(err.to_string().contains(name), "{err}");
            assert_eq!(std::fs::read(&p).unwrap(), bytes);
            assert!(!partial_of(&p).exists());
        }
        let p = dir.path().join("fresh.mcap");
        std::fs::write(partial_of(&p), b"mine").unwrap();
        let err = check_replaceable(&p).unwrap_err();
        assert!(err.to_string().contains("fresh.mcap.partial"), "{err}");
        assert_eq!(std::fs::read(partial_of(&p)).unwrap(), b"mine");
    }
}
