//! rosbridge v2 messages, pure: building the client's operations (subscribe, unsubscribe,
//! advertise, publish) and parsing the server's (publish, status), plus the ROS message shapes
//! swarmrank needs (nav_msgs/Odometry, geometry_msgs/PoseWithCovarianceStamped in,
//! geometry_msgs/PoseStamped out) with both ROS 1 (`secs`/`nsecs`) and ROS 2 (`sec`/`nanosec`)
//! time stamps (docs/hardware.md, Leo rovers).
//!
//! Some rosbridge servers encode a NaN covariance as a bare `NaN` token, which strict JSON
//! parsers reject; [`sanitize_non_finite`] turns bare `NaN`, `Infinity` and `-Infinity` tokens
//! (outside strings) into `null` before parsing, and covariance entries that are `null` read
//! as NaN.

use std::borrow::Cow;

use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use thiserror::Error;

/// Which ROS the rover runs: decides type-name style and time-stamp field names on output.
/// Input accepts both styles whatever this says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RosDistro {
    /// ROS 1 (Noetic, LeoOS 1.x): `nav_msgs/Odometry`, `secs`/`nsecs`.
    Ros1,
    /// ROS 2 (Jazzy, LeoOS 2.x): `nav_msgs/msg/Odometry`, `sec`/`nanosec`.
    #[default]
    Ros2,
}

/// The pose topic's message type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseMsgType {
    /// nav_msgs/Odometry (`merged_odom`, `odom` frame).
    Odometry,
    /// geometry_msgs/PoseWithCovarianceStamped (`amcl_pose`, `map` frame).
    PoseWithCovarianceStamped,
}

fn type_name(package: &str, name: &str, distro: RosDistro) -> String {
    match distro {
        RosDistro::Ros1 => format!("{package}/{name}"),
        RosDistro::Ros2 => format!("{package}/msg/{name}"),
    }
}

impl PoseMsgType {
    pub fn type_name(self, distro: RosDistro) -> String {
        match self {
            PoseMsgType::Odometry => type_name("nav_msgs", "Odometry", distro),
            PoseMsgType::PoseWithCovarianceStamped => {
                type_name("geometry_msgs", "PoseWithCovarianceStamped", distro)
            }
        }
    }
}

/// The goal message type name (geometry_msgs/PoseStamped) in `distro`'s style.
pub fn pose_stamped_type(distro: RosDistro) -> String {
    type_name("geometry_msgs", "PoseStamped", distro)
}

/// Whether `given` names `package/name` in either style.
pub fn type_matches(given: &str, package: &str, name: &str) -> bool {
    given == format!("{package}/{name}") || given == format!("{package}/msg/{name}")
}

/// A ROS time stamp, whichever distro produced it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct RosTime {
    pub sec: i64,
    pub nanosec: u32,
}

impl RosTime {
    /// The wall clock now (a rover's ROS clock is its system clock), for the edges that stamp
    /// what they send; the builders take their stamp as an input.
    pub fn wall_now() -> RosTime {
        let d = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        RosTime {
            sec: d.as_secs() as i64,
            nanosec: d.subsec_nanos(),
        }
    }
    pub fn as_secs_f64(&self) -> f64 {
        self.sec as f64 + f64::from(self.nanosec) * 1e-9
    }
    /// The stamp in `distro`'s field names.
    pub fn to_json(&self, distro: RosDistro) -> Value {
        match distro {
            RosDistro::Ros1 => json!({"secs": self.sec, "nsecs": self.nanosec}),
            RosDistro::Ros2 => json!({"sec": self.sec, "nanosec": self.nanosec}),
        }
    }
}

/// Parses a stamp in either style (`sec`/`nanosec` or `secs`/`nsecs`).
pub fn parse_stamp(v: &Value) -> Option<RosTime> {
    let sec = v.get("sec").or_else(|| v.get("secs"))?.as_i64()?;
    let ns = v.get("nanosec").or_else(|| v.get("nsecs"))?.as_u64()?;
    Some(RosTime {
        sec,
        nanosec: u32::try_from(ns).ok()?,
    })
}

