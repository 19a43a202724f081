//! Poses in and navigation goals out over rosbridge v2 (JSON over a WebSocket), which every
//! Leo Rover already serves on port 9090. [`msg`] builds and parses the messages (pure);
//! [`timing`] holds the backoff and stale-pose logic (pure); [`viz`] the messages published
//! for viewers (std_msgs/String, visualization_msgs/MarkerArray); [`client`] runs the
//! connection.

pub mod client;
pub mod msg;
pub mod nav;
pub mod timing;
pub mod viz;

pub use client::{
    ClientEvent, ClientRole, PoseUpdate, PublishStats, RosbridgeClient, RosbridgeConfig,
    RosbridgeError, WsUrl, parse_ws_url,
};
pub use msg::{Goal, PoseMsgType, PoseSample, RosDistro, RosTime};
pub use timing::{Backoff, Freshness, StaleMonitor};
