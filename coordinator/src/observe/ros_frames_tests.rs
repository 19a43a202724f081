use super::*;
use swarmrank_record::{EstimatorFrame, NodeValues, RobotPose, SceneNode, ValueUnit};

fn scene() -> Scene {
    Scene {
        format: 1,
        map: "t".into(),
        seed: 1,
        robots: 2,
        steps: 10,
        step_period_ns: 1,
        time_base: swarmrank_record::TimeBase::FIXED,
        unit: ValueUnit::Severity,
        estimators: vec!["simple".into(), "weighted".into(), "gbp".into()],
        nodes: (0..3)
            .map(|id| SceneNode {
                id,
                x: f64::from(id),
                y: 0.0,
                truth: 0.0,
            })
            .collect(),
        edges: vec![[0, 1], [1, 2]],
        image: None,
    }
}

fn frame(step: u64, xs: [f64; 2], alive: [bool; 2]) -> StepFrame {
    StepFrame {
        step,
        robots: (0..2)
            .map(|k| RobotPose {
                robot: k as u32,
                x: xs[k],
                y: 1.0,
                target: 0,
                alive: alive[k],
            })
            .collect(),
        visits: vec![],
        estimates: vec![EstimatorFrame {
            estimator: "gbp".into(),
            collective: NodeValues {
                mean: vec![Some(0.5), None, Some(2.0)],
                var: vec![Some(0.1), None, Some(0.2)],
            },
            ranking: vec![2, 0],
            unknown: vec![1],
            robots: vec![],
        }],
        metrics: vec![],
        events: vec![],
        readings: vec![],
    }
}

const T: RosTime = RosTime { sec: 7, nanosec: 9 };

/// A round holds every topic once, in the advertised topics' order, with the collective
/// ranking (no robot), a TF only for live robots, a heading along the last move and paths
/// that grow only when a robot moves.
#[test]
fn a_round_publishes_every_topic_from_the_frame() {
    let mut f = RosFrames::new(&scene(), RosDistro::Ros2, 2.0);
    let topics: Vec<String> = f.topics().into_iter().map(|t| t.0).collect();
    assert_eq!(
        topics,
        [
            "/swarmrank/ranking",
            "/swarmrank/estimates_markers",
            "/swarmrank/robots",
            "/tf",
            "/swarmrank/robot_0/path",
            "/swarmrank/robot_1/path"
        ]
    );
    assert_eq!(f.topics()[1].1, "visualization_msgs/msg/MarkerArray");
    let first = f.step(&frame(1, [0.0, 5.0], [true, true]), 0, T);
    assert_eq!(first.len(), topics.len());
    // Within the period: positions join the paths, nothing is published.
    assert!(
        f.step(&frame(2, [1.0, 5.0], [true, false]), 100, T)
            .is_empty()
    );
    let last = f.last(&frame(2, [1.0, 5.0], [true, false]), 200, T);
    let got: Vec<&str> = last.iter().map(|p| p.topic.as_str()).collect();
    assert_eq!(got, topics);
    let doc: Value = serde_json::from_str(last[0].msg["data"].as_str().unwrap()).unwrap();
    assert!(doc.get("robot").is_none(), "{doc}");
    assert_eq!(doc["ranking"], serde_json::json!([2, 0]));
    assert_eq!(doc["step"], 2);
    assert_eq!(last[1].msg["markers"].as_array().unwrap().len(), 6);
    assert_eq!(last[1].msg["markers"][0]["texture_resource"], "");
    let poses = &last[2].msg["poses"];
    assert_eq!(poses.as_array().unwrap().len(), 2);
    // Robot 0 moved along +x: yaw 0 (w = 1); robot 1 never moved.
    assert_eq!(poses[0]["orientation"]["w"], 1.0);
    let tf = last[3].msg["transforms"].as_array().unwrap();
    assert_eq!(tf.len(), 1);
    assert_eq!(tf[0]["child_frame_id"], "robot_0");
    assert_eq!(
        tf[0]["header"]["stamp"],
        serde_json::json!({"sec": 7, "nanosec": 9})
    );
    assert_eq!(last[4].msg["poses"].as_array().unwrap().len(), 2);
    assert_eq!(last[5].msg["poses"].as_array().unwrap().len(), 1);
    // The last step already went out: nothing more.
    assert!(
        f.last(&frame(2, [1.0, 5.0], [true, false]), 300, T)
            .is_empty()
    );
}

#[test]
fn ros1_names_and_stamps_and_a_capped_path() {
    let mut f = RosFrames::new(&scene(), RosDistro::Ros1, 10.0);
    assert_eq!(f.topics()[3].1, "tf2_msgs/TFMessage");
    let n = PATH_POSES as u64 + 20;
    let mut last = Vec::new();
    for s in 0..n {
        last = f.step(&frame(s, [s as f64, 0.0], [true, true]), s * 1000, T);
    }
    assert_eq!(last[4].msg["poses"].as_array().unwrap().len(), PATH_POSES);
    assert_eq!(
        last[4].msg["poses"][0]["pose"]["position"]["x"],
        (n - PATH_POSES as u64) as f64
    );
    assert_eq!(last[2].msg["header"]["stamp"]["secs"], 7);
    assert!(last[1].msg["markers"][0].get("texture_resource").is_none());
}
