//! The recording's topics: one place, shared by the writer and the reader.

pub const SCENE: &str = "/swarmrank/scene";
pub const REPORT: &str = "/swarmrank/report";
pub const MAP: &str = "/map";
pub const GRAPH: &str = "/graph";
pub const ROBOTS: &str = "/robots";
/// Every robot's state of a frame, in one message.
pub const ROBOT_STATES: &str = "/robots/state";
pub const VISITS: &str = "/visits";
/// A rover's raw RSSI readings, one message each.
pub const READINGS: &str = "/rssi";
pub const LOG: &str = "/log";

pub fn robot_pose(robot: u32) -> String {
    format!("/robot/{robot}/pose")
}
pub fn robot_estimates(robot: u32, estimator: &str) -> String {
    format!("/robot/{robot}/estimates/{estimator}")
}
pub fn collective(estimator: &str) -> String {
    format!("/estimates/{estimator}")
}
pub fn ranking(estimator: &str) -> String {
    format!("/ranking/{estimator}")
}
pub fn nodes(estimator: &str) -> String {
    format!("/nodes/{estimator}")
}
pub fn metrics(estimator: &str) -> String {
    format!("/metrics/{estimator}")
}

/// What a topic carries, for the reader.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Topic<'a> {
    Scene,
    Report,
    Log,
    Visits,
    Readings,
    RobotStates,
    RobotEstimates,
    Collective,
    Ranking,
    Metrics,
    /// Foxglove-only views (map, graph, robots, poses, coloured nodes): not read back.
    Display,
    Other(&'a str),
}

pub fn classify(topic: &str) -> Topic<'_> {
    match topic {
        SCENE => return Topic::Scene,
        REPORT => return Topic::Report,
        LOG => return Topic::Log,
        VISITS => return Topic::Visits,
        READINGS => return Topic::Readings,
        ROBOT_STATES => return Topic::RobotStates,
        MAP | GRAPH | ROBOTS => return Topic::Display,
        _ => {}
    }
    let parts: Vec<&str> = topic.trim_start_matches('/').split('/').collect();
    match parts.as_slice() {
        ["robot", _, "pose"] => Topic::Display,
        ["robot", _, "estimates", _] => Topic::RobotEstimates,
        ["estimates", _] => Topic::Collective,
        ["ranking", _] => Topic::Ranking,
        ["metrics", _] => Topic::Metrics,
        ["nodes", _] => Topic::Display,
        _ => Topic::Other(topic),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_written_topic_is_classified() {
        assert_eq!(classify(ROBOT_STATES), Topic::RobotStates);
        assert_eq!(classify(READINGS), Topic::Readings);
        assert_eq!(classify(&robot_pose(3)), Topic::Display);
        assert_eq!(classify(&robot_estimates(0, "gbp")), Topic::RobotEstimates);
        assert_eq!(classify(&collective("gbp")), Topic::Collective);
        assert_eq!(classify(&ranking("simple")), Topic::Ranking);
        assert_eq!(classify(&metrics("weighted")), Topic::Metrics);
        assert_eq!(classify(&nodes("gbp")), Topic::Display);
        for t in [MAP, GRAPH, ROBOTS] {
            assert_eq!(classify(t), Topic::Display);
        }
        assert_eq!(classify("/elsewhere"), Topic::Other("/elsewhere"));
    }
}
