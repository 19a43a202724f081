//! Serial I/O to the XBee ([`XbeeLink`], with the `serialport` crate) and the sans-IO RSSI
//! protocol logic it runs ([`RssiTracker`]).

pub mod link;
pub mod tracker;

pub use link::{LinkEvent, LinkSummary, SerialConfig, SerialError, XbeeLink, no_frames_advice};
pub use tracker::{
    Action, BeaconFilter, RadioInfo, RssiReading, RssiSource, RssiTracker, TrackerConfig,
    TrackerStats,
};
