//! What runs write to disk: `run.json`, `runs.csv`, `trace.csv`, `visits.csv`, `series.csv`, `calibration.csv`,
//! `map.png`, into a folder that appears whole or not at all ([`result_dir`]).
//!
//! Nothing here depends on wall-clock time, so the same seed writes the same bytes.

pub mod result_contents;
pub mod result_dir;
pub mod run_files;
pub mod run_json;
pub mod runs_csv;
pub mod trace_csv;

pub use result_contents::RESULT_FILES;
pub use result_dir::{ResultDir, ResultDirError, lock_folder, write_whole};
pub use run_files::{RunFiles, Runtime};
pub use run_json::{RunSummary, write_run_json};
pub use runs_csv::{RunsRow, runs_rows, write_runs_csv, write_series_csv};
pub use trace_csv::CsvTrace;
