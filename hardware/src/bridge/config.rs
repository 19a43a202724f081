//! The bridge's TOML configuration: what to read ([`BridgeConfig::from_toml_str`]), what it
//! means, and validation whose errors name the offending field (`serial.baud`, ...).
//!
//! ```toml
//! [serial]
//! port = "/dev/serial/by-id/usb-FTDI_FT231X_USB_UART_D30A1B2C-if00-port0"
//! baud = 115200            # the radio's BD (BD=7 is 115200)
//! ap = 2                   # the radio's AP: 1 or 2
//! rssi = "db_query"        # Zigbee: DB after each 0x90; "per_packet": 802.15.4 with AO=2
//! beacon = "0013A20040A1B2C3"   # 64-bit (16 hex digits), 16-bit (<= 4), or "any"
//!
//! [rosbridge]
//! url = "ws://127.0.0.1:9090"
//! distro = "ros2"          # or "ros1"
//! pose_topic = "/amcl_pose"
//! pose_type = "pose_with_covariance_stamped"   # or "odometry"
//! goal_topic = "/goal_pose"
//!
//! [ros_out]              # what the swarm believes, back out to ROS (see [`super::ros_out`])
//! rate_hz = 1.0
//!
//! [arrival]
//! radius_m = 0.5
//! dwell_s = 2.0
//!
//! [patrol]
//! map = "lobby"            # an embedded map name or a path to a .graph file
//! robot = 0                # this rover's id, 0..swarm.size
//! strategy = "sebs"        # cgg, sebs, gbs, rand, cr, hcr
//! speed_mps = 0.3          # nominal travel speed: the strategy's edge travel times
//! ```
//!
//! plus `[swarm]`, `[agent]` and `[trial]` for `swarmrank-bridge run` (see
//! [`super::swarm_config`]).
//!
//! Every field except `serial.port` has a default (shown by [`BridgeConfig::example_toml`]).
//! Unknown keys are errors, so a typo does not silently fall back to a default.

use std::time::Duration;

use serde::{Deserialize, Serialize};
use swarmrank_agent::map::{MapBundle, MapError, files};
use thiserror::Error;

use super::arrival::ArrivalParams;
use super::ros_out::{RosOutSection, validate_ros_out};
use super::swarm_config::{AgentSection, SwarmSection, TrialSection, validate_run_sections};
use crate::rosbridge::msg::{PoseMsgType, RosDistro};
use crate::rosbridge::{RosbridgeConfig, parse_ws_url};
use crate::serial::{BeaconFilter, RssiSource, SerialConfig, TrackerConfig};
use crate::xbee::ApiMode;

/// Why a configuration was refused.
#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("config is not valid TOML or has a wrong key/type: {0}")]
    Toml(String),
    #[error("config field `{field}` = {value}: {reason}")]
    Invalid {
        field: &'static str,
        value: String,
        reason: String,
    },
    /// An estimator setting of `[agent]` out of range (checked where every configuration
    /// checks it, [`swarmrank_agent::estimate::settings`]).
    #[error("config field {0}")]
    Setting(#[from] swarmrank_agent::estimate::SettingsError),
    #[error("config field `patrol.map` = {value:?}: {source}")]
    Map {
        value: String,
        source: Box<MapError>,
    },
    #[error("cannot read config file {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    /// What [`BridgeConfig::load`] found wrong in a file, with the file named.
    #[error("in {path}: {source}")]
    InFile {
        path: String,
        source: Box<ConfigError>,
    },
}

pub(super) fn invalid(
    field: &'static str,
    value: impl std::fmt::Display,
    reason: impl Into<String>,
) -> ConfigError {
    ConfigError::Invalid {
        field,
        value: value.to_string(),
        reason: reason.into(),
    }
}

/// `[serial]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SerialSection {
    pub port: String,
    pub baud: u32,
    pub ap: u8,
    pub rssi: RssiSource,
    pub beacon: String,
    pub first_frame_timeout_s: f64,
    pub read_timeout_ms: u64,
    pub db_timeout_ms: u64,
}

impl Default for SerialSection {
    fn default() -> Self {
        SerialSection {
            port: String::new(),
            baud: 115_200,
            ap: 2,
            rssi: RssiSource::DbQuery,
            beacon: "any".into(),
            first_frame_timeout_s: 5.0,
            read_timeout_ms: 100,
            db_timeout_ms: 200,
        }
    }
}

/// `[rosbridge]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RosbridgeSection {
    pub url: String,
    pub distro: RosDistro,
    pub pose_topic: String,
    pub pose_type: PoseMsgType,
    pub goal_topic: String,
    pub goal_frame: String,
    pub throttle_ms: u32,
    pub stale_after_s: f64,
}