/// Planar yaw from a quaternion: `atan2(2 (w z + x y), 1 - 2 (y² + z²))`.
pub fn yaw_from_quaternion(x: f64, y: f64, z: f64, w: f64) -> f64 {
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// A planar pose read from the pose topic.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseSample {
    /// The message's header stamp (robot clock), when present.
    pub stamp: Option<RosTime>,
    pub frame_id: String,
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
    /// Per-axis position variance (m²) from the message's covariance: the mean of its x and y
    /// diagonal entries, when both are finite and ≥ 0 (an odometry covariance of NaN, or
    /// none, gives `None`: the pose is taken as exact).
    pub pose_var: Option<f64>,
}

/// A navigation goal: a planar pose in a frame (normally `map`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    pub frame_id: String,
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

/// Why a message could not be read.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum MsgError {
    #[error("not JSON: {0}")]
    Json(String),
    #[error("not a rosbridge message: {0}")]
    Shape(String),
    #[error("pose message lacks {0}")]
    MissingField(&'static str),
}

/// Replaces bare `NaN`, `Infinity` and `-Infinity` tokens outside strings with `null`.
pub fn sanitize_non_finite(text: &str) -> Cow<'_, str> {
    if !(text.contains("NaN") || text.contains("Infinity")) {
        return Cow::Borrowed(text);
    }
    let b = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let (mut i, mut in_str, mut esc) = (0, false, false);
    let mut copied = 0;
    while i < b.len() {
        let c = b[i];
        if in_str {
            if esc {
                esc = false;
            } else if c == b'\\' {
                esc = true;
            } else if c == b'"' {
                in_str = false;
            }
            i += 1;
            continue;
        }
        if c == b'"' {
            in_str = true;
            i += 1;
            continue;
        }
        let rest = &text[i..];
        let token = ["-Infinity", "Infinity", "NaN"]
            .into_iter()
            .find(|t| rest.starts_with(t));
        if let Some(t) = token {
            out.push_str(&text[copied..i]);
            out.push_str("null");
            i += t.len();
            copied = i;
        } else {
            i += 1;
        }
    }
    out.push_str(&text[copied..]);
    Cow::Owned(out)
}

/// A message from the server.
#[derive(Debug, Clone, PartialEq)]
pub enum ServerMessage {
    Publish {
        topic: String,
        msg: Value,
    },
    Status {
        level: String,
        msg: String,
        id: Option<String>,
    },
    /// Any other `op` (fragments, service responses, ...): passed up, not an error.
    Other {
        op: String,
        value: Value,
    },
}

fn parse_json(text: &str) -> Result<Value, MsgError> {
    serde_json::from_str(&sanitize_non_finite(text)).map_err(|e| MsgError::Json(e.to_string()))
}

fn str_field(v: &Value, k: &str) -> Option<String> {
    v.get(k).and_then(Value::as_str).map(str::to_owned)
}

/// Parses one server message.
pub fn parse_server_message(text: &str) -> Result<ServerMessage, MsgError> {
    let v = parse_json(text)?;
    let op = str_field(&v, "op").ok_or_else(|| MsgError::Shape("no string `op`".into()))?;
    match op.as_str() {
        "publish" => {
            let topic = str_field(&v, "topic")
                .ok_or_else(|| MsgError::Shape("publish without `topic`".into()))?;
            let msg = v
                .get("msg")
                .cloned()
                .ok_or_else(|| MsgError::Shape("publish without `msg`".into()))?;
            Ok(ServerMessage::Publish { topic, msg })
        }
        "status" => Ok(ServerMessage::Status {
            level: str_field(&v, "level").unwrap_or_else(|| "info".into()),
            msg: str_field(&v, "msg").unwrap_or_default(),
            id: str_field(&v, "id"),
        }),
        _ => Ok(ServerMessage::Other { op, value: v }),
    }
}

