//! Tests of [`super`]: the config section, the rate bound on a fake clock, the ranking
//! document against the agent's own ranks, and the markers.

use super::*;
use crate::bridge::BridgeConfig;
use swarmrank_agent::machine::AgentCounters;
use swarmrank_agent::map::embedded;
use swarmrank_agent::metrics::ranking::average_ranks;
use swarmrank_protocol::frames::TelemetryRef;

const STAMP: RosTime = RosTime {
    sec: 1_700_000_000,
    nanosec: 0,
};

fn lobby() -> PatrolGraph {
    embedded::load("lobby").unwrap().graph
}

/// A telemetry blob carrying `gbp` (and Unknown for the other estimators).
fn blob(gbp: &[Estimate]) -> Vec<u8> {
    let other = vec![Estimate::Unknown; gbp.len()];
    TelemetryRef {
        simple: &other,
        weighted: &other,
        gbp,
        unaries: &vec![(0.0, 0.0); gbp.len()],
        kappa: 1.0,
        sigma: 2.0,
        reliability: &[],
        counters: AgentCounters::default(),
    }
    .encode_into(Vec::new())
}

/// Distinct means for a few nodes, Unknown for the rest (every third node).
fn estimates(n: usize) -> Vec<Estimate> {
    (0..n)
        .map(|i| {
            if i % 3 == 2 {
                Estimate::Unknown
            } else {
                Estimate::Known {
                    mean: -40.0 - ((i * 7) % 11) as f64 - i as f64 * 0.01,
                    var: 0.5 + i as f64,
                }
            }
        })
        .collect()
}

fn section(rate_hz: f64) -> RosOutSection {
    RosOutSection {
        rate_hz,
        ..RosOutSection::default()
    }
}

fn field_of(text: &str) -> String {
    match BridgeConfig::from_toml_str(text).unwrap_err() {
        ConfigError::Invalid { field, .. } => field.to_owned(),
        other => panic!("not a field error: {other}"),
    }
}

#[test]
fn the_section_has_defaults_and_each_bad_value_names_its_field() {
    let c = BridgeConfig::from_toml_str("[serial]\nport = \"/dev/ttyUSB0\"\n").unwrap();
    assert_eq!(c.ros_out, RosOutSection::default());
    assert!(c.ros_out.enabled);
    let back = BridgeConfig::from_toml_str(&BridgeConfig::example_toml()).unwrap();
    assert_eq!(back.ros_out, RosOutSection::default());
    let base = "[serial]\nport = \"/dev/ttyUSB0\"\n[ros_out]\n";
    let ok = format!("{base}rate_hz = 2.0\nestimator = \"weighted\"\nenabled = false\n");
    let c = BridgeConfig::from_toml_str(&ok).unwrap();
    assert_eq!(c.ros_out.estimator.kind(), EstimatorKind::Weighted);
    assert!(!c.ros_out.enabled);
    for (line, field) in [
        ("rate_hz = 0.0", "ros_out.rate_hz"),
        ("rate_hz = -1.0", "ros_out.rate_hz"),
        ("rate_hz = nan", "ros_out.rate_hz"),
        ("rate_hz = inf", "ros_out.rate_hz"),
        ("rate_hz = 10.5", "ros_out.rate_hz"),
        ("ranking_topic = \"\"", "ros_out.ranking_topic"),
        ("markers_topic = \"a b\"", "ros_out.markers_topic"),
        (
            "markers_topic = \"/swarmrank/ranking\"",
            "ros_out.markers_topic",
        ),
        ("ranking_topic = \"/goal_pose\"", "ros_out.ranking_topic"),
        ("frame_id = \" \"", "ros_out.frame_id"),
    ] {
        let text = format!("{base}{line}\n");
        let field_said = field_of(&text);
        assert_eq!(field_said, field, "{line}");
        let msg = BridgeConfig::from_toml_str(&text).unwrap_err().to_string();
        assert!(msg.contains(field), "{msg}");
    }
    for line in ["estimator = \"exact\"", "rate = 1.0"] {
        let e = BridgeConfig::from_toml_str(&format!("{base}{line}\n")).unwrap_err();
        assert!(
            matches!(&e, ConfigError::Toml(m) if m.contains(line.split(' ').next().unwrap())),
            "{line}: {e}"
        );
    }
}

#[test]
fn the_gate_never_exceeds_the_rate_on_a_fake_clock() {
    for rate in [0.3, 1.0, 2.0, 3.0, 7.0, MAX_RATE_HZ] {
        for poll_ms in [1u64, 7, 50, 333] {
            let mut gate = RateGate::new(rate);
            let horizon_ms = 20_000u64;
            let mut fired = Vec::new();
            let mut now = 0;
            while now <= horizon_ms {
                if gate.ready(now) {
                    gate.fire(now);
                    fired.push(now);
                }
                now += poll_ms;
            }
            // Every window of T seconds holds at most rate·T + 1 events.
            for (i, &a) in fired.iter().enumerate() {
                for (j, &b) in fired.iter().enumerate().skip(i) {
                    let t = (b - a) as f64 / 1000.0;
                    assert!(
                        (j - i + 1) as f64 <= rate * t + 1.0,
                        "rate {rate}, poll {poll_ms} ms: {} events in {t} s",
                        j - i + 1
                    );
                }
            }
            // And it keeps up: close to the rate when polled often enough.
            let expect = rate * horizon_ms as f64 / 1000.0;
            if poll_ms as f64 <= 1000.0 / rate / 10.0 {
                assert!(fired.len() as f64 >= expect * 0.85, "{rate} {poll_ms}");
            }
        }
    }
}

