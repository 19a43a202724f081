//! Trial folders: what a real (or emulated) trial leaves on disk, written by
//! [`TrialRecorder`] while the bridge runs and read back by [`TrialReader`] for
//! `swarmrank replay` — the paper's real-trial method (record everything, estimate afterwards).
//!
//! # Format (version 1)
//!
//! A trial folder holds plain CSV files (comma separated, one header line, `.` decimals, no
//! index column, so `pandas.read_csv(path)` loads each one as is) and a TOML description:
//!
//! | file | columns | one row per |
//! |---|---|---|
//! | `trial.toml` | see below | – |
//! | `rssi.csv` | `t_s, robot, rssi_dbm, source` | raw RSSI reading of the beacon |
//! | `poses.csv` | `t_s, robot, x_m, y_m, yaw` | pose (map frame; yaw in rad, empty if unknown) |
//! | `arrivals.csv` | `t_s, robot, node` | arrival at a patrol node (radius + dwell) |
//! | `measurements.csv` | `t_s, [step,] robot, node, value, samples, window_start_s, window_end_s, pose_var_m2` | measurement: `value` = mean RSSI (dBm) over the dwell window; `pose_var_m2` the dwell's mean per-axis pose variance (0: none reported; the column is optional when read) |
//! | `ground_truth.csv` (optional) | `node, rssi_dbm[, std, samples]` | node: the survey's mean RSSI |
//! | `agent_estimates.csv` (optional) | `node, simple_mean, weighted_mean, gbp_mean, gbp_var, unary_prec, unary_sum` | node: the rover agent's final estimates and table (written by `swarmrank-bridge run`) |
//!
//! * `t_s`: seconds since the trial's start (`trial.toml`'s `start_unix_ms`), written with
//!   millisecond resolution; all files of one folder share that clock.
//! * `robot`: the robot id (`patrol.robot` of the bridge config), `node`: a patrol node id of
//!   the trial's map.
//! * `source`: `db` (a `DB` query after a Zigbee `0x90`), `frame` (the RSSI byte of an
//!   802.15.4 `0x80`/`0x81`) or `sim` (a simulated receiver).
//! * `step` is present only when the measurements come from a stepped simulation; a rover
//!   recording has no such column. `samples` is the number of readings averaged.
//! * Rows are written in the order the bridge saw them, which is time order per file; the
//!   reader sorts each file by `t_s` (stably), so a hand-edited or concatenated file is fine.
//! * `measurements.csv` also carries `robot, node, value`, so `swarmrank estimate --measurements`
//!   reads it directly.
//! * Only `trial.toml` and `measurements.csv` are required to load a folder; the other CSVs
//!   are loaded when present (a trial reduced to its measurements still replays).
//!
//! `trial.toml`:
//!
//! ```toml
//! format = 1
//! swarmrank_version = "0.1.0"
//! name = "lobby-2024-05-02-run3"
//! map = "lobby"                 # embedded map name or path of the patrol graph
//! robots = [0, 1, 2, 3]         # robot ids recorded in this folder
//! start_unix_ms = 1714651200000 # wall clock of t_s = 0
//! start_utc = "2024-05-02T12:00:00.000Z"
//! duration_s = 612.35           # filled when the recorder finishes
//! notes = ""
//!
//! [counts]                      # rows per file, filled when the recorder finishes
//! rssi = 48000
//! poses = 24000
//! arrivals = 160
//! measurements = 158
//!
//! [bridge]                      # echo of the bridge's TOML configuration, if any
//! # [generator]                 # parameters of a synthetic trial, if any
//! ```
//!
//! Unknown keys are ignored (forward compatibility); a `format` newer than this reader's is
//! refused.
//!
//! # One folder per rover
//!
//! On real rovers each bridge records its own folder (`robots = [k]`). A folder whose
//! sub-folders are trial folders is one trial of several rovers: [`TrialReader::load_any`]
//! merges them, shifting each rover's times by its `start_unix_ms` so they share one clock
//! (keep the rovers' clocks synchronised, e.g. chrony against one of them).

pub mod csvread;
mod error;
mod estimates;
mod meta;
mod reader;
mod recorder;
mod rows;
mod truth;

pub use error::TrialError;
pub use estimates::{
    AGENT_ESTIMATES, EstimateRow, read_agent_estimates, rows_of, write_agent_estimates,
};
pub use meta::{FORMAT_VERSION, PeerLinks, RowCounts, TrialMeta, utc_string};
pub use reader::{Trial, TrialReader};
pub use recorder::{
    FolderRecorder, RecorderOptions, TrialRecorder, TrialSinks, create_trial_folder,
};
pub use rows::{ArrivalRow, MeasurementRow, PoseRow, RssiOrigin, RssiRow};
pub use truth::{GroundTruth, read_ground_truth, write_ground_truth};

/// File names inside a trial folder.
pub mod files {
    pub const META: &str = "trial.toml";
    pub const RSSI: &str = "rssi.csv";
    pub const POSES: &str = "poses.csv";
    pub const ARRIVALS: &str = "arrivals.csv";
    pub const MEASUREMENTS: &str = "measurements.csv";
    pub const GROUND_TRUTH: &str = "ground_truth.csv";
}
