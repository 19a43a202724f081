//! The ROS messages the bridge publishes for people to look at, as serde types: a
//! `std_msgs/String` (the swarm's ranking as a JSON document) and a
//! `visualization_msgs/MarkerArray` (one sphere per patrol node coloured by its estimate,
//! plus a text label with its rank) for RViz. Pure: building and colouring, no I/O.
//!
//! A ROS 2 Marker carries every field of its definition (ROS 2's `texture_resource`,
//! `texture`, `uv_coordinates` and `mesh_file`, empty), so a client that checks messages
//! against the definition (or a relay that does not fill defaults) gets a whole message; a
//! ROS 1 Marker has none of them (Noetic's definition, which rosbridge would refuse them
//! against).

use serde::{Deserialize, Serialize};

use super::msg::{RosDistro, RosTime};

/// `visualization_msgs/Marker.type` SPHERE.
pub const SPHERE: i32 = 2;
/// `visualization_msgs/Marker.type` TEXT_VIEW_FACING.
pub const TEXT_VIEW_FACING: i32 = 9;
/// `visualization_msgs/Marker.action` ADD (also modifies a marker of the same ns and id).
pub const ADD: i32 = 0;

/// The `std_msgs/String` type name in `distro`'s style.
pub fn string_type(distro: RosDistro) -> String {
    styled("std_msgs", "String", distro)
}

/// The `visualization_msgs/MarkerArray` type name in `distro`'s style.
pub fn marker_array_type(distro: RosDistro) -> String {
    styled("visualization_msgs", "MarkerArray", distro)
}

/// `package/name` (ROS 1) or `package/msg/name` (ROS 2).
pub fn styled(package: &str, name: &str, distro: RosDistro) -> String {
    match distro {
        RosDistro::Ros1 => format!("{package}/{name}"),
        RosDistro::Ros2 => format!("{package}/msg/{name}"),
    }
}

/// `std_msgs/String`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StringMsg {
    pub data: String,
}

/// A time or duration in the field names of a distro (`sec`/`nanosec` or `secs`/`nsecs`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Stamp {
    Ros2 { sec: i64, nanosec: u32 },
    Ros1 { secs: i64, nsecs: u32 },
}

impl Stamp {
    pub fn new(t: RosTime, distro: RosDistro) -> Stamp {
        match distro {
            RosDistro::Ros1 => Stamp::Ros1 {
                secs: t.sec,
                nsecs: t.nanosec,
            },
            RosDistro::Ros2 => Stamp::Ros2 {
                sec: t.sec,
                nanosec: t.nanosec,
            },
        }
    }
}

/// `std_msgs/Header` (ROS 1's `seq` is written as 0; ROS 2 has none).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Header {
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub seq: Option<u32>,
    pub stamp: Stamp,
    pub frame_id: String,
}

