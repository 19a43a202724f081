//! What can go wrong writing or reading a recording.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "{}: exists and is not a recording swarmrank wrote; it is left as it is: choose \
         another file name, or move it away",
        path.display()
    )]
    Foreign { path: PathBuf },
    #[error("writing the recording: {0}")]
    Write(std::io::Error),
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error("encoding a message: {0}")]
    Encode(String),
    #[error("{topic}: message {index} does not decode: {reason}")]
    Decode {
        topic: String,
        index: u64,
        reason: String,
    },
    #[error("not a swarmrank recording: no {0} message")]
    Missing(&'static str),
    #[error("recording format {found}, this build reads format {expected}")]
    Format { found: u32, expected: u32 },
    #[error("the recording is already finished")]
    Finished,
    #[error("the recording's writer thread panicked")]
    WriterPanicked,
    #[error("Foxglove live server: {0}")]
    Live(String),
}
