//! Emulated hardware for tests and demos without a rover: a fake XBee on a pseudo-terminal and
//! a mock rosbridge server on 127.0.0.1 that drives an emulated rover.

pub mod fake_xbee;
pub mod mock_rosbridge;

pub use fake_xbee::{
    FakeXbee, FakeXbeeConfig, FakeXbeeStats, Firmware, RssiField, SharedPosition, pty_pair,
};
pub use mock_rosbridge::{MockRosbridge, MockRosbridgeConfig, MockStats, RecordedPublish};