impl Default for RosbridgeSection {
    fn default() -> Self {
        RosbridgeSection {
            url: "ws://127.0.0.1:9090".into(),
            distro: RosDistro::Ros2,
            pose_topic: "/amcl_pose".into(),
            pose_type: PoseMsgType::PoseWithCovarianceStamped,
            goal_topic: "/goal_pose".into(),
            goal_frame: "map".into(),
            throttle_ms: 0,
            stale_after_s: 1.0,
        }
    }
}

/// `[arrival]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArrivalSection {
    /// Within this distance of a node, the rover is "at" it, m.
    pub radius_m: f64,
    /// It must stay there this long before arrival is declared, s; the measurement averages
    /// the RSSI readings of this window.
    pub dwell_s: f64,
    /// Hysteresis: once inside, the rover leaves only beyond `radius_m + leave_margin_m`.
    pub leave_margin_m: f64,
}

impl Default for ArrivalSection {
    fn default() -> Self {
        ArrivalSection {
            radius_m: 0.5,
            dwell_s: 2.0,
            leave_margin_m: 0.2,
        }
    }
}

/// `[patrol]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PatrolSection {
    /// Embedded map name or path to a `.graph` file.
    pub map: String,
    /// This rover's robot id in the swarm.
    pub robot: u32,
    /// Patrol strategy of the agent (`cgg`, `sebs`, `gbs`, `rand`, `cr`, `hcr`).
    pub strategy: String,
    /// Nominal travel speed, m/s: edge lengths become the strategy's travel times in ticks.
    pub speed_mps: f64,
}

impl Default for PatrolSection {
    fn default() -> Self {
        PatrolSection {
            map: "lobby".into(),
            robot: 0,
            strategy: "sebs".into(),
            speed_mps: 0.3,
        }
    }
}

/// The whole configuration, as read. [`BridgeConfig::validate`] checks it;
/// [`BridgeConfig::from_toml_str`] reads and validates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    pub serial: SerialSection,
    pub rosbridge: RosbridgeSection,
    pub ros_out: RosOutSection,
    pub arrival: ArrivalSection,
    pub patrol: PatrolSection,
    pub swarm: SwarmSection,
    pub agent: AgentSection,
    pub trial: TrialSection,
}

/// Baud rates an XBee's `BD` register selects (BD=0..8).
pub const XBEE_BAUDS: [u32; 9] = [
    1200, 2400, 4800, 9600, 19200, 38400, 57600, 115_200, 230_400,
];

pub(super) fn topic_ok(field: &'static str, t: &str) -> Result<(), ConfigError> {
    if t.is_empty() {
        return Err(invalid(field, "\"\"", "must name a topic, e.g. /amcl_pose"));
    }
    if t.chars().any(|c| c.is_whitespace()) {
        return Err(invalid(
            field,
            format!("{t:?}"),
            "a ROS topic name has no spaces",
        ));
    }
    Ok(())
}

fn positive(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, v, "must be a finite number > 0"))
    }
}

fn non_negative(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(invalid(field, v, "must be a finite number >= 0"))
    }
}

impl BridgeConfig {
    /// Reads and validates TOML text.
    pub fn from_toml_str(text: &str) -> Result<BridgeConfig, ConfigError> {
        let mut c: BridgeConfig =
            toml::from_str(text).map_err(|e| ConfigError::Toml(e.to_string()))?;
        if let Some(warning) = c.agent.take_deprecated()? {
            tracing::warn!("{warning}");
        }
        c.validate()?;
        Ok(c)
    }

