//! The bridge between the rover (XBee + ROS) and the agent, its pure parts:
//!
//! * [`config`] / [`swarm_config`]: the TOML configuration;
//! * [`arrival`]: the arrival detector that turns poses and RSSI readings into the
//!   observations the world process publishes (position, arrival at a node, measurement);
//! * [`launch_spec`](mod@launch_spec): the agent's launch spec for this rover;
//! * [`world_link`]: the world's realtime role for one agent (frames in, frames and goals out);
//! * [`restart`]: the agent's restart backoff;
//! * [`ros_out`]: the ranking and estimates published back to ROS (a JSON string and RViz
//!   markers), at a bounded rate.
//!
//! The process wiring (serial, rosbridge, iceoryx2, the agent child) is `swarmrank-bridge
//! run`, in the binary.

pub mod arrival;
pub mod config;
pub mod launch_spec;
pub mod recording;
pub mod restart;
pub mod ros_out;
pub mod swarm_config;
pub mod world_link;

pub use arrival::{
    ArrivalDetector, ArrivalError, ArrivalParams, ArrivalStats, Observation, goal_for_node,
};
pub use config::{BridgeConfig, ConfigError};
pub use launch_spec::launch_spec;
pub use recording::{BridgeRecorder, FrameBuilder, RECORDING_FILE, bridge_scene};
pub use restart::RestartPolicy;
pub use ros_out::{Publication, RosOut, RosOutSection, RosOutStats};
pub use world_link::{Output, WorldLink, WorldLinkStats};
