//! Files that hold a secret (the swarm key, a member's TLS private key, the CA's key): written
//! owner-only every time, and refused when anyone else may read them.
//!
//! * **Writing.** [`write_private`] creates the file with mode 0600 *and* sets 0600 on an
//!   existing one before writing: `open(…, mode)` applies the mode only when it creates the
//!   file, so re-issuing a key over a 0644 file would otherwise keep it world-readable.
//! * **Reading.** [`check_private`] refuses a file that the group or others may read or
//!   write (any of mode 0o077), as ssh does with a private key: a key others can read is no
//!   longer this rover's alone, and starting with it would hide that.

use std::io::Write;
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::Path;

/// Why a secret file was refused or could not be written.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum SecretFileError {
    #[error("{path}: cannot read it: {detail}")]
    Io { path: String, detail: String },
    #[error(
        "{path}: mode {mode:04o} lets the group or others read it; a private key must be \
         owner-only (chmod 600 {path})"
    )]
    Readable { path: String, mode: u32 },
}

fn io(path: &Path, e: std::io::Error) -> SecretFileError {
    SecretFileError::Io {
        path: path.display().to_string(),
        detail: e.to_string(),
    }
}

/// Refuses `path` unless only its owner may read or write it (see the module docs).
pub fn check_private(path: &Path) -> Result<(), SecretFileError> {
    let meta = std::fs::metadata(path).map_err(|e| io(path, e))?;
    let mode = meta.permissions().mode() & 0o7777;
    if mode & 0o077 != 0 {
        return Err(SecretFileError::Readable {
            path: path.display().to_string(),
            mode,
        });
    }
    Ok(())
}

/// Writes `bytes` to `path` with mode 0600, also when the file already exists with a wider
/// mode (the mode is set before the secret is written).
pub fn write_private(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(path)?;
    f.set_permissions(std::fs::Permissions::from_mode(0o600))?;
    f.write_all(bytes)?;
    f.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A key re-written over a world-readable file ends up 0600; a readable one is refused
    /// with its mode, an owner-only one passes.
    #[test]
    fn rewritten_keys_are_owner_only_and_readable_ones_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("k");
        std::fs::write(&path, "old").unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        assert_eq!(
            check_private(&path),
            Err(SecretFileError::Readable {
                path: path.display().to_string(),
                mode: 0o644
            })
        );
        write_private(&path, b"new").unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
        check_private(&path).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o640)).unwrap();
        assert!(matches!(
            check_private(&path),
            Err(SecretFileError::Readable { mode: 0o640, .. })
        ));
        assert!(matches!(
            check_private(&dir.path().join("missing")),
            Err(SecretFileError::Io { .. })
        ));
    }
}