    /// Reads and validates a file.
    pub fn load(path: &std::path::Path) -> Result<BridgeConfig, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text).map_err(|e| ConfigError::InFile {
            path: path.display().to_string(),
            source: Box::new(e),
        })
    }

    /// A complete example with every default filled in.
    pub fn example_toml() -> String {
        let mut c = BridgeConfig::default();
        c.serial.port = "/dev/serial/by-id/usb-FTDI_FT231X_USB_UART-if00-port0".into();
        toml::to_string(&c).unwrap_or_default()
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let s = &self.serial;
        if s.port.trim().is_empty() {
            return Err(invalid(
                "serial.port",
                "\"\"",
                "required: the XBee's device, preferably /dev/serial/by-id/...",
            ));
        }
        if !XBEE_BAUDS.contains(&s.baud) {
            return Err(invalid(
                "serial.baud",
                s.baud,
                format!(
                    "an XBee runs at one of {XBEE_BAUDS:?} (BD=0..8); 115200 (BD=7) is recommended"
                ),
            ));
        }
        ApiMode::try_from(s.ap).map_err(|why| invalid("serial.ap", s.ap, why))?;
        s.beacon
            .parse::<BeaconFilter>()
            .map_err(|why| invalid("serial.beacon", format!("{:?}", s.beacon), why))?;
        positive("serial.first_frame_timeout_s", s.first_frame_timeout_s)?;
        if !(10..=1000).contains(&s.read_timeout_ms) {
            return Err(invalid(
                "serial.read_timeout_ms",
                s.read_timeout_ms,
                "must be 10-1000 (50-200 recommended)",
            ));
        }
        if s.db_timeout_ms == 0 {
            return Err(invalid("serial.db_timeout_ms", 0, "must be > 0"));
        }
        let r = &self.rosbridge;
        parse_ws_url(&r.url)
            .map_err(|e| invalid("rosbridge.url", format!("{:?}", r.url), e.to_string()))?;
        topic_ok("rosbridge.pose_topic", &r.pose_topic)?;
        topic_ok("rosbridge.goal_topic", &r.goal_topic)?;
        if r.goal_frame.trim().is_empty() {
            return Err(invalid(
                "rosbridge.goal_frame",
                "\"\"",
                "must name a frame, normally map",
            ));
        }
        positive("rosbridge.stale_after_s", r.stale_after_s)?;
        validate_ros_out(&self.ros_out, &[&r.pose_topic, &r.goal_topic])?;
        let a = &self.arrival;
        positive("arrival.radius_m", a.radius_m)?;
        non_negative("arrival.dwell_s", a.dwell_s)?;
        non_negative("arrival.leave_margin_m", a.leave_margin_m)?;
        if self.patrol.map.trim().is_empty() {
            return Err(invalid(
                "patrol.map",
                "\"\"",
                "an embedded map name (e.g. lobby) or a path",
            ));
        }
        let p = &self.patrol;
        p.strategy
            .parse::<swarmrank_agent::patrol::PatrolKind>()
            .map_err(|e| {
                invalid(
                    "patrol.strategy",
                    format!("{:?}", p.strategy),
                    e.to_string(),
                )
            })?;
        positive("patrol.speed_mps", p.speed_mps)?;
        validate_run_sections(&self.swarm, &self.agent, &self.trial, p.robot)
    }

    /// Loads the patrol map (embedded name or path).
    pub fn load_map(&self) -> Result<MapBundle, ConfigError> {
        files::resolve(&self.patrol.map).map_err(|source| ConfigError::Map {
            value: self.patrol.map.clone(),
            source: Box::new(source),
        })
    }

    /// The API mode. Call after [`BridgeConfig::validate`] (falls back to AP=2 otherwise).
    pub fn api_mode(&self) -> ApiMode {
        ApiMode::try_from(self.serial.ap).unwrap_or(ApiMode::Ap2)
    }

    /// The serial link's settings.
    pub fn serial_config(&self) -> SerialConfig {
        let s = &self.serial;
        let mut tracker = TrackerConfig::new(s.rssi, s.beacon.parse().unwrap_or_default());
        tracker.db_timeout_ms = s.db_timeout_ms;
        let mut c = SerialConfig::new(s.port.clone(), s.baud, self.api_mode(), tracker);
        c.read_timeout = Duration::from_millis(s.read_timeout_ms);
        c.first_frame_timeout = Duration::from_secs_f64(s.first_frame_timeout_s.max(0.001));
        c
    }

    /// The rosbridge client's settings.
    pub fn rosbridge_config(&self) -> RosbridgeConfig {
        let r = &self.rosbridge;
        let mut c = RosbridgeConfig::new(r.url.clone(), r.pose_topic.clone(), r.pose_type);
        c.distro = r.distro;
        c.goal_topic = r.goal_topic.clone();
        c.throttle_ms = r.throttle_ms;
        c.stale_after = Duration::from_secs_f64(r.stale_after_s.max(0.001));
        c
    }

    /// The arrival detector's settings.
    pub fn arrival_params(&self) -> ArrivalParams {
        let a = &self.arrival;
        ArrivalParams {
            radius_m: a.radius_m,
            dwell_ms: (a.dwell_s * 1000.0).round() as u64,
            leave_margin_m: a.leave_margin_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FULL: &str = r#"
[serial]
port = "/dev/serial/by-id/usb-FTDI-if00-port0"
baud = 115200
ap = 2
rssi = "db_query"
beacon = "0013A20040A1B2C3"

[rosbridge]
url = "ws://127.0.0.1:9090"
distro = "ros1"
pose_topic = "/amcl_pose"
pose_type = "pose_with_covariance_stamped"
goal_topic = "/move_base_simple/goal"

[arrival]
radius_m = 0.4
dwell_s = 3.0

[patrol]
map = "lobby"
robot = 2

[swarm]
name = "lobby-3"
size = 4
"#;

    fn field_of(e: ConfigError) -> String {
        match e {
            ConfigError::Invalid { field, .. } => field.to_owned(),
            ConfigError::Map { .. } => "patrol.map".into(),
            other => panic!("not a field error: {other}"),
        }
    }

    fn with(key_line: &str, replacement: &str) -> String {
        FULL.replace(key_line, replacement)
    }

    #[test]
    fn full_config_reads_and_converts() {
        let c = BridgeConfig::from_toml_str(FULL).unwrap();
        assert_eq!(c.patrol.robot, 2);
        let s = c.serial_config();
        assert_eq!(s.mode, ApiMode::Ap2);
        assert_eq!(
            s.tracker.beacon,
            BeaconFilter::Addr64(0x0013_A200_40A1_B2C3)
        );
        let r = c.rosbridge_config();
        assert_eq!(r.distro, RosDistro::Ros1);
        assert_eq!(r.goal_topic, "/move_base_simple/goal");
        assert_eq!(c.arrival_params().dwell_ms, 3000);
        assert_eq!(c.load_map().unwrap().graph.node_count(), 14);
    }

    #[test]
    fn defaults_need_only_the_port_and_the_example_round_trips() {
        let c = BridgeConfig::from_toml_str("[serial]\nport = \"/dev/ttyUSB0\"\n").unwrap();
        assert_eq!(c.serial.baud, 115_200);
        assert_eq!(c.patrol.map, "lobby");
        let ex = BridgeConfig::example_toml();
        let back = BridgeConfig::from_toml_str(&ex).unwrap();
        assert_eq!(back.rosbridge, RosbridgeSection::default());
        assert_eq!(
            field_of(BridgeConfig::from_toml_str("").unwrap_err()),
            "serial.port"
        );
    }

    #[test]
    fn each_bad_value_names_its_field() {
        let cases = [
            ("baud = 115200", "baud = 115201", "serial.baud"),
            ("ap = 2", "ap = 0", "serial.ap"),
            ("ap = 2", "ap = 3", "serial.ap"),
            (
                "beacon = \"0013A20040A1B2C3\"",
                "beacon = \"0013A2\"",
                "serial.beacon",
            ),
            (
                "url = \"ws://127.0.0.1:9090\"",
                "url = \"wss://leo:9090\"",
                "rosbridge.url",
            ),
            (
                "url = \"ws://127.0.0.1:9090\"",
                "url = \"127.0.0.1:9090\"",
                "rosbridge.url",
            ),
            (
                "pose_topic = \"/amcl_pose\"",
                "pose_topic = \"\"",
                "rosbridge.pose_topic",
            ),
            (
                "goal_topic = \"/move_base_simple/goal\"",
                "goal_topic = \"a b\"",
                "rosbridge.goal_topic",
            ),
            ("radius_m = 0.4", "radius_m = 0.0", "arrival.radius_m"),
            ("radius_m = 0.4", "radius_m = nan", "arrival.radius_m"),
            ("dwell_s = 3.0", "dwell_s = -1.0", "arrival.dwell_s"),
            ("map = \"lobby\"", "map = \"\"", "patrol.map"),
            ("size = 4", "size = 2", "patrol.robot"),
            (
                "robot = 2",
                "robot = 2\nstrategy = \"zigzag\"",
                "patrol.strategy",
            ),
            ("name = \"lobby-3\"", "name = \"\"", "swarm.name"),
        ];
        for (from, to, field) in cases {
            let text = with(from, to);
            assert_ne!(text, FULL, "{from} not found");
            let e = BridgeConfig::from_toml_str(&text).unwrap_err();
            let msg = e.to_string();
            assert_eq!(field_of(e), field, "{to}: {msg}");
            assert!(msg.contains(field), "{msg}");
        }
        let c =
            BridgeConfig::from_toml_str(&with("map = \"lobby\"", "map = \"no-such-map\"")).unwrap();
        let e = c.load_map().unwrap_err();
        assert!(e.to_string().contains("patrol.map"), "{e}");
    }

    #[test]
    fn unknown_keys_and_wrong_types_are_refused() {
        let e =
            BridgeConfig::from_toml_str(&with("baud = 115200", "baud_rate = 115200")).unwrap_err();
        assert!(
            matches!(&e, ConfigError::Toml(m) if m.contains("baud_rate")),
            "{e}"
        );
        let e = BridgeConfig::from_toml_str(&with("baud = 115200", "baud = \"fast\"")).unwrap_err();
        assert!(
            matches!(&e, ConfigError::Toml(m) if m.contains("baud")),
            "{e}"
        );
        let e = BridgeConfig::from_toml_str(&with("rssi = \"db_query\"", "rssi = \"pwm\""))
            .unwrap_err();
        assert!(
            matches!(&e, ConfigError::Toml(m) if m.contains("rssi")),
            "{e}"
        );
    }
}
