//! The rosbridge client against the mock server on 127.0.0.1: goals move the emulated rover
//! and the pose converges; both stamp styles and message types; NaN covariances; unknown
//! topics; status messages mid-stream; stale poses; reconnect after the server drops the
//! connection; the bridge's ros_out topics advertised and published at their bounded rate.
//! Every wait has a generous deadline so a failure cannot hang the suite.

use std::time::{Duration, Instant};

use swarmrank_agent::estimate::Estimate;
use swarmrank_agent::machine::AgentCounters;
use swarmrank_agent::map::embedded;
use swarmrank_hardware::bridge::ros_out::{RosOut, RosOutSection, rank_order};
use swarmrank_hardware::emulation::{MockRosbridge, MockRosbridgeConfig};
use swarmrank_hardware::rosbridge::viz::SPHERE;
use swarmrank_hardware::rosbridge::{
    ClientEvent, Goal, PoseMsgType, PoseUpdate, RosDistro, RosTime, RosbridgeClient,
    RosbridgeConfig,
};
use swarmrank_protocol::frames::TelemetryRef;

const DEADLINE: Duration = Duration::from_secs(15);

fn client_for(mock: &MockRosbridge, cfg: &MockRosbridgeConfig) -> RosbridgeClient {
    let mut c = RosbridgeConfig::new(mock.url(), cfg.pose_topic.clone(), cfg.pose_type);
    c.distro = cfg.distro;
    c.goal_topic = cfg.goal_topic.clone();
    c.stale_after = Duration::from_millis(400);
    c.backoff_initial = Duration::from_millis(50);
    c.backoff_max = Duration::from_millis(400);
    RosbridgeClient::spawn(c).unwrap()
}

/// Waits for the first event satisfying `pred`, returning it and every event seen on the way.
fn wait_for(
    client: &RosbridgeClient,
    mut pred: impl FnMut(&ClientEvent) -> bool,
) -> (ClientEvent, Vec<ClientEvent>) {
    let end = Instant::now() + DEADLINE;
    let mut seen = Vec::new();
    while Instant::now() < end {
        if let Some(e) = client.recv_timeout(Duration::from_millis(100)) {
            if pred(&e) {
                return (e, seen);
            }
            seen.push(e);
        }
    }
    panic!("timed out; events seen: {seen:?}");
}

fn is_pose(e: &ClientEvent) -> bool {
    matches!(e, ClientEvent::Pose(_))
}

fn pose_near(x: f64, y: f64, tol: f64) -> impl FnMut(&ClientEvent) -> bool {
    move |e| matches!(e, ClientEvent::Pose(PoseUpdate { pose, .. }) if (pose.x - x).hypot(pose.y - y) < tol)
}

fn goal(x: f64, y: f64) -> Goal {
    Goal {
        frame_id: "map".into(),
        x,
        y,
        yaw: 0.0,
    }
}

#[test]
fn goal_moves_the_rover_and_the_pose_converges_in_both_distros() {
    let cases = [
        (RosDistro::Ros2, PoseMsgType::Odometry, false),
        (RosDistro::Ros1, PoseMsgType::Odometry, false),
        (
            RosDistro::Ros2,
            PoseMsgType::PoseWithCovarianceStamped,
            true,
        ),
        (
            RosDistro::Ros1,
            PoseMsgType::PoseWithCovarianceStamped,
            true,
        ),
    ];
    for (distro, pose_type, nan) in cases {
        let cfg = MockRosbridgeConfig {
            distro,
            pose_type,
            pose_topic: if pose_type == PoseMsgType::Odometry {
                "/merged_odom".into()
            } else {
                "/amcl_pose".into()
            },
            speed_mps: 4.0,
            start: (1.0, 1.0),
            nan_covariance: nan,
            ..MockRosbridgeConfig::default()
        };
        let mock = MockRosbridge::start(cfg.clone()).unwrap();
        assert!(mock.url().starts_with("ws://127.0.0.1:"));
        let client = client_for(&mock, &cfg);
        let (first, _) = wait_for(&client, is_pose);
        let ClientEvent::Pose(p) = first else {
            unreachable!()
        };
        assert_eq!((p.pose.x, p.pose.y), (1.0, 1.0));
        assert!(
            p.pose.stamp.is_some_and(|s| s.sec > 1_600_000_000),
            "{distro:?}"
        );
        client.send_goal(goal(3.0, 2.5));
        let (_, seen) = wait_for(&client, pose_near(3.0, 2.5, 1e-6));
        assert_eq!(mock.goal(), Some((3.0, 2.5)));
        // The pose moved monotonically towards the goal, and nothing was unreadable.
        assert!(
            !seen.iter().any(|e| matches!(
                e,
                ClientEvent::BadMessage(_) | ClientEvent::Disconnected { .. }
            )),
            "{distro:?} {pose_type:?}: {seen:?}"
        );
        let d: Vec<f64> = seen
            .iter()
            .filter_map(|e| match e {
                ClientEvent::Pose(p) => Some((p.pose.x - 3.0).hypot(p.pose.y - 2.5)),
                _ => None,
            })
            .collect();
        assert!(d.windows(2).all(|w| w[1] <= w[0] + 1e-9), "{d:?}");
        assert_eq!(
            mock.stats()
                .advertises
                .load(std::sync::atomic::Ordering::Relaxed),
            1
        );
        client.stop();
        mock.stop();
    }
}