#[test]
fn the_publisher_is_bounded_and_waits_for_telemetry() {
    let g = lobby();
    let mut p = RosOut::new(&section(2.0), RosDistro::Ros2, &g, 1);
    let b = blob(&estimates(g.node_count()));
    assert!(
        p.poll(0, STAMP, None).is_empty(),
        "nothing before telemetry"
    );
    let mut rounds = 0;
    let mut topics = std::collections::BTreeMap::new();
    // 10 s polled every 10 ms (the bridge's loop is faster than the rate).
    for now in (10..=10_010).step_by(10) {
        let out = p.poll(now, STAMP, Some((now / 100, &b)));
        if !out.is_empty() {
            rounds += 1;
        }
        for pub_ in out {
            *topics.entry(pub_.topic).or_insert(0u32) += 1;
        }
    }
    assert!(rounds as f64 <= 2.0 * 10.0 + 1.0, "{rounds}");
    assert!(rounds >= 19, "{rounds}");
    assert_eq!(p.stats().rounds, rounds);
    assert_eq!(topics.len(), 2);
    assert!(topics.values().all(|&n| n == rounds as u32), "{topics:?}");
    let ads = p.advertisements();
    assert_eq!(
        ads,
        vec![
            (
                "/swarmrank/ranking".to_owned(),
                "std_msgs/msg/String".to_owned()
            ),
            (
                "/swarmrank/estimates_markers".to_owned(),
                "visualization_msgs/msg/MarkerArray".to_owned()
            ),
        ]
    );
    let mut off = RosOut::new(
        &RosOutSection {
            enabled: false,
            ..RosOutSection::default()
        },
        RosDistro::Ros2,
        &g,
        1,
    );
    assert!(off.advertisements().is_empty());
    assert!(off.poll(0, STAMP, Some((0, &b))).is_empty());
}

#[test]
fn malformed_telemetry_is_dropped_and_counted() {
    let g = lobby();
    let mut p = RosOut::new(&section(1.0), RosDistro::Ros2, &g, 0);
    assert!(p.poll(0, STAMP, Some((1, b"\xff\xff\xffjunk"))).is_empty());
    let short = blob(&estimates(3));
    assert!(p.poll(1000, STAMP, Some((2, &short))).is_empty());
    let mut nan = estimates(g.node_count());
    nan[0] = Estimate::Known {
        mean: f64::NAN,
        var: 1.0,
    };
    assert!(p.poll(2000, STAMP, Some((3, &blob(&nan)))).is_empty());
    assert_eq!(p.stats().telemetry_dropped, 3);
    assert_eq!(p.stats().rounds, 0);
    let good = blob(&estimates(g.node_count()));
    assert_eq!(p.poll(3000, STAMP, Some((4, &good))).len(), 2);
}

fn published(p: &mut RosOut, est: &[Estimate]) -> (Value, Value) {
    let out = p.poll(5_000, STAMP, Some((42, &blob(est))));
    assert_eq!(out.len(), 2);
    (out[0].msg.clone(), out[1].msg.clone())
}

#[test]
fn the_json_ranking_is_the_agents_rank_order() {
    let g = lobby();
    let est = estimates(g.node_count());
    let mut p = RosOut::new(&section(1.0), RosDistro::Ros2, &g, 3);
    let (string_msg, _) = published(&mut p, &est);
    let data = string_msg["data"].as_str().expect("std_msgs/String data");
    let doc: Value = serde_json::from_str(data).unwrap();
    assert_eq!(doc["robot"], 3);
    assert_eq!(doc["step"], 42);
    assert_eq!(doc["estimator"], "gbp");
    assert_eq!(doc["t_s"], 5.0);
    let ranking: Vec<usize> = serde_json::from_value(doc["ranking"].clone()).unwrap();
    let unknown: Vec<usize> = serde_json::from_value(doc["unknown"].clone()).unwrap();
    // The expected order from the agent's ranks (1 = lowest): the node of average rank
    // `known` comes first. The means are distinct, so every rank is whole.
    let known: Vec<usize> = (0..est.len()).filter(|&i| est[i].is_known()).collect();
    let means: Vec<f64> = known.iter().map(|&i| est[i].mean().unwrap()).collect();
    let ranks = average_ranks(&means);
    let mut expect = known.clone();
    expect.sort_by(|&a, &b| {
        let ra = ranks[known.iter().position(|&k| k == a).unwrap()];
        let rb = ranks[known.iter().position(|&k| k == b).unwrap()];
        rb.total_cmp(&ra)
    });
    assert_eq!(ranking, expect);
    let want_unknown: Vec<usize> = (0..est.len()).filter(|&i| !est[i].is_known()).collect();
    assert_eq!(unknown, want_unknown);
    let nodes = doc["nodes"].as_array().unwrap();
    assert_eq!(nodes.len(), g.node_count());
    for (i, n) in nodes.iter().enumerate() {
        assert_eq!(n["node"], i);
        assert_eq!(n["x"], g.node(i).x);
        assert_eq!(n["y"], g.node(i).y);
        match est[i] {
            Estimate::Known { mean, var } => {
                assert_eq!(n["mean"], mean);
                assert_eq!(n["var"], var);
            }
            Estimate::Unknown => {
                assert!(n["mean"].is_null() && n["var"].is_null(), "{n}");
            }
        }
    }
}

