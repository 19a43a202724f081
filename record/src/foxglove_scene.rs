//! The scene and the robots as Foxglove's well-known messages (`foxglove.Grid`,
//! `foxglove.SceneUpdate`, `foxglove.PoseInFrame`, `foxglove.Log`), so the 3D panel shows the
//! map, the patrol graph, the robots and the nodes coloured by estimate with no setup.

use foxglove::bytes::Bytes;
use foxglove::messages::{
    Color, Grid, LinePrimitive, Log, PackedElementField, Pose, PoseInFrame, Quaternion,
    SceneEntity, SceneUpdate, SpherePrimitive, TextPrimitive, Timestamp, Vector2, Vector3,
    line_primitive, log, packed_element_field,
};
use foxglove::messages::{CubePrimitive, Point3};

use crate::frame::{EstimatorFrame, EventFrame, EventLevel, MapImage, RobotPose, Scene};

/// Every message is in this frame: the map's metres.
pub const FRAME_ID: &str = "map";

/// Node spheres and robot cubes, in metres.
const NODE_SIZE_M: f64 = 0.6;
const ROBOT_SIZE_M: f64 = 0.5;

pub fn timestamp(log_time_ns: u64) -> Timestamp {
    let sec = u32::try_from(log_time_ns / 1_000_000_000).unwrap_or(u32::MAX);
    Timestamp::new(sec, (log_time_ns % 1_000_000_000) as u32)
}

fn pose(x: f64, y: f64, z: f64) -> Pose {
    Pose {
        position: Some(Vector3 { x, y, z }),
        orientation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    }
}

fn cube(size: f64) -> Option<Vector3> {
    Some(Vector3 {
        x: size,
        y: size,
        z: size,
    })
}

fn rgba(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

/// A severity in [0, 1] (clamped) on a blue → yellow → red ramp; grey when unknown.
pub fn severity_colour(v: Option<f64>, lo: f64, hi: f64) -> Option<Color> {
    let Some(v) = v.filter(|v| v.is_finite()) else {
        return rgba(0.6, 0.6, 0.6, 0.8);
    };
    let t = if hi > lo {
        ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
    } else {
        0.5
    };
    let (r, g, b) = if t < 0.5 {
        let u = t * 2.0;
        (u, u, 1.0 - u)
    } else {
        let u = (t - 0.5) * 2.0;
        (1.0, 1.0 - u, 0.0)
    };
    rgba(r, g, b, 1.0)
}

/// The occupancy image as a one-field `uint8` grid (255 = free), bottom row first as
/// Foxglove's grid expects (its origin is the lower-left cell).
pub fn map_grid(image: &MapImage, log_time_ns: u64) -> Grid {
    let (w, h) = (image.width as usize, image.height as usize);
    let mut data = Vec::with_capacity(w * h);
    for row in (0..h).rev() {
        data.extend_from_slice(&image.pixels[row * w..(row + 1) * w]);
    }
    Grid {
        timestamp: Some(timestamp(log_time_ns)),
        frame_id: FRAME_ID.into(),
        pose: Some(pose(image.origin_x, image.origin_y, -0.01)),
        column_count: image.width,
        cell_size: Some(Vector2 {
            x: image.resolution_m,
            y: image.resolution_m,
        }),
        row_stride: image.width,
        cell_stride: 1,
        fields: vec![PackedElementField {
            name: "free".into(),
            offset: 0,
            r#type: packed_element_field::NumericType::Uint8 as i32,
        }],
        data: Bytes::from(data),
    }
}

/// The patrol graph: edges as a line list, nodes as spheres coloured by the true severity,
/// each labelled with its id.
pub fn graph_scene(scene: &Scene, log_time_ns: u64) -> SceneUpdate {
    let (lo, hi) = truth_range(scene);
    let point = |id: u32| {
        let n = &scene.nodes[id as usize];
        Point3 {
            x: n.x,
            y: n.y,
            z: 0.0,
        }
    };
    let edges = LinePrimitive {
        r#type: line_primitive::Type::LineList as i32,
        pose: Some(pose(0.0, 0.0, 0.0)),
        thickness: 0.08,
        points: scene
            .edges
            .iter()
            .flat_map(|e| [point(e[0]), point(e[1])])
            .collect(),
        color: rgba(0.3, 0.3, 0.3, 1.0),
        ..Default::default()
    };
    let spheres = scene
        .nodes
        .iter()
        .map(|n| SpherePrimitive {
            pose: Some(pose(n.x, n.y, 0.0)),
            size: cube(NODE_SIZE_M),
            color: severity_colour(Some(n.truth), lo, hi),
        })
        .collect();
    let texts = scene
        .nodes
        .iter()
        .map(|n| label(n.x, n.y, n.id.to_string()))
        .collect();
    SceneUpdate {
        entities: vec![SceneEntity {
            timestamp: Some(timestamp(log_time_ns)),
            frame_id: FRAME_ID.into(),
            id: "graph".into(),
            lines: vec![edges],
            spheres,
            texts,
            ..Default::default()
        }],
        ..Default::default()
    }
}

fn label(x: f64, y: f64, text: String) -> TextPrimitive {
    TextPrimitive {
        pose: Some(pose(x, y, 0.6)),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color: rgba(0.1, 0.1, 0.1, 1.0),
        text,
    }
}

/// The lowest and highest true severity (the colour ramp's ends).
pub fn truth_range(scene: &Scene) -> (f64, f64) {
    scene
        .nodes
        .iter()
        .map(|n| n.truth)
        .filter(|t| t.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
            (lo.min(t), hi.max(t))
        })
}

