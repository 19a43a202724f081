//! What a result folder may hold: exactly the names runs write, per folder, and nothing else.
//!
//! * the top level: the files [`RESULT_FILES`] (and, in a staging folder of a run killed while
//!   writing one, its hidden partial copy, [`partial_name`]) and the folder [`STATE_DIR`];
//! * `state/`: the agents' journals, `agent-N.journal`, and journals an agent set aside as not
//!   its own, `agent-N.journal.stale-K` (N, K decimal numbers).
//!
//! Files must be plain files and folders plain folders (a link is never ours). Anything else,
//! at any depth, is foreign: [`check`] names it, and [`remove`] deletes nothing of a folder
//! that holds one, and otherwise only what the rule allows, entry by entry (never
//! recursively), so a foreign file that appears after the check is still kept.

use std::path::{Path, PathBuf};

use super::result_dir::{ResultDirError, io};

/// The files a run or launch writes at the top of its folder.
pub const RESULT_FILES: [&str; 7] = [
    "run.json",
    "runs.csv",
    "series.csv",
    "calibration.csv",
    "trace.csv",
    "visits.csv",
    "map.png",
];

/// The folder of the agents' journals (launch only).
pub const STATE_DIR: &str = "state";

/// The hidden sibling a file is written to before it is renamed over its name (see
/// [`super::write_whole`]): `run.json` → `.run.partial.json`, the extension kept.
pub fn partial_name(name: &str) -> String {
    match name.rsplit_once('.') {
        Some((stem, ext)) if !stem.is_empty() => format!(".{stem}.partial.{ext}"),
        _ => format!(".{name}.partial"),
    }
}

/// What an entry of a result folder is allowed to be.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Allowed {
    File,
    StateDir,
}

fn digits(s: &str) -> bool {
    !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit())
}

/// A journal's name: `agent-N.journal` or `agent-N.journal.stale-K`.
fn is_journal(name: &str) -> bool {
    let Some(rest) = name.strip_prefix("agent-") else {
        return false;
    };
    let Some((n, tail)) = rest.split_once(".journal") else {
        return false;
    };
    digits(n) && (tail.is_empty() || tail.strip_prefix(".stale-").is_some_and(digits))
}

/// What `name` may be at the top level (`in_state`: inside `state/`).
fn allowed(name: &str, in_state: bool) -> Option<Allowed> {
    if in_state {
        return is_journal(name).then_some(Allowed::File);
    }
    if name == STATE_DIR {
        return Some(Allowed::StateDir);
    }
    RESULT_FILES
        .iter()
        .any(|f| *f == name || partial_name(f) == name)
        .then_some(Allowed::File)
}

/// The entries of `dir` that the rule allows (`in_state`: `dir` is `state/`), or the first
/// foreign one (its path relative to the result folder, `rel`).
fn entries(
    root: &Path,
    dir: &Path,
    in_state: bool,
) -> Result<Vec<(PathBuf, Allowed)>, ResultDirError> {
    let mut out = Vec::new();
    let mut names: Vec<_> = std::fs::read_dir(dir)
        .map_err(io("reading", dir))?
        .map(|e| e.map(|e| e.path()))
        .collect::<Result<_, _>>()
        .map_err(io("reading", dir))?;
    names.sort();
    for path in names {
        let meta = std::fs::symlink_metadata(&path).map_err(io("reading", &path))?;
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let kind = allowed(name, in_state).filter(|k| match k {
            Allowed::File => meta.file_type().is_file(),
            Allowed::StateDir => meta.file_type().is_dir(),
        });
        match kind {
            Some(k) => out.push((path, k)),
            None => {
                let entry = path.strip_prefix(root).unwrap_or(&path);
                return Err(ResultDirError::Foreign {
                    path: root.to_path_buf(),
                    entry: entry.display().to_string(),
                });
            }
        }
    }
    Ok(out)
}

/// Refuses `out` if it holds anything, at any depth, that no run writes (naming the first
/// such entry); a missing folder is fine.
pub fn check(out: &Path) -> Result<(), ResultDirError> {
    match std::fs::symlink_metadata(out) {
        Err(_) => return Ok(()),
        Ok(m) if !m.is_dir() => return Err(ResultDirError::NotAFolder(out.to_path_buf())),
        Ok(_) => {}
    }
    for (path, kind) in entries(out, out, false)? {
        if kind == Allowed::StateDir {
            entries(out, &path, true)?;
        }
    }
    Ok(())
}

