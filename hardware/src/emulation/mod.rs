//! Emulated hardware for tests and demos without a rover: a fake XBee on a pseudo-terminal and
//! a mock rosbridge server on 127.0.0.1 that drives an emulated rover, and a user-space
//! link shaper (a TCP relay per link) for emulated networks between rovers.

pub mod fake_xbee;
pub mod link_shaper;
pub mod mock_rosbridge;

pub use fake_xbee::{
    FakeXbee, FakeXbeeConfig, FakeXbeeStats, Firmware, RssiField, SharedPosition, pty_pair,
};
pub use mock_rosbridge::{MockRosbridge, MockRosbridgeConfig, MockStats, RecordedPublish};
