//! A recording read back gives exactly the frames written, and the same frames give the same
//! bytes.

use std::io::Cursor;

use swarmrank_agent::estimate::Estimate;
use swarmrank_record::{
    ChunkCompression, EventFrame, EventLevel, FRAME_FORMAT, MapImage, McapRecorder, MetricsFrame,
    RobotPose, Scene, SceneNode, StepFrame, ValueUnit, VisitFrame, estimator_frame,
    parse_recording, topics,
};

fn scene() -> Scene {
    Scene {
        format: FRAME_FORMAT,
        map: "chain".into(),
        seed: 5,
        robots: 2,
        steps: 10,
        step_period_ns: 1_000_000_000,
        time_base: swarmrank_record::TimeBase::FIXED,
        unit: ValueUnit::Severity,
        estimators: vec!["simple".into(), "gbp".into()],
        nodes: (0..3)
            .map(|i| SceneNode {
                id: i,
                x: f64::from(i),
                y: 0.5,
                truth: f64::from(i) / 2.0,
            })
            .collect(),
        edges: vec![[0, 1], [1, 2]],
        image: Some(MapImage {
            width: 3,
            height: 2,
            resolution_m: 0.5,
            origin_x: -1.0,
            origin_y: -0.5,
            pixels: vec![255, 0, 255, 10, 20, 30],
        }),
    }
}

fn frames() -> Vec<StepFrame> {
    let a = [
        Estimate::Known {
            mean: 0.2,
            var: 0.1,
        },
        Estimate::Unknown,
        Estimate::Unknown,
    ];
    let b = [
        Estimate::Known {
            mean: 0.3,
            var: 0.2,
        },
        Estimate::Known {
            mean: 0.9,
            var: 0.3,
        },
        Estimate::Unknown,
    ];
    let robots: Vec<(u32, &[Estimate])> = vec![(0, &a), (1, &b)];
    let pose = |robot, x, alive| RobotPose {
        robot,
        x,
        y: 0.5,
        target: 1,
        alive,
    };
    vec![
        StepFrame {
            step: 0,
            robots: vec![pose(0, 0.0, true), pose(1, 2.0, true)],
            visits: vec![VisitFrame {
                robot: 0,
                node: 0,
                value: 0.1,
                truth: 0.0,
            }],
            estimates: vec![
                estimator_frame("simple", &a, Some(&robots)),
                estimator_frame("gbp", &b, Some(&robots)),
            ],
            ..StepFrame::default()
        },
        StepFrame {
            step: 3,
            robots: vec![pose(0, 0.5, true), pose(1, 1.5, false)],
            estimates: vec![estimator_frame("gbp", &b, None)],
            metrics: vec![MetricsFrame {
                estimator: "gbp".into(),
                max_std: None,
                unknown_entries: 2,
                mse_sum: 0.25,
                spearman: Some(1.0),
                kendall: None,
                topk_precision: Some(0.5),
            }],
            events: vec![EventFrame {
                level: EventLevel::Warning,
                source: "fault".into(),
                text: "kill agent 1".into(),
            }],
            ..StepFrame::default()
        },
    ]
}

fn write(scene: &Scene, frames: &[StepFrame]) -> Vec<u8> {
    write_with(scene, frames, ChunkCompression::default())
}

fn write_with(scene: &Scene, frames: &[StepFrame], c: ChunkCompression) -> Vec<u8> {
    let mut rec = McapRecorder::with_compression(Cursor::new(Vec::new()), c).expect("writer");
    rec.scene(scene).expect("scene");
    for f in frames {
        rec.step(f).expect("step");
    }
    let report = serde_json::json!({ "steps_run": 3 });
    let stats = rec.finish_into(Some(&report)).expect("finish");
    assert!(stats.0.messages > 0);
    stats.1.into_inner()
}

#[test]
fn frames_come_back_exactly() {
    let (s, f) = (scene(), frames());
    let bytes = write(&s, &f);
    let rec = parse_recording(&bytes).expect("reads");
    assert_eq!(rec.scene, s);
    assert_eq!(rec.frames, f);
    assert_eq!(rec.report, Some(serde_json::json!({ "steps_run": 3 })));
    assert_eq!(rec.counts[topics::MAP], 1);
    assert_eq!(rec.counts[topics::GRAPH], 1);
    assert_eq!(rec.counts[&topics::robot_pose(1)], 2);
    assert_eq!(rec.counts[&topics::robot_estimates(1, "gbp")], 1);
    assert_eq!(rec.counts[topics::LOG], 1);
}

#[test]
fn same_frames_same_bytes() {
    let (s, f) = (scene(), frames());
    assert_eq!(write(&s, &f), write(&s, &f));
}

#[test]
fn every_compression_reads_back_the_same_frames_and_bytes() {
    let (s, f) = (scene(), frames());
    let lz4 = parse_recording(&write(&s, &f)).expect("lz4 reads");
    for c in [ChunkCompression::Zstd, ChunkCompression::None] {
        let bytes = write_with(&s, &f, c);
        assert_eq!(bytes, write_with(&s, &f, c), "{c}: same frames, same bytes");
        let rec = parse_recording(&bytes).expect("reads");
        assert_eq!(rec.scene, s, "{c}");
        assert_eq!(rec.frames, f, "{c}");
        assert_eq!(rec.report, lz4.report, "{c}");
        assert_eq!(rec.counts, lz4.counts, "{c}");
        assert_eq!(rec.channels, lz4.channels, "{c}");
    }
}