/// An operation from a client (what the mock server understands).
#[derive(Debug, Clone, PartialEq)]
pub enum ClientOp {
    Subscribe {
        id: Option<String>,
        topic: String,
        type_name: Option<String>,
    },
    Unsubscribe {
        id: Option<String>,
        topic: String,
    },
    Advertise {
        id: Option<String>,
        topic: String,
        type_name: String,
    },
    Unadvertise {
        id: Option<String>,
        topic: String,
    },
    Publish {
        id: Option<String>,
        topic: String,
        msg: Value,
    },
    Other {
        id: Option<String>,
        op: String,
    },
}

/// Parses one client operation.
pub fn parse_client_op(text: &str) -> Result<ClientOp, MsgError> {
    let v = parse_json(text)?;
    let op = str_field(&v, "op").ok_or_else(|| MsgError::Shape("no string `op`".into()))?;
    let id = str_field(&v, "id");
    let topic =
        || str_field(&v, "topic").ok_or_else(|| MsgError::Shape(format!("{op} without `topic`")));
    Ok(match op.as_str() {
        "subscribe" => ClientOp::Subscribe {
            id,
            topic: topic()?,
            type_name: str_field(&v, "type"),
        },
        "unsubscribe" => ClientOp::Unsubscribe {
            id,
            topic: topic()?,
        },
        "advertise" => ClientOp::Advertise {
            id,
            topic: topic()?,
            type_name: str_field(&v, "type")
                .ok_or_else(|| MsgError::Shape("advertise without `type`".into()))?,
        },
        "unadvertise" => ClientOp::Unadvertise {
            id,
            topic: topic()?,
        },
        "publish" => ClientOp::Publish {
            id,
            topic: topic()?,
            msg: v
                .get("msg")
                .cloned()
                .ok_or_else(|| MsgError::Shape("publish without `msg`".into()))?,
        },
        _ => ClientOp::Other { id, op },
    })
}

/// `subscribe` (throttle in ms, 0 = none; `queue_length` 1 keeps only the newest).
pub fn subscribe(id: &str, topic: &str, type_name: Option<&str>, throttle_ms: u32) -> String {
    let mut v = json!({"op": "subscribe", "id": id, "topic": topic,
                       "throttle_rate": throttle_ms, "queue_length": 1});
    if let Some(t) = type_name {
        v["type"] = json!(t);
    }
    v.to_string()
}

pub fn unsubscribe(id: &str, topic: &str) -> String {
    json!({"op": "unsubscribe", "id": id, "topic": topic}).to_string()
}

pub fn advertise(id: &str, topic: &str, type_name: &str) -> String {
    json!({"op": "advertise", "id": id, "topic": topic, "type": type_name}).to_string()
}

pub fn publish(id: Option<&str>, topic: &str, msg: Value) -> String {
    let mut v = json!({"op": "publish", "topic": topic, "msg": msg});
    if let Some(id) = id {
        v["id"] = json!(id);
    }
    v.to_string()
}

pub fn status(level: &str, msg: &str, id: Option<&str>) -> String {
    let mut v = json!({"op": "status", "level": level, "msg": msg});
    if let Some(id) = id {
        v["id"] = json!(id);
    }
    v.to_string()
}

fn quaternion(yaw: f64) -> Value {
    json!({"x": 0.0, "y": 0.0, "z": (yaw / 2.0).sin(), "w": (yaw / 2.0).cos()})
}

fn header(frame_id: &str, stamp: Option<RosTime>, distro: RosDistro) -> Value {
    let mut h = json!({"frame_id": frame_id});
    if let Some(s) = stamp {
        h["stamp"] = s.to_json(distro);
    }
    if distro == RosDistro::Ros1 {
        h["seq"] = json!(0);
    }
    h
}

/// A geometry_msgs/PoseStamped for `goal`. Without a stamp the header carries none and
/// rosbridge fills in the current time.
pub fn pose_stamped(goal: &Goal, stamp: Option<RosTime>, distro: RosDistro) -> Value {
    json!({
        "header": header(&goal.frame_id, stamp, distro),
        "pose": {"position": {"x": goal.x, "y": goal.y, "z": 0.0}, "orientation": quaternion(goal.yaw)}
    })
}