/// Removes a result folder that runs wrote (a previous result, a killed run's staging): only
/// the entries the rule allows, then the emptied folders. Something foreign in it is kept and
/// named in the error (the folder then stays).
pub fn remove(dir: &Path) -> Result<(), ResultDirError> {
    check(dir)?;
    for (path, kind) in entries(dir, dir, false)? {
        if kind == Allowed::StateDir {
            for (file, _) in entries(dir, &path, true)? {
                std::fs::remove_file(&file).map_err(io("removing", &file))?;
            }
            remove_empty(dir, &path)?;
        } else {
            std::fs::remove_file(&path).map_err(io("removing", &path))?;
        }
    }
    remove_empty(dir, dir)
}

/// `rmdir`, never recursive: a folder that is not empty holds what appeared after the check.
fn remove_empty(root: &Path, dir: &Path) -> Result<(), ResultDirError> {
    match std::fs::remove_dir(dir) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::DirectoryNotEmpty => {
            check(root)?;
            Err(io("removing", dir)(e))
        }
        Err(e) => Err(io("removing", dir)(e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partial_copies_keep_the_extension() {
        assert_eq!(partial_name("run.json"), ".run.partial.json");
        assert_eq!(partial_name("map.png"), ".map.partial.png");
        assert_eq!(partial_name("state"), ".state.partial");
        assert_eq!(allowed(".trace.partial.csv", false), Some(Allowed::File));
        assert_eq!(allowed(".notes.partial.txt", false), None);
    }

    #[test]
    fn journal_names_are_exact() {
        for ok in [
            "agent-0.journal",
            "agent-17.journal",
            "agent-3.journal.stale-2",
        ] {
            assert!(is_journal(ok), "{ok}");
        }
        for no in [
            "agent-.journal",
            "agent-x.journal",
            "agent-1.journal.bak",
            "agent-1.journal.stale-",
            "agent-1.journalx",
            "thesis.tex",
            "agent-1",
        ] {
            assert!(!is_journal(no), "{no}");
        }
    }

    #[test]
    fn foreign_entries_at_any_depth_are_named_and_kept() {
        let root = tempfile::tempdir().expect("temp dir");
        let out = root.path().join("o1");
        std::fs::create_dir_all(out.join("state")).unwrap();
        std::fs::write(out.join("run.json"), "{}").unwrap();
        std::fs::write(out.join("state/agent-1.journal"), "j").unwrap();
        check(&out).expect("only what runs write");
        std::fs::write(out.join("state/thesis.tex"), "mine").unwrap();
        let err = check(&out).expect_err("a foreign file in state/");
        assert!(err.to_string().contains("state/thesis.tex"), "{err}");
        let err = remove(&out).expect_err("not removed");
        assert!(err.to_string().contains("state/thesis.tex"), "{err}");
        assert!(out.join("state/thesis.tex").exists() && out.join("run.json").exists());
        std::fs::remove_file(out.join("state/thesis.tex")).unwrap();
        std::fs::create_dir_all(out.join("state/mydata")).unwrap();
        let err = check(&out).expect_err("a foreign folder in state/");
        assert!(err.to_string().contains("state/mydata"), "{err}");
        std::fs::remove_dir(out.join("state/mydata")).unwrap();
        // A folder where a file is expected is not ours either.
        std::fs::create_dir_all(out.join("trace.csv")).unwrap();
        let err = check(&out).expect_err("a folder named trace.csv");
        assert!(err.to_string().contains("trace.csv"), "{err}");
        std::fs::remove_dir(out.join("trace.csv")).unwrap();
        remove(&out).expect("all ours");
        assert!(!out.exists());
    }

    #[cfg(unix)]
    #[test]
    fn a_link_is_never_ours() {
        let root = tempfile::tempdir().expect("temp dir");
        let out = root.path().join("o1");
        let mine = root.path().join("mine");
        std::fs::create_dir_all(&out).unwrap();
        std::fs::create_dir_all(&mine).unwrap();
        std::fs::write(mine.join("thesis.tex"), "mine").unwrap();
        std::os::unix::fs::symlink(&mine, out.join("state")).unwrap();
        let err = remove(&out).expect_err("a link named state");
        assert!(err.to_string().contains("state"), "{err}");
        assert!(mine.join("thesis.tex").exists());
    }
}
