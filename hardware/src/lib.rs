//! swarmrank-hardware: the rover side of swarmrank.
//!
//! * [`xbee`]: a pure XBee API codec (AP=1/2, resynchronising decoder);
//! * [`serial`]: the serial link to the XBee (reader thread, DB-query / per-packet RSSI), with
//!   its protocol logic in the sans-IO [`serial::RssiTracker`];
//! * [`rosbridge`]: a rosbridge v2 WebSocket client for poses and navigation goals;
//! * [`bridge`]: the bridge's TOML config and the pure arrival detector that turns poses and
//!   RSSI readings into the observations the world process publishes;
//! * [`trial`]: trial folders (CSV + trial.toml) recorded while the bridge runs, read back for
//!   `swarmrank replay`, and the survey's ground-truth file;
//! * [`emulation`]: a fake XBee on a pseudo-terminal and a mock rosbridge server, for tests
//!   without hardware.

pub mod bridge;
pub mod emulation;
pub mod rosbridge;
pub mod serial;
mod stoppable;
pub mod trial;
pub mod xbee;
