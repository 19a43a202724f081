//! Whole result folders: a run's files appear at `--out` all at once, or not at all.
//!
//! A run writes into a fresh staging folder beside `--out` (`.NAME.partial-PID`) and, once
//! every file is written, swaps it into place with one atomic exchange of the two folders
//! (Linux `renameat2(RENAME_EXCHANGE)`), so `--out` never stops existing; the previous
//! result, now at the staging name, is then removed. A reader therefore sees either the
//! previous complete result or the new one, never a mix; a run killed before the swap leaves
//! the previous result untouched (and its staging folder, removed by the next run on the same
//! `--out`). Where the file system cannot exchange, the swap is two renames (the previous
//! result aside as `.NAME.previous-PID`, then the new one into place): a kill between them
//! leaves `--out` missing and the previous result aside, and the next run on that `--out`
//! puts it back first.
//!
//! `--out` is locked for the whole run (an advisory lock on `.NAME.lock`, holding the owner's
//! pid, released by the OS whatever way the process ends): a second run on the same `--out`
//! is refused. The folder may hold only what runs write ([`result_contents`], at any
//! depth); anything else is refused before any work, and removing a previous result deletes
//! only what that rule allows, so nothing a run did not write is ever deleted.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use super::result_contents;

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
        "the new result is at {out}, but the previous one, kept at {kept}, holds {entry:?}, \
         which no run writes (it appeared during the run): move it out and remove {kept}"
    )]
    KeptPrevious {
        out: PathBuf,
        kept: PathBuf,
        entry: String,
    },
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

pub(super) fn io(what: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> ResultDirError {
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
        result_contents::check(out)?;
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
        let previous = if !self.out.exists() {
            std::fs::rename(&self.staging, &self.out)
                .map_err(io("moving into place", &self.out))?;
            None
        } else if exchange(&self.staging, &self.out)? {
            Some(self.staging.clone())
        } else {
            std::fs::rename(&self.out, &self.aside).map_err(io("moving aside", &self.out))?;
            std::fs::rename(&self.staging, &self.out)
                .map_err(io("moving into place", &self.out))?;
            Some(self.aside.clone())
        };
        self.committed = true;
        let Some(kept) = previous else { return Ok(()) };
        match result_contents::remove(&kept) {
            Err(ResultDirError::Foreign { entry, .. }) => Err(ResultDirError::KeptPrevious {
                out: self.out.clone(),
                kept,
                entry,
            }),
            other => other,
        }
    }
}

impl Drop for ResultDir {
    /// A run that ends without committing (an error before its files were written) leaves
    /// the previous result as it was.
    fn drop(&mut self) {
        if !self.committed {
            let _ = result_contents::remove(&self.staging);
        }
    }
}

/// Exchanges the folders `a` and `b` atomically; false where the file system cannot (the
/// caller then renames twice).
#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> Result<bool, ResultDirError> {
    use std::os::unix::ffi::OsStrExt;
    let c = |p: &Path| {
        std::ffi::CString::new(p.as_os_str().as_bytes()).map_err(|e| {
            io("moving into place", p)(std::io::Error::new(std::io::ErrorKind::InvalidInput, e))
        })
    };
    let (ca, cb) = (c(a)?, c(b)?);
    // SAFETY: both paths are NUL-terminated C strings that outlive the call.
    let rc = unsafe {
        libc::renameat2(
            libc::AT_FDCWD,
            ca.as_ptr(),
            libc::AT_FDCWD,
            cb.as_ptr(),
            libc::RENAME_EXCHANGE,
        )
    };
    if rc == 0 {
        return Ok(true);
    }
    let e = std::io::Error::last_os_error();
    match e.raw_os_error() {
        Some(libc::EINVAL | libc::ENOSYS | libc::ENOTSUP) => Ok(false),
        _ => Err(io("moving into place", b)(e)),
    }
}

#[cfg(not(target_os = "linux"))]
fn exchange(_: &Path, _: &Path) -> Result<bool, ResultDirError> {
    Ok(false)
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
    let name = path.file_name().and_then(|s| s.to_str()).unwrap_or("file");
    let tmp = path.with_file_name(result_contents::partial_name(name));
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
/// goes back into place, staging folders of killed runs go (only what runs write in them).
fn recover(out: &Path, parent: &Path, name: &str) -> Result<(), ResultDirError> {
    let entries = std::fs::read_dir(parent).map_err(io("reading", parent))?;
    let (partial, previous) = (format!(".{name}.partial-"), format!(".{name}.previous-"));
    let mut left: Vec<(PathBuf, bool)> = entries
        .flatten()
        .filter_map(|e| {
            let f = e.file_name().to_str()?.to_string();
            let aside = f.starts_with(&previous);
            (aside || f.starts_with(&partial)).then(|| (e.path(), aside))
        })
        .collect();
    left.sort();
    for (path, aside) in left {
        if aside && !out.exists() {
            std::fs::rename(&path, out).map_err(io("restoring", &path))?;
        } else {
            result_contents::remove(&path)?;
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
    fn nothing_a_run_did_not_write_is_deleted_at_any_depth() {
        let root = tempfile::tempdir().expect("temp dir");
        let out = root.path().join("o1");
        let first = ResultDir::begin(&out).expect("begin");
        std::fs::create_dir_all(first.path().join("state")).unwrap();
        write(first.path(), "run.json", "first");
        write(&first.path().join("state"), "agent-1.journal", "j");
        first.commit().expect("commit");
        // Foreign entries below `--out` are refused before any work, naming them.
        write(&out.join("state"), "thesis.tex", "mine");
        std::fs::create_dir_all(out.join("state/mydata")).unwrap();
        let err = ResultDir::begin(&out).expect_err("foreign file in state/");
        assert!(matches!(err, ResultDirError::Foreign { .. }), "{err}");
        assert!(err.to_string().contains("state/mydata"), "{err}");
        std::fs::remove_dir(out.join("state/mydata")).unwrap();
        let err = ResultDir::begin(&out).expect_err("foreign file in state/");
        assert!(err.to_string().contains("state/thesis.tex"), "{err}");
        assert_eq!(
            std::fs::read_to_string(out.join("state/thesis.tex")).unwrap(),
            "mine"
        );
        std::fs::remove_file(out.join("state/thesis.tex")).unwrap();
        // One that appears while a run is writing is kept with the previous result.
        let second = ResultDir::begin(&out).expect("begin");
        write(second.path(), "run.json", "second");
        write(&out.join("state"), "thesis.tex", "mine, later");
        let err = second.commit().expect_err("kept");
        assert!(matches!(err, ResultDirError::KeptPrevious { .. }), "{err}");
        assert!(err.to_string().contains("state/thesis.tex"), "{err}");
        assert_eq!(
            std::fs::read_to_string(out.join("run.json")).unwrap(),
            "second"
        );
        let ResultDirError::KeptPrevious { kept, .. } = err else {
            unreachable!()
        };
        assert_eq!(
            std::fs::read_to_string(kept.join("state/thesis.tex")).unwrap(),
            "mine, later"
        );
        // The previous result is kept whole with it (nothing of it deleted).
        assert_eq!(
            std::fs::read_to_string(kept.join("run.json")).unwrap(),
            "first"
        );
        // The next run refuses to remove it too, naming it, until it is moved out.
        let err = ResultDir::begin(&out).expect_err("kept folder holds a foreign file");
        assert!(err.to_string().contains("thesis.tex"), "{err}");
        std::fs::remove_file(kept.join("state/thesis.tex")).unwrap();
        drop(ResultDir::begin(&out).expect("begin"));
        assert!(!kept.exists());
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