impl Header {
    pub fn new(frame_id: &str, stamp: RosTime, distro: RosDistro) -> Header {
        Header {
            seq: (distro == RosDistro::Ros1).then_some(0),
            stamp: Stamp::new(stamp, distro),
            frame_id: frame_id.to_owned(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

/// `std_msgs/ColorRGBA`, each channel 0–1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Color {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

/// What an Unknown node is drawn in: no estimate, so no place on the ramp.
pub const UNKNOWN_GREY: Color = Color {
    r: 0.5,
    g: 0.5,
    b: 0.5,
    a: 0.6,
};

/// The ramp's stops, low → high estimate: blue, yellow, red. Red never falls and blue never
/// rises along it, so "redder" always reads "higher" (colour-blind viewers still get the
/// blue–yellow axis).
const RAMP: [(f32, f32, f32); 3] = [(0.1, 0.3, 1.0), (1.0, 0.85, 0.1), (1.0, 0.1, 0.1)];

/// The colour of a position `t` in [0, 1] on the ramp (clamped; NaN reads as the middle).
pub fn ramp(t: f64) -> Color {
    let t = if t.is_nan() { 0.5 } else { t.clamp(0.0, 1.0) } as f32;
    let (lo, hi, f) = if t <= 0.5 {
        (RAMP[0], RAMP[1], t * 2.0)
    } else {
        (RAMP[1], RAMP[2], (t - 0.5) * 2.0)
    };
    let mix = |a: f32, b: f32| a + (b - a) * f;
    Color {
        r: mix(lo.0, hi.0),
        g: mix(lo.1, hi.1),
        b: mix(lo.2, hi.2),
        a: 1.0,
    }
}

/// `visualization_msgs/Marker` (the fields ROS 1 and ROS 2 share).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    #[serde(rename = "type")]
    pub kind: i32,
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: Color,
    /// How long RViz keeps the marker without a refresh (0: forever).
    pub lifetime: Stamp,
    pub frame_locked: bool,
    pub points: Vec<Vector3>,
    pub colors: Vec<Color>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_use_embedded_materials: bool,
    /// ROS 2 only (`None` in ROS 1).
    #[serde(flatten, skip_serializing_if = "Option::is_none", default)]
    pub ros2: Option<MarkerRos2Fields>,
}

/// The Marker fields ROS 2 has and ROS 1 does not, all empty here (no textures, no meshes).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MarkerRos2Fields {
    pub texture_resource: String,
    /// `sensor_msgs/CompressedImage`.
    pub texture: CompressedImage,
    /// `visualization_msgs/UVCoordinate[]` (none: no texture).
    pub uv_coordinates: Vec<UvCoordinate>,
    /// `visualization_msgs/MeshFile`.
    pub mesh_file: MeshFile,
}

/// `sensor_msgs/CompressedImage` (only ever empty here).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

impl Default for CompressedImage {
    fn default() -> Self {
        CompressedImage {
            header: Header::new("", RosTime { sec: 0, nanosec: 0 }, RosDistro::Ros2),
            format: String::new(),
            data: Vec::new(),
        }
    }
}

/// `visualization_msgs/UVCoordinate`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UvCoordinate {
    pub u: f32,
    pub v: f32,
}

/// `visualization_msgs/MeshFile`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MeshFile {
    pub filename: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/MarkerArray`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

impl Stamp {
    /// Zero in the same field names as `self` (a Marker lifetime of 0 means forever).
    pub fn zero_like(self) -> Stamp {
        match self {
            Stamp::Ros2 { .. } => Stamp::Ros2 { sec: 0, nanosec: 0 },
            Stamp::Ros1 { .. } => Stamp::Ros1 { secs: 0, nsecs: 0 },
        }
    }
}

/// An ADD marker of `kind` at `at`, upright, unit scale, white, kept forever; callers set
/// `scale`, `color`, `lifetime` and `text` as they need.
pub fn marker(header: &Header, ns: &str, id: i32, kind: i32, at: Vector3) -> Marker {
    Marker {
        header: header.clone(),
        ns: ns.to_owned(),
        id,
        kind,
        action: ADD,
        pose: Pose {
            position: at,
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        },
        scale: Vector3 {
            x: 1.0,
            y: 1.0,
            z: 1.0,
        },
        color: Color {
            r: 1.0,
            g: 1.0,
            b: 1.0,
            a: 1.0,
        },
        lifetime: header.stamp.zero_like(),
        frame_locked: false,
        points: Vec::new(),
        colors: Vec::new(),
        text: String::new(),
        mesh_resource: String::new(),
        mesh_use_embedded_materials: false,
        ros2: matches!(header.stamp, Stamp::Ros2 { .. }).then(MarkerRos2Fields::default),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramp_runs_blue_to_red_and_is_monotone_in_red_and_blue() {
        let lo = ramp(0.0);
        let hi = ramp(1.0);
        assert!(lo.b > lo.r && hi.r > hi.b, "{lo:?} {hi:?}");
        let mut prev = ramp(0.0);
        for i in 1..=100 {
            let c = ramp(f64::from(i) / 100.0);
            assert!(c.r >= prev.r && c.b <= prev.b, "{i}: {prev:?} -> {c:?}");
            prev = c;
        }
        assert_eq!(ramp(-1.0), lo);
        assert_eq!(ramp(2.0), hi);
        assert_eq!(ramp(f64::NAN), ramp(0.5));
    }

    #[test]
    fn headers_and_durations_follow_the_distro() {
        let t = RosTime { sec: 5, nanosec: 7 };
        let h2 = serde_json::to_value(Header::new("map", t, RosDistro::Ros2)).unwrap();
        assert_eq!(
            h2,
            serde_json::json!({"stamp": {"sec": 5, "nanosec": 7}, "frame_id": "map"})
        );
        let h1 = serde_json::to_value(Header::new("map", t, RosDistro::Ros1)).unwrap();
        assert_eq!(h1["stamp"]["secs"], 5);
        assert_eq!(h1["seq"], 0);
        assert_eq!(
            marker_array_type(RosDistro::Ros2),
            "visualization_msgs/msg/MarkerArray"
        );
        assert_eq!(string_type(RosDistro::Ros1), "std_msgs/String");
        let m = marker(
            &Header::new("map", t, RosDistro::Ros2),
            "ns",
            3,
            SPHERE,
            Vector3 {
                x: 1.0,
                y: 2.0,
                z: 0.0,
            },
        );
        let v = serde_json::to_value(&m).unwrap();
        assert_eq!(v["type"], SPHERE);
        assert_eq!(v["action"], ADD);
        assert_eq!(v["pose"]["orientation"]["w"], 1.0);
        assert_eq!(v["lifetime"], serde_json::json!({"sec": 0, "nanosec": 0}));
        let back: Marker = serde_json::from_value(v).unwrap();
        assert_eq!(back, m);
    }
}
