//! The journal file: open with recovery, append with a configurable fsync.
//!
//! Opening never replays data it cannot trust: a torn or damaged tail is cut off at the last
//! intact record (the bytes after it were never acknowledged as a whole record), and a file
//! whose header names another run or robot — or is not a journal at all — is renamed aside
//! (`<name>.stale-<n>`) rather than deleted, so nothing is lost and nothing foreign enters
//! this robot's row.

use std::fs::{self, File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use super::codec::{
    Damage, HEADER_LEN, JournalHeader, JournalRecord, encode_header, encode_record, scan_file,
};
use super::policy::FsyncPolicy;

#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    #[error("journal {}: {op}: {source}", path.display())]
    Io {
        path: PathBuf,
        op: &'static str,
        #[source]
        source: std::io::Error,
    },
}

fn io<'a>(path: &'a Path, op: &'static str) -> impl FnOnce(std::io::Error) -> JournalError + 'a {
    move |source| JournalError::Io {
        path: path.to_path_buf(),
        op,
        source,
    }
}

/// What opening found, for the caller to replay and log.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Recovery {
    /// This run's and robot's intact records, in the order they were appended.
    pub records: Vec<JournalRecord>,
    /// Bytes cut off the end (a torn or damaged tail).
    pub truncated_bytes: u64,
    /// What was wrong at the cut, if anything.
    pub damage: Option<Damage>,
    /// Where a file of another run or robot (or with an unreadable header) was moved.
    pub stale: Option<PathBuf>,
    /// Why that file was set aside.
    pub stale_reason: Option<String>,
    /// The file did not exist (or was set aside) and was created.
    pub created: bool,
}

/// An open journal, positioned at its end.
#[derive(Debug)]
pub struct Journal {
    file: File,
    path: PathBuf,
    policy: FsyncPolicy,
    /// Records appended since the last `sync_data`.
    unsynced: u32,
    buf: Vec<u8>,
}

impl Journal {
    /// Opens (or creates) the journal of robot `agent` in run `run_id` at `path`.
    pub fn open(
        path: &Path,
        run_id: u64,
        agent: u16,
        fsync: FsyncPolicy,
    ) -> Result<(Journal, Recovery), JournalError> {
        let want = JournalHeader { run_id, agent };
        let mut recovery = Recovery::default();
        let existing = match File::open(path) {
            Ok(mut f) => {
                let mut bytes = Vec::new();
                f.read_to_end(&mut bytes).map_err(io(path, "reading"))?;
                Some(bytes)
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => return Err(io(path, "opening")(e)),
        };
        let keep = match existing {
            None => None,
            // A crash between creating the file and writing its header leaves it empty.
            Some(bytes) if bytes.is_empty() => None,
            Some(bytes) => match scan_file(&bytes) {
                Ok((found, scan)) if found == want => Some((bytes.len(), scan)),
                Ok((found, _)) => {
                    recovery.stale_reason = Some(format!(
                        "belongs to run {:#x} agent {}, not run {run_id:#x} agent {agent}",
                        found.run_id, found.agent
                    ));
                    recovery.stale = Some(set_aside(path)?);
                    None
                }
                Err(e) => {
                    recovery.stale_reason = Some(format!("not a journal: {e}"));
                    recovery.stale = Some(set_aside(path)?);
                    None
                }
            },
        };
        let file = match keep {
            Some((len, scan)) => {
                let file = OpenOptions::new()
                    .append(true)
                    .open(path)
                    .map_err(io(path, "opening for append"))?;
                if scan.good_len < len {
                    file.set_len(scan.good_len as u64)
                        .map_err(io(path, "truncating the damaged tail"))?;
                    file.sync_all()
                        .map_err(io(path, "syncing the truncation"))?;
                    recovery.truncated_bytes = (len - scan.good_len) as u64;
                }
                recovery.records = scan.records;
                recovery.damage = scan.damage;
                file
            }
            None => {
                recovery.created = true;
                create(path, &want)?
            }
        };
        Ok((
            Journal {
                file,
                path: path.to_path_buf(),
                policy: fsync,
                unsynced: 0,
                buf: Vec::with_capacity(64),
            },
            recovery,
        ))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn policy(&self) -> FsyncPolicy {
        self.policy
    }

    /// Appends one record with a single write, then syncs as the policy says.
    pub fn append(&mut self, rec: &JournalRecord) -> Result<(), JournalError> {
        self.buf.clear();
        encode_record(rec, &mut self.buf);
        self.file
            .write_all(&self.buf)
            .map_err(io(&self.path, "appending"))?;
        self.unsynced = self.unsynced.saturating_add(1);
        let due = match self.policy {
            FsyncPolicy::Always => true,
            FsyncPolicy::Every(n) => self.unsynced >= n,
            FsyncPolicy::Never => false,
        };
        if due {
            self.sync()?;
        }
        Ok(())
    }

    /// Makes every appended record durable now.
    pub fn sync(&mut self) -> Result<(), JournalError> {
        if self.unsynced > 0 {
            self.file.sync_data().map_err(io(&self.path, "syncing"))?;
            self.unsynced = 0;
        }
        Ok(())
    }
}

/// Creates a journal with its header, durable (file and directory entry) before returning.
fn create(path: &Path, header: &JournalHeader) -> Result<File, JournalError> {
    let mut file = OpenOptions::new()
        .create(true)
        .truncate(true)
        .write(true)
        .open(path)
        .map_err(io(path, "creating"))?;
    let h = encode_header(header);
    debug_assert_eq!(h.len(), HEADER_LEN);
    file.write_all(&h).map_err(io(path, "writing the header"))?;
    file.sync_all().map_err(io(path, "syncing the header"))?;
    sync_dir(path)?;
    // Reopened in append mode so every later write goes to the end.
    drop(file);
    OpenOptions::new()
        .append(true)
        .open(path)
        .map_err(io(path, "opening for append"))
}

/// Renames `path` to the first free `<name>.stale-<n>` (n = 1, 2, …).
fn set_aside(path: &Path) -> Result<PathBuf, JournalError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "journal".into());
    let mut n = 1u32;
    let target = loop {
        let candidate = path.with_file_name(format!("{name}.stale-{n}"));
        if !candidate.exists() {
            break candidate;
        }
        n += 1;
    };
    fs::rename(path, &target).map_err(io(path, "setting the old file aside"))?;
    sync_dir(path)?;
    Ok(target)
}

/// Syncs the directory holding `path`, so a create or rename survives a power cut.
fn sync_dir(path: &Path) -> Result<(), JournalError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(io(dir, "syncing the directory"))
}
