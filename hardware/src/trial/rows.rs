//! One row of each trial CSV, as read back.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::serial::RssiSource;

/// Where a raw RSSI reading came from (`source` column).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RssiOrigin {
    /// A local `DB` query after a Zigbee `0x90` from the beacon.
    Db,
    /// The RSSI byte of an 802.15.4 `0x80` / `0x81` frame.
    Frame,
    /// A simulated receiver (synthetic trials).
    Sim,
}

impl RssiOrigin {
    pub fn as_str(self) -> &'static str {
        match self {
            RssiOrigin::Db => "db",
            RssiOrigin::Frame => "frame",
            RssiOrigin::Sim => "sim",
        }
    }
}

impl From<RssiSource> for RssiOrigin {
    fn from(s: RssiSource) -> Self {
        match s {
            RssiSource::DbQuery => RssiOrigin::Db,
            RssiSource::PerPacket => RssiOrigin::Frame,
        }
    }
}

impl fmt::Display for RssiOrigin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for RssiOrigin {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "db" => Ok(RssiOrigin::Db),
            "frame" => Ok(RssiOrigin::Frame),
            "sim" => Ok(RssiOrigin::Sim),
            other => Err(format!("expected db, frame or sim, got `{other}`")),
        }
    }
}

/// `rssi.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RssiRow {
    pub t_s: f64,
    pub robot: u32,
    pub rssi_dbm: f64,
    pub source: RssiOrigin,
}

/// `poses.csv` (map frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseRow {
    pub t_s: f64,
    pub robot: u32,
    pub x_m: f64,
    pub y_m: f64,
    /// rad; NaN when the file left it empty.
    pub yaw: f64,
}

/// `arrivals.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArrivalRow {
    pub t_s: f64,
    pub robot: u32,
    pub node: usize,
}

/// `measurements.csv`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasurementRow {
    pub t_s: f64,
    /// Simulation step, for synthetic trials.
    pub step: Option<u64>,
    pub robot: u32,
    pub node: usize,
    /// Mean RSSI over the dwell window, dBm.
    pub value: f64,
    /// Readings averaged (None if the file has no `samples` column or leaves it empty).
    pub samples: Option<u32>,
    pub window_start_s: Option<f64>,
    pub window_end_s: Option<f64>,
    /// Mean per-axis pose variance (m²) over the dwell, from the localiser's covariance
    /// (None if the file has no `pose_var_m2` column or leaves it empty).
    pub pose_var: Option<f64>,
    /// Line of the row in its file (1 = header), for later error messages.
    pub line: u64,
}
