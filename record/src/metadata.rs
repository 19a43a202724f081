//! The recording's MCAP metadata record (named [`METADATA_NAME`]): what a reader needs to
//! line the recording up with other data and to read its numbers, without knowing
//! swarmrank: where log time 0 is, how long a step is, the unit of every value, the
//! project's version and (for `run` and `launch`) the run's configuration.
//!
//! Deterministic: nothing in it comes from the wall clock or the machine, so two recordings
//! of one seed stay byte-identical.

use std::collections::BTreeMap;

use crate::frame::{FRAME_FORMAT, Scene};

/// The metadata record's name.
pub const METADATA_NAME: &str = "swarmrank";

/// What log time 0 is: the run's start (step 0). Log times count from it, never from the wall
/// clock, so a viewer that reads them as Unix times shows step 0 as 1970-01-01T00:00:00Z.
pub const TIME_ORIGIN: &str = "run start (step 0); not a wall-clock time: \
                               viewers show it as 1970-01-01T00:00:00Z";

/// The metadata of a recording of `scene`; `config` is the run's configuration as JSON
/// (absent where the recorder was given none, as on a rover).
pub fn recording_metadata(
    scene: &Scene,
    config: Option<&serde_json::Value>,
) -> BTreeMap<String, String> {
    let unit = scene.unit;
    let mut m: BTreeMap<String, String> = [
        ("time_origin", TIME_ORIGIN.to_string()),
        (
            "log_time",
            "step × step_duration_ns, in ns since the time origin".into(),
        ),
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
    if let Some(c) = config {
        m.insert("config".into(), c.to_string());
    }
    m
}