/// The robots as cubes (dead ones grey), labelled with their id and target.
pub fn robots_scene(robots: &[RobotPose], log_time_ns: u64) -> SceneUpdate {
    let cubes = robots
        .iter()
        .map(|r| CubePrimitive {
            pose: Some(pose(r.x, r.y, ROBOT_SIZE_M / 2.0)),
            size: cube(ROBOT_SIZE_M),
            color: if r.alive {
                rgba(0.0, 0.45, 0.7, 1.0)
            } else {
                rgba(0.5, 0.5, 0.5, 0.6)
            },
        })
        .collect();
    let texts = robots
        .iter()
        .map(|r| label(r.x, r.y, format!("R{} → {}", r.robot, r.target)))
        .collect();
    SceneUpdate {
        entities: vec![SceneEntity {
            timestamp: Some(timestamp(log_time_ns)),
            frame_id: FRAME_ID.into(),
            id: "robots".into(),
            cubes,
            texts,
            ..Default::default()
        }],
        ..Default::default()
    }
}

pub fn robot_pose(r: &RobotPose, log_time_ns: u64) -> PoseInFrame {
    PoseInFrame {
        timestamp: Some(timestamp(log_time_ns)),
        frame_id: FRAME_ID.into(),
        pose: Some(pose(r.x, r.y, 0.0)),
    }
}

/// The nodes coloured by one estimator's collective estimate, on the truth's colour range
/// `truth`; without a truth (a rover's recording, in dBm) on the estimate's own range, so
/// RSSI values are not all clamped to one end of a [0, 1] ramp.
pub fn estimate_scene(
    scene: &Scene,
    est: &EstimatorFrame,
    truth: (f64, f64),
    log_time_ns: u64,
) -> SceneUpdate {
    let (lo, hi) = if truth.0 <= truth.1 {
        truth
    } else {
        est.collective
            .mean
            .iter()
            .flatten()
            .filter(|m| m.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &m| {
                (lo.min(m), hi.max(m))
            })
    };
    let spheres = scene
        .nodes
        .iter()
        .zip(&est.collective.mean)
        .map(|(n, m)| SpherePrimitive {
            pose: Some(pose(n.x, n.y, 0.0)),
            size: cube(NODE_SIZE_M),
            color: severity_colour(*m, lo, hi),
        })
        .collect();
    SceneUpdate {
        entities: vec![SceneEntity {
            timestamp: Some(timestamp(log_time_ns)),
            frame_id: FRAME_ID.into(),
            id: format!("nodes-{}", est.estimator),
            spheres,
            ..Default::default()
        }],
        ..Default::default()
    }
}

pub fn log_message(e: &EventFrame, log_time_ns: u64) -> Log {
    let level = match e.level {
        EventLevel::Info => log::Level::Info,
        EventLevel::Warning => log::Level::Warning,
        EventLevel::Error => log::Level::Error,
    };
    Log {
        timestamp: Some(timestamp(log_time_ns)),
        level: level as i32,
        message: e.text.clone(),
        name: e.source.clone(),
        ..Default::default()
    }
}

/// A `foxglove.Log` back as an event.
pub fn event_of_log(l: &Log) -> EventFrame {
    let level = match log::Level::try_from(l.level) {
        Ok(log::Level::Warning) => EventLevel::Warning,
        Ok(log::Level::Error | log::Level::Fatal) => EventLevel::Error,
        _ => EventLevel::Info,
    };
    EventFrame {
        level,
        source: l.name.clone(),
        text: l.message.clone(),
    }
}
