//! One emulated rover's hardware: a mock rosbridge moving it (started by the caller, so a
//! test can start it inside the rover's network namespace) and a fake XBee on a pty sensing
//! sim-world's RSSI field at the rover's position.

use std::io;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use serialport::SerialPort;
use swarmrank_agent::map::PatrolGraph;
use swarmrank_hardware::emulation::{
    FakeXbee, FakeXbeeConfig, MockRosbridge, MockRosbridgeConfig, SharedPosition, pty_pair,
};
use swarmrank_hardware::rosbridge::PoseMsgType;
use swarmrank_sim_world::field::RssiField;

use super::STARTS;

/// Opening ptys is serialised: parallel tests in one process otherwise race for them.
static PTY: Mutex<()> = Mutex::new(());

pub struct EmulatedRover {
    pub mock: MockRosbridge,
    pub fake: FakeXbee,
    /// The pty's slave end, held open for the whole run.
    pub slave: serialport::TTYPort,
    /// The slave's device path (the bridge's serial port).
    pub port: String,
}

impl EmulatedRover {
    pub fn stop(self) {
        self.fake.stop();
        self.mock.stop();
    }
}

/// Rover `r`, starting 0.7 m off its start node (the bridge first drives to the nearest
/// node). `start_mock` starts the mock rosbridge with this configuration and position.
pub fn start_rover(
    r: usize,
    graph: &PatrolGraph,
    field: &Arc<RssiField>,
    epoch: Instant,
    start_mock: impl FnOnce(MockRosbridgeConfig, SharedPosition) -> io::Result<MockRosbridge>,
) -> EmulatedRover {
    let node = graph.node(STARTS[r]);
    let position = SharedPosition::default();
    let mock = start_mock(
        MockRosbridgeConfig {
            pose_type: PoseMsgType::Odometry,
            speed_mps: 2.0,
            start: (node.x + 0.7, node.y),
            ..MockRosbridgeConfig::default()
        },
        position.clone(),
    )
    .expect("mock rosbridge");
    let _g = PTY.lock().unwrap_or_else(|p| p.into_inner());
    let (master, slave) = pty_pair().expect("pty pair");
    let port = slave.name().expect("pty slave name");
    let mut rx = field.receiver(7, r as u32);
    let f = field.clone();
    let sense = move |x: f64, y: f64| {
        rx.sample(&f, x, y, epoch.elapsed().as_secs_f64())
            .map(f64::from)
    };
    let fake = FakeXbee::spawn(
        Box::new(master),
        FakeXbeeConfig::default(),
        sense,
        move || position.get(),
    )
    .expect("fake xbee");
    EmulatedRover {
        mock,
        fake,
        slave,
        port,
    }
}