/// A planar pose as a ROS message of type `kind` (what the mock server publishes).
/// `covariance` is the 36-entry pose covariance.
pub fn pose_message(
    kind: PoseMsgType,
    pose: &PoseSample,
    distro: RosDistro,
    covariance: &[f64; 36],
    linear_speed: f64,
) -> Value {
    let stamp = pose.stamp.unwrap_or(RosTime { sec: 0, nanosec: 0 });
    let pose_cov = json!({
        "pose": {"position": {"x": pose.x, "y": pose.y, "z": 0.0}, "orientation": quaternion(pose.yaw)},
        "covariance": covariance.to_vec(),
    });
    match kind {
        PoseMsgType::Odometry => json!({
            "header": header(&pose.frame_id, Some(stamp), distro),
            "child_frame_id": "base_footprint",
            "pose": pose_cov,
            "twist": {
                "twist": {"linear": {"x": linear_speed, "y": 0.0, "z": 0.0},
                          "angular": {"x": 0.0, "y": 0.0, "z": 0.0}},
                "covariance": vec![0.0; 36],
            },
        }),
        PoseMsgType::PoseWithCovarianceStamped => json!({
            "header": header(&pose.frame_id, Some(stamp), distro),
            "pose": pose_cov,
        }),
    }
}

fn num(v: &Value, path: &[&str], what: &'static str) -> Result<f64, MsgError> {
    let mut cur = v;
    for k in path {
        cur = cur.get(*k).ok_or(MsgError::MissingField(what))?;
    }
    cur.as_f64().ok_or(MsgError::MissingField(what))
}

/// Reads a planar pose from an Odometry or a PoseWithCovarianceStamped message (both have
/// `pose.pose` and `pose.covariance`, row-major 6×6 over x, y, z, roll, pitch, yaw; the
/// covariance may be missing or hold NaN/null, and then the pose carries no variance).
pub fn parse_pose(msg: &Value) -> Result<PoseSample, MsgError> {
    let p = msg
        .get("pose")
        .and_then(|p| p.get("pose"))
        .ok_or(MsgError::MissingField("pose.pose"))?;
    let x = num(p, &["position", "x"], "pose.pose.position.x")?;
    let y = num(p, &["position", "y"], "pose.pose.position.y")?;
    let q = |k: &str, what| num(p, &["orientation", k], what);
    let yaw = yaw_from_quaternion(
        q("x", "pose.pose.orientation.x")?,
        q("y", "pose.pose.orientation.y")?,
        q("z", "pose.pose.orientation.z")?,
        q("w", "pose.pose.orientation.w")?,
    );
    if !(x.is_finite() && y.is_finite() && yaw.is_finite()) {
        return Err(MsgError::MissingField("finite position and orientation"));
    }
    let header = msg.get("header");
    Ok(PoseSample {
        stamp: header.and_then(|h| h.get("stamp")).and_then(parse_stamp),
        frame_id: header
            .and_then(|h| str_field(h, "frame_id"))
            .unwrap_or_default(),
        x,
        y,
        yaw,
        pose_var: position_variance(msg),
    })
}

/// `(cov[0] + cov[7]) / 2` of `pose.covariance` (the x and y variances), if both are usable.
fn position_variance(msg: &Value) -> Option<f64> {
    let cov = msg.get("pose")?.get("covariance")?.as_array()?;
    let (xx, yy) = (cov.first()?.as_f64()?, cov.get(7)?.as_f64()?);
    swarmrank_agent::estimate::Reading::per_axis_variance(xx, yy)
}

