//! The shipped Foxglove layout (`docs/foxglove/swarmrank-layout.json`) opens a recording of
//! a default run: every topic a panel shows is a topic of the recording, and every field a
//! plot reads is a field of that topic's schema.

mod foxglove_support;

use std::collections::BTreeSet;
use std::path::Path;

use foxglove_support::read_mcap;
use serde_json::Value;
use swarmrank_coordinator::commands::run::run_watched;
use swarmrank_coordinator::config::RunConfig;
use swarmrank_coordinator::observe::WatchOptions;
use swarmrank_sim_world::faults::parse_fault_flag;

fn layout() -> Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/foxglove/swarmrank-layout.json");
    let text = std::fs::read(&path).expect("the layout");
    serde_json::from_slice(&text).expect("the layout is JSON")
}

/// Every panel id the layout tree places.
fn placed(node: &Value, into: &mut BTreeSet<String>) {
    match node {
        Value::String(id) => {
            into.insert(id.clone());
        }
        Value::Object(split) => {
            placed(&split["first"], into);
            placed(&split["second"], into);
        }
        other => panic!("not a layout node: {other}"),
    }
}

/// Whether a protobuf FileDescriptorSet names a field `name` (a FieldDescriptorProto's
/// `name`, field 1: tag 0x0a, then the length and the bytes).
fn names_field(descriptor: &[u8], name: &str) -> bool {
    let mut want = vec![0x0a, u8::try_from(name.len()).expect("a short name")];
    want.extend_from_slice(name.as_bytes());
    descriptor.windows(want.len()).any(|w| w == want.as_slice())
}

#[test]
fn the_shipped_layout_shows_topics_and_fields_a_recording_has() {
    let dir = tempfile::tempdir().expect("tmp");
    let mcap = dir.path().join("run.mcap");
    // The default swarm (the layout shows its 8 robots' poses), with a fault for `/log`.
    let mut config = RunConfig {
        steps: 120,
        ..RunConfig::default()
    };
    assert_eq!(config.agents, 8);
    config
        .faults
        .push(parse_fault_flag("kill:3@40").expect("fault flag"));
    let watch = WatchOptions {
        mcap: Some(mcap.clone()),
        ..WatchOptions::default()
    };
    run_watched(&config, &dir.path().join("run"), false, &watch).expect("run");
    let rec = read_mcap(&mcap);
    let layout = layout();
    let panels = layout["configById"].as_object().expect("configById");
    let mut ids = BTreeSet::new();
    placed(&layout["layout"], &mut ids);
    assert_eq!(ids, panels.keys().cloned().collect(), "placed panels");

    let mut shown = 0;
    for (id, panel) in panels {
        let kind = id.split('!').next().unwrap_or_default();
        let topics: Vec<String> = match kind {
            "3D" => {
                let t = panel["topics"].as_object().expect("3D topics");
                t.keys().cloned().collect()
            }
            "Plot" => panel["paths"]
                .as_array()
                .expect("plot paths")
                .iter()
                .map(|p| {
                    let path = p["value"].as_str().expect("a path");
                    let (topic, field) = path.split_once('.').expect("topic.field");
                    let schema = &rec.channels.get(topic).expect(topic).2;
                    assert!(names_field(schema, field), "{path}: no such field");
                    topic.to_string()
                })
                .collect(),
            "RawMessages" => vec![panel["topicPath"].as_str().expect("topic").to_string()],
            "RosOut" => vec![panel["topicToRender"].as_str().expect("topic").to_string()],
            other => panic!("{id}: a panel kind this test does not know: {other}"),
        };
        for t in topics {
            assert!(rec.channels.contains_key(&t), "{id}: {t} is not recorded");
            shown += 1;
        }
    }
    assert!(shown >= 10, "{shown} topics shown");
}
