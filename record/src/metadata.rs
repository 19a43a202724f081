//! The recording's MCAP metadata record (named [`METADATA_NAME`]): what a reader needs to
//! line the recording up with other data and to read its numbers, without knowing
//! swarmrank: where log time 0 is, how long a step is, the unit of every value, the
//! project's version and (for `run` and `launch`) the run's configuration.
//!
//! Nothing in it comes from the machine, and from the wall clock only the start of a recording
//! made with `--time-origin wall-clock`: two recordings of one seed with the fixed origin
//! stay byte-identical.

use std::collections::BTreeMap;

use crate::frame::{FRAME_FORMAT, Scene};
use crate::time_origin::TimeOrigin;

/// The metadata record's name.
pub const METADATA_NAME: &str = "swarmrank";

/// How a log time is made with the fixed origin: log time 0 is step 0, not a wall-clock time,
/// so a viewer that reads log times as Unix times shows step 0 as 1970-01-01T00:00:00Z.
pub const FIXED_LOG_TIME: &str = "step × step_duration_ns, in ns since the run's start \
                                  (step 0); not a wall-clock time: viewers show step 0 as \
                                  1970-01-01T00:00:00Z";

/// How a log time is made with the wall-clock origin.
pub const WALL_CLOCK_LOG_TIME: &str = "start_unix_ns + step × step_duration_ns: ns since \
                                       the Unix epoch (UTC), on the wall clock; step 0 is \
                                       the run's start";

/// The metadata of a recording of `scene`; `config` is the run's configuration as JSON
/// (absent where the recorder was given none, as on a rover).
pub fn recording_metadata(
    scene: &Scene,
    config: Option<&serde_json::Value>,
) -> BTreeMap<String, String> {
    let unit = scene.unit;
    let origin = scene.time_base.origin;
    let log_time = match origin {
        TimeOrigin::Fixed => FIXED_LOG_TIME,
        TimeOrigin::WallClock => WALL_CLOCK_LOG_TIME,
    };
    let mut m: BTreeMap<String, String> = [
        ("time_origin", origin.name().to_string()),
        ("log_time", log_time.into()),
        ("step_duration_ns", scene.step_period_ns.to_string()),
        ("unit.log_time", "ns".into()),
        ("unit.position", "m (map frame)".into()),
        // The measured values, the true values and every estimate's mean.
        ("unit.value", unit.label().into()),
        ("unit.variance", unit.squared().into()),
        ("unit.step", "steps".into()),
        ("version", env!("CARGO_PKG_VERSION").into()),
        ("recording_format", FRAME_FORMAT.to_string()),
        ("map", scene.map.clone()),
        ("seed", scene.seed.to_string()),
        ("robots", scene.robots.to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    if origin == TimeOrigin::WallClock {
        m.insert(
            "start_unix_ns".into(),
            scene.time_base.start_unix_ns.to_string(),
        );
    }
    if let Some(c) = config {
        m.insert("config".into(), c.to_string());
    }
    m
}