#[test]
fn a_file_without_scene_is_refused() {
    let rec = McapRecorder::new(Cursor::new(Vec::new())).expect("writer");
    let (_, out) = rec.finish_into(None).expect("finish");
    let err = parse_recording(&out.into_inner()).expect_err("no scene");
    assert!(err.to_string().contains(topics::SCENE), "{err}");
}

/// A rover-style recording on the wall clock: every log time is the start plus the step's
/// time, raw readings are at their own times on `/rssi`, and everything reads back.
#[test]
fn a_wall_clock_recording_with_raw_readings_comes_back_exactly() {
    use swarmrank_record::{ReadingFrame, TimeBase, TimeOrigin};
    let start = std::time::UNIX_EPOCH + std::time::Duration::from_nanos(1_766_000_000_250_000_000);
    let mut s = scene();
    s.step_period_ns = 1_000_000;
    s.unit = ValueUnit::Dbm;
    s.time_base = TimeBase::at(TimeOrigin::WallClock, start);
    let mut f = frames();
    let reading = |at_step, node, packet| ReadingFrame {
        at_step,
        robot: 0,
        dbm: -61.0,
        node,
        x: Some(1.5),
        y: Some(0.5),
        packet,
    };
    f[1].readings = vec![reading(1, None, 7), reading(2, Some(2), 8)];
    let bytes = write(&s, &f);
    let rec = parse_recording(&bytes).expect("reads");
    assert_eq!(rec.scene, s);
    assert_eq!(rec.frames, f);
    assert_eq!(rec.counts[topics::READINGS], 2);
    assert_eq!(rec.channels[topics::READINGS].0, "rssireading.RssiReading");
    assert_eq!(
        rec.channels[&topics::collective("gbp")].0,
        "swarmestimates.SwarmEstimates"
    );
    let t0 = 1_766_000_000_250_000_000u64;
    let times: Vec<(String, u64)> = mcap::MessageStream::new(&bytes)
        .expect("mcap")
        .map(|m| m.expect("message"))
        .map(|m| (m.channel.topic.clone(), m.log_time))
        .collect();
    let at = |topic: &str| -> Vec<u64> {
        let t = times.iter().filter(|(x, _)| x == topic);
        t.map(|(_, l)| *l).collect()
    };
    assert_eq!(at(topics::SCENE), [t0]);
    assert_eq!(at(topics::READINGS), [t0 + 1_000_000, t0 + 2_000_000]);
    assert_eq!(at(topics::LOG), [t0 + 3_000_000]);
}

/// A recording made before the collective estimate had its own schema (a per-robot message
/// marked robot 4294967295 on `/estimates/E`) still reads back with it as the collective.
#[test]
fn an_older_recording_s_collective_estimate_reads_as_the_collective() {
    use foxglove::Encode;
    use swarmrank_record::messages::{LEGACY_COLLECTIVE, LEGACY_COLLECTIVE_SCHEMA, NodeEstimates};
    use swarmrank_record::{McapSink, MessageMeta, MessageSink};
    let mut sink = McapSink::new(Cursor::new(Vec::new()), ChunkCompression::None).expect("sink");
    let at = |channel, sequence| MessageMeta {
        channel,
        sequence,
        log_time: 2_000_000_000,
    };
    let scene_channel = sink.add_channel(0, topics::SCENE, "json").expect("channel");
    let scene_json = serde_json::to_vec(&scene()).expect("json");
    sink.message(&at(scene_channel, 0), &scene_json)
        .expect("scene");
    let schema = NodeEstimates::get_schema().expect("schema");
    assert_eq!(schema.name, LEGACY_COLLECTIVE_SCHEMA);
    let id = sink
        .add_schema(&schema.name, "protobuf", &schema.data)
        .expect("schema");
    let channel = sink
        .add_channel(id, &topics::collective("gbp"), "protobuf")
        .expect("channel");
    let old = NodeEstimates {
        step: 2,
        robot: LEGACY_COLLECTIVE,
        estimator: "gbp".into(),
        mean: vec![0.5, f64::NAN, 1.0],
        var: vec![0.25, f64::NAN, 0.5],
        // Older messages had no unit fields: proto3 leaves empty strings out.
        unit: String::new(),
        var_unit: String::new(),
    };
    let bytes = prost::Message::encode_to_vec(&old);
    sink.message(&at(channel, 1), &bytes).expect("message");
    let file = sink.finish().expect("finish").into_inner();
    let rec = parse_recording(&file).expect("reads");
    let e = &rec.frames[0].estimates[0];
    assert_eq!(e.collective.mean, [Some(0.5), None, Some(1.0)]);
    assert_eq!(e.collective.var, [Some(0.25), None, Some(0.5)]);
    assert!(e.robots.is_empty());
}
