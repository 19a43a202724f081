//! Whole result folders: a run's files appear at `--out` all at once, or not at all.
//!
//! A run writes into a fresh staging folder beside `--out` (`.NAME.partial-PID`) and, once
//! every file is written, swaps it into place: the previous result is renamed aside
//! (`.NAME.previous-PID`), the staging folder renamed to `--out`, and the previous result
//! removed. A reader therefore sees either the previous complete result or the new one, never
//! a mix; a run killed before the swap leaves the previous result untouched (and its staging
//! folder, removed by the next run on the same `--out`). A kill between the two renames leaves
//! `--out` missing and the previous result aside: the next run on that `--out` puts it back
//! first.
//!
//! `--out` is locked for the whole run (an advisory lock on `.NAME.lock`, holding the owner's
//! pid, released by the OS whatever way the process ends): a second run on the same `--out`
//! is refused. The folder may hold only what runs write ([`RESULT_FILES`]); anything else in
//! it is refused rather than deleted with the previous result.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// What a run or launch writes into its folder (a folder holding anything else is refused).
pub const RESULT_FILES: [&str; 8] = [
    "run.json",
    "runs.csv",
    "series.csv",
    "calibration.csv",
    "trace.csv",
    "visits.csv",
    "map.png",
    "state",
];

#[derive(Debug, thiserror::Error)]
pub enum ResultDirError {
    #[error("{0}: `--out` must name a folder")]
    NoName(PathBuf),
    #[error("{0} exists and is not a folder")]
    NotAFolder(PathBuf),
    #[error(
        "{path} holds {entry:?}, which no run writes: choose a new or empty folder (nothing in \
         it was changed)"
    )]
    Foreign { path: PathBuf, entry: String },
    #[error(
        "{path} is in use by another swarmrank run{owner} (lock {lock}); wait for it or choose another --out"
    )]
    Locked {
        path: PathBuf,
        owner: String,
        lock: PathBuf,
    },
    #[error("{what} {path}: {source}")]
    Io {
        what: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
}

fn io(what: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> ResultDirError {
    let path = path.to_path_buf();
    move |source| ResultDirError::Io { what, path, source }
}

/// A run's result folder while it is being written (module docs).
#[derive(Debug)]
pub struct ResultDir {
    out: PathBuf,
    staging: PathBuf,
    aside: PathBuf,
    /// Held until drop: the advisory lock on `--out`.
    _lock: File,
    committed: bool,
}

impl ResultDir {
    /// Locks `out`, recovers or clears what a killed run left, and makes the staging folder.
    pub fn begin(out: &Path) -> Result<ResultDir, ResultDirError> {
        let (name, parent) = name_and_parent(out)?;
        let lock = take_lock(out, &parent.join(format!(".{name}.lock")))?;
        recover(out, &parent, &name)?;
        check_contents(out)?;
        let pid = std::process::id();
        let staging = parent.join(format!(".{name}.partial-{pid}"));
        std::fs::create_dir_all(&staging).map_err(io("creating", &staging))?;
        Ok(ResultDir {
            out: out.to_path_buf(),
            aside: parent.join(format!(".{name}.previous-{pid}")),
            staging,
            _lock: lock,
            committed: false,
        })
    }

    /// Where the run writes its files.
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// The folder the result will be at.
    pub fn out(&self) -> &Path {
        &self.out
    }

    /// Swaps the finished folder into place (module docs).
    pub fn commit(mut self) -> Result<(), ResultDirError> {
        let previous = self.out.exists();
        if previous {
            std::fs::rename(&self.out, &self.aside).map_err(io("moving aside", &self.out))?;
        }
        std::fs::rename(&self.staging, &self.out).map_err(io("moving into place", &self.out))?;
        self.committed = true;
        if previous {
            std::fs::remove_dir_all(&self.aside).map_err(io("removing", &self.aside))?;
        }
        Ok(())
    }
}

impl Drop for ResultDir {
    /// A run that ends without committing (an error before its files were written) leaves
    /// the previous result as it was.
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}

/// Locks a folder that is updated in place (a sweep's, resumable part by part) for the life of
/// the returned file: a second run on it is refused.
pub fn lock_folder(out: &Path) -> Result<File, ResultDirError> {
    let (name, parent) = name_and_parent(out)?;
    take_lock(out, &parent.join(format!(".{name}.lock")))
}

/// `out`'s folder name and its parent (created), where the lock and staging folders go.
fn name_and_parent(out: &Path) -> Result<(String, PathBuf), ResultDirError> {
    let name = out
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| ResultDirError::NoName(out.to_path_buf()))?
        .to_string();
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent).map_err(io("creating", &parent))?;
    Ok((name, parent))
}

/// Writes one file whole: `write` fills a hidden sibling (`.NAME.partial.EXT`, the extension
/// kept for writers that read it), which is then renamed over `path`.
pub fn write_whole(
    path: &Path,
    write: impl FnOnce(&Path) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    use anyhow::Context;
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("file");
    let tmp = match path.extension().and_then(|e| e.to_str()) {
        Some(ext) => path.with_file_name(format!(".{stem}.partial.{ext}")),
        None => path.with_file_name(format!(".{stem}.partial")),
    };
    write(&tmp)?;
    std::fs::rename(&tmp, path).with_context(|| format!("saving {}", path.display()))
}

