//! The ROS messages of where robots are, as serde types in either distro's field names:
//! `geometry_msgs/PoseStamped`, `geometry_msgs/PoseArray`, `nav_msgs/Path` and the TF tree
//! (`tf2_msgs/TFMessage` of `geometry_msgs/TransformStamped`), for RViz. Pure: shapes and
//! type names, no I/O. The header, pose and vector types are [`super::viz`]'s.

use serde::{Deserialize, Serialize};

use super::msg::RosDistro;
use super::viz::{Header, Pose, Quaternion, Vector3, styled};

/// A planar pose (`z` = 0, rotated by `yaw` about the vertical).
pub fn planar_pose(x: f64, y: f64, yaw: f64) -> Pose {
    Pose {
        position: Vector3 { x, y, z: 0.0 },
        orientation: yaw_quaternion(yaw),
    }
}

/// The rotation by `yaw` radians about z.
pub fn yaw_quaternion(yaw: f64) -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: (yaw / 2.0).sin(),
        w: (yaw / 2.0).cos(),
    }
}

/// `geometry_msgs/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

/// `geometry_msgs/PoseArray`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseArray {
    pub header: Header,
    pub poses: Vec<Pose>,
}

/// `nav_msgs/Path`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Path {
    pub header: Header,
    pub poses: Vec<PoseStamped>,
}

/// `geometry_msgs/Transform`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

impl Transform {
    /// The transform that puts a child frame at `pose` in its parent.
    pub fn of_pose(pose: &Pose) -> Transform {
        Transform {
            translation: pose.position,
            rotation: pose.orientation,
        }
    }
}

/// `geometry_msgs/TransformStamped`: `header.frame_id` is the parent frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

/// `tf2_msgs/TFMessage`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

pub fn pose_array_type(distro: RosDistro) -> String {
    styled("geometry_msgs", "PoseArray", distro)
}

pub fn path_type(distro: RosDistro) -> String {
    styled("nav_msgs", "Path", distro)
}

pub fn tf_message_type(distro: RosDistro) -> String {
    styled("tf2_msgs", "TFMessage", distro)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rosbridge::msg::RosTime;

    #[test]
    fn shapes_and_type_names() {
        let h = Header::new("map", RosTime { sec: 1, nanosec: 2 }, RosDistro::Ros2);
        let p = planar_pose(1.0, 2.0, std::f64::consts::PI);
        let tf = TfMessage {
            transforms: vec![TransformStamped {
                header: h.clone(),
                child_frame_id: "robot_0".into(),
                transform: Transform::of_pose(&p),
            }],
        };
        let v = serde_json::to_value(&tf).unwrap();
        let t = &v["transforms"][0];
        assert_eq!(t["header"]["frame_id"], "map");
        assert_eq!(t["child_frame_id"], "robot_0");
        assert_eq!(t["transform"]["translation"]["y"], 2.0);
        assert!((t["transform"]["rotation"]["z"].as_f64().unwrap() - 1.0).abs() < 1e-12);
        let path = Path {
            header: h.clone(),
            poses: vec![PoseStamped { header: h, pose: p }],
        };
        let v = serde_json::to_value(&path).unwrap();
        assert_eq!(v["poses"][0]["pose"]["position"]["x"], 1.0);
        assert_eq!(path_type(RosDistro::Ros2), "nav_msgs/msg/Path");
        assert_eq!(tf_message_type(RosDistro::Ros1), "tf2_msgs/TFMessage");
        assert_eq!(
            pose_array_type(RosDistro::Ros2),
            "geometry_msgs/msg/PoseArray"
        );
    }
}
