//! The error of a file that a setting names (a TLS certificate or key, a signing key, the
//! members' public keys): it names the setting, the file and what is wrong, the same way
//! for every such file, e.g. `tls.cert = /etc/swarmrank/member-3.pem: expired on …`.

use std::path::Path;

/// Why the file a setting names was refused; `field` is the setting (`tls.ca`,
/// `signing.key`, a flag such as `--dir`).
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum SettingFileError {
    #[error("{field} = {path}: cannot read it: {detail}")]
    Read {
        field: &'static str,
        path: String,
        detail: String,
    },
    #[error("{field} = {path}: {detail}")]
    Invalid {
        field: &'static str,
        path: String,
        detail: String,
    },
}

impl SettingFileError {
    /// `path` could not be read (`detail`: the system's reason).
    pub fn read(field: &'static str, path: &Path, detail: impl ToString) -> SettingFileError {
        SettingFileError::Read {
            field,
            path: path.display().to_string(),
            detail: detail.to_string(),
        }
    }

    /// `path` was read but does not hold what `field` needs.
    pub fn invalid(
        field: &'static str,
        path: &Path,
        detail: impl Into<String>,
    ) -> SettingFileError {
        SettingFileError::Invalid {
            field,
            path: path.display().to_string(),
            detail: detail.into(),
        }
    }
}

/// The text of the file `field` names.
pub fn read_to_string(field: &'static str, path: &Path) -> Result<String, SettingFileError> {
    std::fs::read_to_string(path).map_err(|e| SettingFileError::read(field, path, e))
}