fn take_lock(out: &Path, path: &Path) -> Result<File, ResultDirError> {
    let mut f = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(io("opening", path))?;
    match f.try_lock() {
        Ok(()) => {}
        Err(TryLockError::WouldBlock) => {
            let mut owner = String::new();
            let _ = f.read_to_string(&mut owner);
            let owner = owner.trim();
            return Err(ResultDirError::Locked {
                path: out.to_path_buf(),
                owner: if owner.is_empty() {
                    String::new()
                } else {
                    format!(" (pid {owner})")
                },
                lock: path.to_path_buf(),
            });
        }
        Err(TryLockError::Error(e)) => return Err(io("locking", path)(e)),
    }
    f.set_len(0).map_err(io("writing", path))?;
    write!(f, "{}", std::process::id()).map_err(io("writing", path))?;
    Ok(f)
}

/// With the lock held no other run is writing: a previous result left aside by a killed swap
/// goes back into place, staging folders of killed runs go.
fn recover(out: &Path, parent: &Path, name: &str) -> Result<(), ResultDirError> {
    let entries = std::fs::read_dir(parent).map_err(io("reading", parent))?;
    let (partial, previous) = (format!(".{name}.partial-"), format!(".{name}.previous-"));
    for e in entries.flatten() {
        let file = e.file_name();
        let Some(f) = file.to_str() else { continue };
        let path = e.path();
        if f.starts_with(&previous) && !out.exists() {
            std::fs::rename(&path, out).map_err(io("restoring", &path))?;
        } else if f.starts_with(&partial) || f.starts_with(&previous) {
            std::fs::remove_dir_all(&path).map_err(io("removing", &path))?;
        }
    }
    Ok(())
}

fn check_contents(out: &Path) -> Result<(), ResultDirError> {
    match std::fs::metadata(out) {
        Err(_) => return Ok(()),
        Ok(m) if !m.is_dir() => return Err(ResultDirError::NotAFolder(out.to_path_buf())),
        Ok(_) => {}
    }
    for e in std::fs::read_dir(out)
        .map_err(io("reading", out))?
        .flatten()
    {
        let entry = e.file_name().to_string_lossy().into_owned();
        if !RESULT_FILES.contains(&entry.as_str()) {
            return Err(ResultDirError::Foreign {
                path: out.to_path_buf(),
                entry,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, f: &str, text: &str) {
        std::fs::write(dir.join(f), text).expect("write");
    }

    #[test]
    fn the_previous_result_stays_whole_until_the_new_one_is() {
        let root = tempfile::tempdir().expect("temp dir");
        let out = root.path().join("run");
        let first = ResultDir::begin(&out).expect("begin");
        write(first.path(), "run.json", "first");
        write(first.path(), "trace.csv", "first");
        first.commit().expect("commit");
        // A second run writes part of its files and dies before committing.
        let second = ResultDir::begin(&out).expect("begin");
        write(second.path(), "trace.csv", "second, half");
        drop(second);
        assert_eq!(
            std::fs::read_to_string(out.join("trace.csv")).unwrap(),
            "first"
        );
        // A third run without a trace: no file of the first is left beside it.
        let third = ResultDir::begin(&out).expect("begin");
        write(third.path(), "run.json", "third");
        third.commit().expect("commit");
        assert_eq!(
            std::fs::read_to_string(out.join("run.json")).unwrap(),
            "third"
        );
        assert!(!out.join("trace.csv").exists());
        let hidden: Vec<_> = std::fs::read_dir(root.path())
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains("partial") || n.contains("previous"))
            .collect();
        assert!(hidden.is_empty(), "{hidden:?}");
    }

    #[test]
    fn a_kill_between_the_renames_is_recovered_and_stale_staging_removed() {
        let root = tempfile::tempdir().expect("temp dir");
        let out = root.path().join("run");
        let aside = root.path().join(".run.previous-999999");
        std::fs::create_dir_all(&aside).unwrap();
        write(&aside, "run.json", "old");
        let stale = root.path().join(".run.partial-999998");
        std::fs::create_dir_all(&stale).unwrap();
        let d = ResultDir::begin(&out).expect("begin");
        assert_eq!(
            std::fs::read_to_string(out.join("run.json")).unwrap(),
            "old"
        );
        assert!(!stale.exists() && !aside.exists());
        drop(d);
    }

    #[test]
    fn a_file_written_whole_replaces_the_old_one_only_when_complete() {
        let root = tempfile::tempdir().expect("temp dir");
        let path = root.path().join("summary.csv");
        write(root.path(), "summary.csv", "old");
        let failed = write_whole(&path, |tmp| {
            std::fs::write(tmp, "half")?;
            anyhow::bail!("disk full")
        });
        assert!(failed.is_err());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "old");
        write_whole(&path, |tmp| Ok(std::fs::write(tmp, "new")?)).expect("write");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "new");
        let held = lock_folder(&root.path().join("sweep")).expect("lock");
        assert!(lock_folder(&root.path().join("sweep")).is_err());
        drop(held);
        assert!(lock_folder(&root.path().join("sweep")).is_ok());
    }

    #[test]
    fn a_locked_or_foreign_folder_is_refused() {
        let root = tempfile::tempdir().expect("temp dir");
        let out = root.path().join("run");
        let held = ResultDir::begin(&out).expect("begin");
        let err = ResultDir::begin(&out).expect_err("locked");
        assert!(matches!(err, ResultDirError::Locked { .. }), "{err}");
        assert!(
            err.to_string().contains(&std::process::id().to_string()),
            "{err}"
        );
        drop(held);
        std::fs::create_dir_all(&out).unwrap();
        write(&out, "notes.txt", "mine");
        let err = ResultDir::begin(&out).expect_err("foreign");
        assert!(err.to_string().contains("notes.txt"), "{err}");
        assert!(out.join("notes.txt").exists());
        write(root.path(), "file", "");
        let err = ResultDir::begin(&root.path().join("file")).expect_err("a file");
        assert!(matches!(err, ResultDirError::NotAFolder(_)), "{err}");
    }
}