#[test]
fn reconnects_resubscribes_and_resends_the_goal() {
    let cfg = MockRosbridgeConfig {
        speed_mps: 1.0,
        ..MockRosbridgeConfig::default()
    };
    let mock = MockRosbridge::start(cfg.clone()).unwrap();
    let client = client_for(&mock, &cfg);
    wait_for(&client, is_pose);
    client.send_goal(goal(50.0, 0.0));
    wait_for(
        &client,
        |e| matches!(e, ClientEvent::Pose(p) if p.pose.x > 0.05),
    );
    mock.drop_connections();
    wait_for(&client, |e| matches!(e, ClientEvent::Disconnected { .. }));
    wait_for(
        &client,
        |e| matches!(e, ClientEvent::Connected { attempt } if *attempt >= 2),
    );
    wait_for(&client, is_pose);
    let s = mock.stats();
    use std::sync::atomic::Ordering::Relaxed;
    assert!(s.connections.load(Relaxed) >= 2);
    assert!(s.subscribes.load(Relaxed) >= 2);
    // the latest goal was re-sent on the new connection
    assert!(s.goals.load(Relaxed) >= 2);
    client.stop();
    mock.stop();
}

#[test]
fn stale_pose_is_reported_and_cleared() {
    let cfg = MockRosbridgeConfig::default();
    let mock = MockRosbridge::start(cfg.clone()).unwrap();
    let client = client_for(&mock, &cfg);
    wait_for(&client, is_pose);
    mock.set_publishing(false);
    let (e, _) = wait_for(&client, |e| matches!(e, ClientEvent::PoseStale { .. }));
    let ClientEvent::PoseStale { age_ms } = e else {
        unreachable!()
    };
    assert!(age_ms > 400);
    mock.set_publishing(true);
    wait_for(&client, |e| matches!(e, ClientEvent::PoseFresh));
    client.stop();
    mock.stop();
}

#[test]
fn unknown_topic_gives_an_error_status_and_warnings_do_not_break_the_stream() {
    let cfg = MockRosbridgeConfig {
        status_every: Some(3),
        ..MockRosbridgeConfig::default()
    };
    let mock = MockRosbridge::start(cfg.clone()).unwrap();
    // Subscribing to a topic the server does not have.
    let mut wrong = RosbridgeConfig::new(mock.url(), "/no_such_topic", PoseMsgType::Odometry);
    wrong.stale_after = Duration::from_secs(60);
    let c1 = RosbridgeClient::spawn(wrong).unwrap();
    let (e, _) = wait_for(&c1, |e| matches!(e, ClientEvent::Status { .. }));
    assert!(
        matches!(e, ClientEvent::Status { ref level, ref id, .. } if level == "error" && id.as_deref() == Some("swarmrank:pose")),
        "{e:?}"
    );
    c1.stop();
    // Warnings mid-stream: poses keep coming after them.
    let c2 = client_for(&mock, &cfg);
    let (_, before) = wait_for(
        &c2,
        |e| matches!(e, ClientEvent::Status { level, .. } if level == "warning"),
    );
    assert!(before.iter().any(is_pose));
    wait_for(&c2, is_pose);
    c2.stop();
    mock.stop();
}

#[test]
fn unreachable_server_backs_off_without_hanging() {
    // Bind and drop a listener to get a port on 127.0.0.1 with (almost surely) nobody on it.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut c = RosbridgeConfig::new(
        format!("ws://127.0.0.1:{port}"),
        "/odom",
        PoseMsgType::Odometry,
    );
    c.backoff_initial = Duration::from_millis(20);
    c.backoff_max = Duration::from_millis(80);
    let client = RosbridgeClient::spawn(c).unwrap();
    let mut delays = Vec::new();
    while delays.len() < 4 {
        let (e, _) = wait_for(&client, |e| matches!(e, ClientEvent::Disconnected { .. }));
        if let ClientEvent::Disconnected { retry_in, .. } = e {
            delays.push(retry_in.as_millis());
        }
    }
    assert_eq!(delays, vec![20, 40, 80, 80]);
    client.stop();
}

/// A telemetry blob whose GBP estimates are `gbp` (what an agent's step reply carries).
fn telemetry_blob(gbp: &[Estimate]) -> Vec<u8> {
    let none = vec![Estimate::Unknown; gbp.len()];
    TelemetryRef {
        simple: &none,
        weighted: &none,
        gbp,
        unaries: &vec![(0.0, 0.0); gbp.len()],
        kappa: 1.0,
        sigma: 2.0,
        reliability: &[],
        counters: AgentCounters::default(),
    }
    .encode_into(Vec::new())
}