#[test]
fn ties_go_to_the_lower_id_and_all_unknown_ranks_nothing() {
    let k = |mean| Estimate::Known { mean, var: 1.0 };
    let (r, u) = rank_order(&[k(1.0), Estimate::Unknown, k(2.0), k(1.0)]);
    assert_eq!((r, u), (vec![2, 0, 3], vec![1]));
    let (r, u) = rank_order(&[Estimate::Unknown; 3]);
    assert!(r.is_empty());
    assert_eq!(u, vec![0, 1, 2]);
}

fn color_of(m: &Value) -> (f64, f64, f64, f64) {
    let c = &m["color"];
    let f = |k: &str| c[k].as_f64().unwrap();
    (f("r"), f("g"), f("b"), f("a"))
}

#[test]
fn markers_one_sphere_and_label_per_node_coloured_by_the_ramp() {
    let g = lobby();
    let est = estimates(g.node_count());
    let mut p = RosOut::new(&section(2.0), RosDistro::Ros2, &g, 0);
    let (_, array) = published(&mut p, &est);
    let markers = array["markers"].as_array().unwrap();
    let spheres: Vec<&Value> = markers.iter().filter(|m| m["ns"] == NS_NODES).collect();
    let labels: Vec<&Value> = markers.iter().filter(|m| m["ns"] == NS_LABELS).collect();
    assert_eq!(spheres.len(), g.node_count());
    assert_eq!(labels.len(), g.node_count());
    assert_eq!(markers.len(), 2 * g.node_count());
    let (ranking, _) = rank_order(&est);
    for (i, (s, l)) in spheres.iter().zip(&labels).enumerate() {
        assert_eq!(s["id"], i, "ids are node ids");
        assert_eq!(l["id"], i);
        assert_eq!(s["type"], SPHERE);
        assert_eq!(l["type"], TEXT_VIEW_FACING);
        assert_eq!(s["action"], viz::ADD);
        assert_eq!(s["header"]["frame_id"], "map");
        assert_eq!(s["header"]["stamp"]["sec"], STAMP.sec);
        assert_eq!(s["pose"]["position"]["x"], g.node(i).x);
        assert_eq!(s["pose"]["position"]["y"], g.node(i).y);
        assert_eq!(s["scale"]["x"], SPHERE_M);
        // 5 periods of 0.5 s.
        assert_eq!(
            s["lifetime"],
            serde_json::json!({"sec": 2, "nanosec": 500_000_000})
        );
        match ranking.iter().position(|&n| n == i) {
            Some(r) => assert_eq!(l["text"], format!("{i} #{}", r + 1)),
            None => {
                assert_eq!(l["text"], format!("{i} ?"));
                let grey = UNKNOWN_GREY;
                let c = color_of(s);
                assert_eq!(
                    c,
                    (
                        f64::from(grey.r),
                        f64::from(grey.g),
                        f64::from(grey.b),
                        f64::from(grey.a)
                    )
                );
            }
        }
    }
    // Down the ranking, red never rises and blue never falls; the top is the ramp's red
    // end and the bottom its blue end.
    let cols: Vec<_> = ranking.iter().map(|&n| color_of(spheres[n])).collect();
    for w in cols.windows(2) {
        assert!(w[0].0 >= w[1].0 && w[0].2 <= w[1].2, "{w:?}");
    }
    let (top, bottom) = (cols[0], cols[cols.len() - 1]);
    let (red, blue) = (viz::ramp(1.0), viz::ramp(0.0));
    assert!((top.0 - f64::from(red.r)).abs() < 1e-6 && (top.2 - f64::from(red.b)).abs() < 1e-6);
    assert!(
        (bottom.0 - f64::from(blue.r)).abs() < 1e-6 && (bottom.2 - f64::from(blue.b)).abs() < 1e-6
    );
}

#[test]
fn ros1_markers_use_ros1_stamps_and_type_names() {
    let g = lobby();
    let mut p = RosOut::new(&section(1.0), RosDistro::Ros1, &g, 0);
    assert_eq!(p.advertisements()[1].1, "visualization_msgs/MarkerArray");
    let (_, array) = published(&mut p, &estimates(g.node_count()));
    let m = &array["markers"][0];
    assert_eq!(m["header"]["stamp"]["secs"], STAMP.sec);
    assert_eq!(m["header"]["seq"], 0);
    assert_eq!(m["lifetime"], serde_json::json!({"secs": 5, "nsecs": 0}));
}
