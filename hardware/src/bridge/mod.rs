//! The bridge between the rover (XBee + ROS) and the agent: its configuration ([`config`]) and
//! the pure arrival detector ([`arrival`]) that turns poses and RSSI readings into the
//! observations the world process publishes (position, arrival at a node, measurement).
//! The process wiring (iceoryx2 to the agent) comes with the multi-process runtime.

pub mod arrival;
pub mod config;

pub use arrival::{
    ArrivalDetector, ArrivalError, ArrivalParams, ArrivalStats, Observation, goal_for_node,
};
pub use config::{BridgeConfig, ConfigError};
