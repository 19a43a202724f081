//! All the hardware-side building blocks together on one emulated rover: the mock rosbridge
//! moves the rover, the fake XBee senses an RSSI field at the rover's position, the serial link
//! and the rosbridge client read both on one clock, and the arrival detector turns them into
//! observations. A goal to a lobby node yields an arrival there and a measurement matching
//! the field. (The process wiring to the agent comes with the multi-process runtime.)

use std::sync::Mutex;
use std::time::{Duration, Instant};

use swarmrank_agent::map::embedded;
use swarmrank_hardware::bridge::{ArrivalDetector, ArrivalParams, Observation, goal_for_node};
use swarmrank_hardware::emulation::{
    FakeXbee, FakeXbeeConfig, MockRosbridge, MockRosbridgeConfig, SharedPosition, pty_pair,
};
use swarmrank_hardware::rosbridge::{ClientEvent, PoseMsgType, RosbridgeClient, RosbridgeConfig};
use swarmrank_hardware::serial::{
    BeaconFilter, LinkEvent, RssiSource, SerialConfig, TrackerConfig, XbeeLink,
};
use swarmrank_hardware::xbee::ApiMode;

static PTY: Mutex<()> = Mutex::new(());

/// -40 dBm at (10, 7), falling 2 dB per metre.
fn field(x: f64, y: f64) -> Option<f64> {
    Some(-40.0 - 2.0 * (x - 10.0).hypot(y - 7.0))
}

#[test]
fn goal_to_a_lobby_node_gives_arrival_and_a_measurement_of_the_field() {
    let bundle = embedded::load("lobby").unwrap();
    let graph = bundle.graph;
    let (start, target) = (0usize, 1usize);
    let epoch = Instant::now();
    let position = SharedPosition::default();

    let mock_cfg = MockRosbridgeConfig {
        pose_type: PoseMsgType::Odometry,
        speed_mps: 2.0,
        start: (graph.node(start).x, graph.node(start).y),
        ..MockRosbridgeConfig::default()
    };
    let mock = MockRosbridge::start_with_position(mock_cfg.clone(), position.clone()).unwrap();

    let (fake, link) = {
        let _g = PTY.lock().unwrap_or_else(|p| p.into_inner());
        let (master, slave) = pty_pair().unwrap();
        let p = position.clone();
        let fake = FakeXbee::spawn(
            Box::new(master),
            FakeXbeeConfig::default(),
            field,
            move || p.get(),
        )
        .unwrap();
        let mut cfg = SerialConfig::new(
            "pty",
            115_200,
            ApiMode::Ap2,
            TrackerConfig::new(
                RssiSource::DbQuery,
                BeaconFilter::Addr64(0x0013_A200_40A1_B2C3),
            ),
        );
        cfg.epoch = Some(epoch);
        (fake, XbeeLink::from_port(Box::new(slave), cfg).unwrap())
    };

    let mut rb = RosbridgeConfig::new(mock.url(), mock_cfg.pose_topic.clone(), mock_cfg.pose_type);
    rb.epoch = Some(epoch);
    let client = RosbridgeClient::spawn(rb).unwrap();

    let params = ArrivalParams {
        radius_m: 0.3,
        dwell_ms: 1000,
        leave_margin_m: 0.1,
    };
    let mut detector = ArrivalDetector::new(&graph, params).unwrap();
    let mut goal_sent = false;
    let mut observations = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut readings = 0;
    while Instant::now() < deadline {
        while let Ok(ev) = link.events().try_recv() {
            match ev {
                LinkEvent::Reading(r) => {
                    readings += 1;
                    detector.on_rssi(r.t_ms, r.dbm);
                }
                LinkEvent::Fatal(e) => panic!("serial link failed: {e}"),
                _ => {}
            }
        }
        while let Ok(ev) = client.events().try_recv() {
            if let ClientEvent::Pose(p) = ev {
                observations.extend(detector.on_pose(p.t_ms, p.pose.x, p.pose.y, p.pose.yaw));
                // Leave the start node once the first arrival there is out of the way.
                if !goal_sent && detector.at_node() == Some(start) {
                    let g = goal_for_node(&graph, target, "map", Some((p.pose.x, p.pose.y)));
                    client.send_goal(g.unwrap());
                    goal_sent = true;
                }
            }
        }
        if observations
            .iter()
            .any(|o| matches!(o, Observation::Arrival { node, .. } if *node == target))
        {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let arrivals: Vec<usize> = observations
        .iter()
        .filter_map(|o| match o {
            Observation::Arrival { node, .. } => Some(*node),
            _ => None,
        })
        .collect();
    assert_eq!(arrivals, vec![start, target], "readings {readings}");
    let (tx, ty) = (graph.node(target).x, graph.node(target).y);
    let expected = field(tx, ty).unwrap();
    let m = observations
        .iter()
        .rev()
        .find_map(|o| match o {
            Observation::Measurement {
                node,
                value,
                samples,
                ..
            } if *node == target => Some((*value, *samples)),
            _ => None,
        })
        .expect("a measurement at the target");
    // The rover is parked for most of the window; the last 0.3 m of the approach (2 dB/m)
    // and the 1 dB quantisation account for the rest.
    assert!(
        (m.0 - expected).abs() < 1.5,
        "measured {m:?}, field {expected}"
    );
    assert!(m.1 >= 10, "{m:?}");
    client.stop();
    link.stop();
    fake.stop();
    mock.stop();
}