/// Reads a goal from a PoseStamped message (what the mock server receives).
pub fn parse_goal(msg: &Value) -> Result<Goal, MsgError> {
    let p = msg.get("pose").ok_or(MsgError::MissingField("pose"))?;
    let x = num(p, &["position", "x"], "pose.position.x")?;
    let y = num(p, &["position", "y"], "pose.position.y")?;
    let o = |k: &str| num(p, &["orientation", k], "pose.orientation").unwrap_or(0.0);
    let (qz, qw) = (o("z"), num(p, &["orientation", "w"], "w").unwrap_or(1.0));
    Ok(Goal {
        frame_id: msg
            .get("header")
            .and_then(|h| str_field(h, "frame_id"))
            .unwrap_or_default(),
        x,
        y,
        yaw: yaw_from_quaternion(o("x"), o("y"), qz, qw),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const ODOM_ROS2: &str = r#"{"op":"publish","topic":"/merged_odom","msg":
      {"header": {"stamp": {"sec": 1700000000, "nanosec": 5}, "frame_id": "odom"},
       "child_frame_id": "base_footprint",
       "pose": {"pose": {"position": {"x": 1.5, "y": -0.25, "z": 0.0},
                         "orientation": {"x": 0.0, "y": 0.0, "z": 0.7071067811865476, "w": 0.7071067811865476}},
                "covariance": [NaN, 0, 0, 0, 0, 0, 0, NaN, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, -Infinity]},
       "twist": {"twist": {"linear": {"x": 0.1, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}},
                 "covariance": [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, null]}}}"#;

    const AMCL_ROS1: &str = r#"{"op":"publish","topic":"/amcl_pose","msg":
      {"header": {"seq": 12, "stamp": {"secs": 1600000000, "nsecs": 250000000}, "frame_id": "map"},
       "pose": {"pose": {"position": {"x": 3.0, "y": 4.0, "z": 0.0},
                         "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
                "covariance": [0.25, 0, 0, 0, 0, 0, 0, 0.25, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.06]}}}"#;

    #[test]
    fn odometry_ros2_with_bare_nan_covariance() {
        let m = parse_server_message(ODOM_ROS2).unwrap();
        let ServerMessage::Publish { topic, msg } = m else {
            panic!()
        };
        assert_eq!(topic, "/merged_odom");
        let p = parse_pose(&msg).unwrap();
        assert_eq!(
            p.stamp,
            Some(RosTime {
                sec: 1_700_000_000,
                nanosec: 5
            })
        );
        assert_eq!(p.frame_id, "odom");
        assert_eq!((p.x, p.y), (1.5, -0.25));
        assert_eq!(p.pose_var, None, "a NaN covariance carries no variance");
        assert!((p.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn pose_with_covariance_ros1_stamps() {
        let ServerMessage::Publish { msg, .. } = parse_server_message(AMCL_ROS1).unwrap() else {
            panic!()
        };
        let p = parse_pose(&msg).unwrap();
        assert_eq!(
            p.stamp,
            Some(RosTime {
                sec: 1_600_000_000,
                nanosec: 250_000_000
            })
        );
        assert!((p.stamp.unwrap().as_secs_f64() - 1_600_000_000.25).abs() < 1e-6);
        assert_eq!((p.x, p.y, p.yaw), (3.0, 4.0, 0.0));
        assert_eq!(p.pose_var, Some(0.25), "AMCL's x and y variances");
    }

    #[test]
    fn sanitizer_leaves_strings_alone() {
        let t = r#"{"msg": "NaN is \"Infinity\"", "v": [NaN, -Infinity, Infinity, 1]}"#;
        let s = sanitize_non_finite(t);
        assert_eq!(
            s,
            r#"{"msg": "NaN is \"Infinity\"", "v": [null, null, null, 1]}"#
        );
        assert!(matches!(sanitize_non_finite("{\"a\":1}"), Cow::Borrowed(_)));
    }

    #[test]
    fn status_and_other_ops_and_bad_input() {
        assert_eq!(
            parse_server_message(
                r#"{"op":"status","level":"warning","msg":"filled defaults","id":"adv:goal"}"#
            )
            .unwrap(),
            ServerMessage::Status {
                level: "warning".into(),
                msg: "filled defaults".into(),
                id: Some("adv:goal".into())
            }
        );
        assert!(matches!(
            parse_server_message(r#"{"op":"fragment","data":"x","num":0,"total":2}"#),
            Ok(ServerMessage::Other { .. })
        ));
        assert!(matches!(
            parse_server_message("not json"),
            Err(MsgError::Json(_))
        ));
        assert!(matches!(
            parse_server_message("[1,2]"),
            Err(MsgError::Shape(_))
        ));
        assert!(matches!(
            parse_pose(&json!({"pose": {"pose": {"position": {"x": 1}}}})),
            Err(MsgError::MissingField(_))
        ));
    }

    #[test]
    fn builders_produce_rosbridge_shapes() {
        let s: Value = serde_json::from_str(&subscribe(
            "sub:odom",
            "/merged_odom",
            Some(&PoseMsgType::Odometry.type_name(RosDistro::Ros2)),
            100,
        ))
        .unwrap();
        assert_eq!(s["op"], "subscribe");
        assert_eq!(s["type"], "nav_msgs/msg/Odometry");
        assert_eq!(s["throttle_rate"], 100);
        assert_eq!(
            PoseMsgType::PoseWithCovarianceStamped.type_name(RosDistro::Ros1),
            "geometry_msgs/PoseWithCovarianceStamped"
        );
        let a: Value = serde_json::from_str(&advertise(
            "adv:goal",
            "/goal_pose",
            &pose_stamped_type(RosDistro::Ros2),
        ))
        .unwrap();
        assert_eq!(a["type"], "geometry_msgs/msg/PoseStamped");
        let goal = Goal {
            frame_id: "map".into(),
            x: 2.0,
            y: -1.0,
            yaw: std::f64::consts::PI / 2.0,
        };
        let m1 = pose_stamped(&goal, Some(RosTime { sec: 3, nanosec: 4 }), RosDistro::Ros1);
        assert_eq!(m1["header"]["stamp"]["secs"], 3);
        assert_eq!(m1["header"]["stamp"]["nsecs"], 4);
        let m2 = pose_stamped(&goal, None, RosDistro::Ros2);
        assert!(m2["header"].get("stamp").is_none());
        let back = parse_goal(&m2).unwrap();
        assert_eq!((back.x, back.y, back.frame_id.as_str()), (2.0, -1.0, "map"));
        assert!((back.yaw - goal.yaw).abs() < 1e-12);
        let p: Value = serde_json::from_str(&publish(Some("adv:goal"), "/goal_pose", m2)).unwrap();
        assert_eq!(p["op"], "publish");
        match parse_client_op(&p.to_string()).unwrap() {
            ClientOp::Publish { topic, .. } => assert_eq!(topic, "/goal_pose"),
            other => panic!("{other:?}"),
        }
        assert!(type_matches("nav_msgs/Odometry", "nav_msgs", "Odometry"));
        assert!(type_matches(
            "nav_msgs/msg/Odometry",
            "nav_msgs",
            "Odometry"
        ));
        assert!(!type_matches("nav_msgs/msg/Path", "nav_msgs", "Odometry"));
    }

    #[test]
    fn pose_message_round_trips_through_parse_pose() {
        for kind in [
            PoseMsgType::Odometry,
            PoseMsgType::PoseWithCovarianceStamped,
        ] {
            for distro in [RosDistro::Ros1, RosDistro::Ros2] {
                let p = PoseSample {
                    pose_var: None,
                    stamp: Some(RosTime {
                        sec: 10,
                        nanosec: 20,
                    }),
                    frame_id: "map".into(),
                    x: 1.25,
                    y: 2.5,
                    yaw: -0.5,
                };
                let m = pose_message(kind, &p, distro, &[0.0; 36], 0.3);
                let q = parse_pose(&m).unwrap();
                assert_eq!(q.stamp, p.stamp);
                assert_eq!((q.x, q.y), (p.x, p.y));
                assert!((q.yaw - p.yaw).abs() < 1e-12);
            }
        }
    }
}