/// The bridge's ros_out path without the bridge: the publisher's decisions on the real clock,
/// sent by the client, recorded by the mock. Both topics are advertised with their types
/// (again after a reconnect), what arrives is bounded by the rate, parses, ranks as fed in,
/// and has a sphere and a label per node; a publish on a topic never advertised is refused.
#[test]
fn ros_out_advertises_and_publishes_ranking_and_markers_at_the_bounded_rate() {
    let graph = embedded::load("lobby").unwrap().graph;
    let n = graph.node_count();
    let est: Vec<Estimate> = (0..n)
        .map(|i| match i {
            4 | 9 => Estimate::Unknown,
            _ => Estimate::Known {
                mean: -50.0 + ((i * 5) % 13) as f64 + i as f64 * 0.001,
                var: 1.0,
            },
        })
        .collect();
    let blob = telemetry_blob(&est);
    let section = RosOutSection {
        rate_hz: 4.0,
        ..RosOutSection::default()
    };
    let mut ros_out = RosOut::new(&section, RosDistro::Ros2, &graph, 0);
    let cfg = MockRosbridgeConfig::default();
    let mock = MockRosbridge::start(cfg.clone()).unwrap();
    let mut c = RosbridgeConfig::new(mock.url(), cfg.pose_topic.clone(), cfg.pose_type);
    c.advertise = ros_out.advertisements();
    c.backoff_initial = Duration::from_millis(50);
    let client = RosbridgeClient::spawn(c).unwrap();
    wait_for(&client, |e| matches!(e, ClientEvent::Connected { .. }));
    let start = Instant::now();
    let mut rounds = 0;
    let mut dropped_once = false;
    while start.elapsed() < Duration::from_secs(3) {
        let now_ms = start.elapsed().as_millis() as u64;
        let stamp = RosTime { sec: 1, nanosec: 0 };
        let out = ros_out.poll(now_ms, stamp, Some((7, &blob)));
        rounds += usize::from(!out.is_empty());
        for p in out {
            client.publish(&p.topic, p.msg);
        }
        if !dropped_once && start.elapsed() > Duration::from_millis(1500) {
            dropped_once = true;
            mock.drop_connections();
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    wait_for(
        &client,
        |e| matches!(e, ClientEvent::Connected { attempt } if *attempt >= 2),
    );
    client.publish("/not/advertised", serde_json::json!({"data": "x"}));
    let (status, _) = wait_for(&client, |e| matches!(e, ClientEvent::Status { .. }));
    assert!(
        matches!(&status, ClientEvent::Status { level, msg, .. } if level == "error" && msg.contains("/not/advertised")),
        "{status:?}"
    );
    let stats = client.publish_stats();
    client.stop();

    let ads = mock.advertised();
    for (topic, ty) in [
        ("/swarmrank/ranking", "std_msgs/msg/String"),
        (
            "/swarmrank/estimates_markers",
            "visualization_msgs/msg/MarkerArray",
        ),
    ] {
        let times = ads.iter().filter(|a| a.0 == topic && a.1 == ty).count();
        assert!(
            times >= 2,
            "{topic} advertised {times} times (reconnect): {ads:?}"
        );
    }
    // Rounds the publisher made on the test's clock (3 s) are within the rate; what reached
    // the mock is at most that (a few are lost to the reconnect, counted as dropped). Arrival
    // times are not compared with the rate: socket jitter is not the publisher's doing.
    assert!(rounds as f64 <= 4.0 * 3.0 + 1.0, "{rounds} rounds");
    let strings = mock.published("/swarmrank/ranking");
    let arrays = mock.published("/swarmrank/estimates_markers");
    assert!(
        strings.len() >= 4 && arrays.len() >= 4,
        "{} {}",
        strings.len(),
        arrays.len()
    );
    assert!(strings.len() <= rounds && arrays.len() <= rounds);
    assert_eq!(
        stats.sent + stats.dropped,
        2 * rounds as u64 + 1,
        "{stats:?}"
    );
    let (want_ranking, want_unknown) = rank_order(&est);
    for s in &strings {
        let doc: serde_json::Value =
            serde_json::from_str(s.msg["data"].as_str().expect("a String's data")).unwrap();
        let ranking: Vec<usize> = serde_json::from_value(doc["ranking"].clone()).unwrap();
        let unknown: Vec<usize> = serde_json::from_value(doc["unknown"].clone()).unwrap();
        assert_eq!(
            (ranking, unknown),
            (want_ranking.clone(), want_unknown.clone())
        );
        assert_eq!(doc["step"], 7);
    }
    for a in &arrays {
        let markers = a.msg["markers"].as_array().unwrap();
        assert_eq!(markers.len(), 2 * n, "a sphere and a label per node");
        let spheres = markers.iter().filter(|m| m["type"] == SPHERE).count();
        assert_eq!(spheres, n);
    }
    mock.stop();
}
