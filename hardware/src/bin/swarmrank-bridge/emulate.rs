//! `swarmrank-bridge emulate --config-out FILE`: an emulated rover for demos and resource
//! measurements without hardware — a mock rosbridge on 127.0.0.1 (moving the rover towards its
//! goals) and a fake XBee on a pseudo-terminal (20 Hz beacon by default, RSSI from a
//! log-distance field around the map's centre: -35 dBm at 1 m, exponent 2.5). It writes a
//! bridge configuration pointing at both, so that `swarmrank-bridge run --config FILE` drives
//! this rover, and runs until SIGINT/SIGTERM.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use serialport::SerialPort;
use swarmrank_hardware::bridge::BridgeConfig;
use swarmrank_hardware::emulation::{
    FakeXbee, FakeXbeeConfig, MockRosbridge, MockRosbridgeConfig, SharedPosition, pty_pair,
};
use swarmrank_hardware::rosbridge::{PoseMsgType, RosDistro};
use swarmrank_protocol::transport::supervise;

/// Options of `emulate`.
pub struct EmulateArgs {
    pub config_out: PathBuf,
    pub map: String,
    pub rate_hz: f64,
    pub speed_mps: f64,
    pub trial_dir: String,
    pub state_dir: String,
}

pub fn emulate(args: &EmulateArgs) -> Result<()> {
    supervise::install_stop_handler().context("installing signal handlers")?;
    let mut config = BridgeConfig::default();
    config.patrol.map = args.map.clone();
    let graph = config.load_map()?.graph;
    let nodes = graph.nodes();
    let cx = nodes.iter().map(|n| n.x).sum::<f64>() / nodes.len().max(1) as f64;
    let cy = nodes.iter().map(|n| n.y).sum::<f64>() / nodes.len().max(1) as f64;
    let start = nodes.first().map_or((0.0, 0.0), |n| (n.x + 0.5, n.y));

    let position = SharedPosition::default();
    let mock = MockRosbridge::start_with_position(
        MockRosbridgeConfig {
            pose_type: PoseMsgType::Odometry,
            distro: RosDistro::Ros2,
            speed_mps: args.speed_mps,
            start,
            ..MockRosbridgeConfig::default()
        },
        position.clone(),
    )
    .context("starting the mock rosbridge")?;
    let (master, slave) = pty_pair().context("opening a pseudo-terminal")?;
    let port = slave.name().context("the pseudo-terminal has no name")?;
    let field = move |x: f64, y: f64| {
        let d = (x - cx).hypot(y - cy).max(1.0);
        Some(-35.0 - 25.0 * d.log10())
    };
    let p = position.clone();
    let fake = FakeXbee::spawn(
        Box::new(master),
        FakeXbeeConfig {
            rate_hz: args.rate_hz,
            ..FakeXbeeConfig::default()
        },
        field,
        move || p.get(),
    )
    .context("starting the fake XBee")?;

    config.serial.port = port.clone();
    config.serial.beacon = format!("{:016X}", FakeXbeeConfig::default().beacon64);
    config.rosbridge.url = mock.url();
    config.rosbridge.pose_topic = "/merged_odom".into();
    config.rosbridge.pose_type = PoseMsgType::Odometry;
    config.patrol.speed_mps = args.speed_mps;
    config.swarm.name = "emulated".into();
    config.trial.dir = args.trial_dir.clone();
    config.agent.state_dir = args.state_dir.clone();
    config.validate()?;
    let text = toml::to_string(&config).context("rendering the configuration")?;
    std::fs::write(&args.config_out, text)
        .with_context(|| format!("writing {}", args.config_out.display()))?;
    eprintln!(
        "swarmrank-bridge emulate: XBee on {port} ({} Hz), rosbridge at {}, config in {}",
        args.rate_hz,
        mock.url(),
        args.config_out.display()
    );
    while !supervise::stop_requested() {
        std::thread::sleep(Duration::from_millis(100));
    }
    fake.stop();
    mock.stop();
    drop(slave);
    Ok(())
}
