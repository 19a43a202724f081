//! Why a trial folder or a ground-truth file could not be written or read. Every content error
//! names the file, and for CSV rows the line (1 = the header) and the column.

use std::path::PathBuf;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum TrialError {
    #[error("{}: {source}", file.display())]
    Io {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: missing ({what})", file.display())]
    Missing { file: PathBuf, what: &'static str },
    /// A bad value in a CSV row or a missing column (then `line` is 1, the header).
    #[error("{file} line {line}, field `{field}`: {reason}")]
    Field {
        file: String,
        line: u64,
        field: String,
        reason: String,
    },
    /// A CSV row that is not a row (wrong number of fields, bad UTF-8).
    #[error("{file} line {line}: {reason}")]
    Line {
        file: String,
        line: u64,
        reason: String,
    },
    /// `trial.toml` is not valid or has a bad value (the reason names the key).
    #[error("{file}: {reason}")]
    Meta { file: String, reason: String },
    /// A file that is well-formed row by row but wrong as a whole (e.g. a node missing from
    /// the ground truth).
    #[error("{file}: {reason}")]
    Content { file: String, reason: String },
    /// Several rover folders that cannot form one trial.
    #[error("cannot merge the rover folders of {}: {reason}", dir.display())]
    Merge { dir: PathBuf, reason: String },
    #[error("writing {file}: {reason}")]
    Write { file: String, reason: String },
}

impl TrialError {
    /// The file the error is about.
    pub fn file(&self) -> String {
        match self {
            TrialError::Io { file, .. } | TrialError::Missing { file, .. } => {
                file.display().to_string()
            }
            TrialError::Field { file, .. }
            | TrialError::Line { file, .. }
            | TrialError::Meta { file, .. }
            | TrialError::Content { file, .. }
            | TrialError::Write { file, .. } => file.clone(),
            TrialError::Merge { dir, .. } => dir.display().to_string(),
        }
    }

    /// `(line, field)` of a row error.
    pub fn line_field(&self) -> Option<(u64, &str)> {
        match self {
            TrialError::Field { line, field, .. } => Some((*line, field)),
            _ => None,
        }
    }
}
