//! What a recording's log time 0 is (`--time-origin`): a fixed origin, or the wall clock at
//! the start of the run.
//!
//! * **Fixed** (the default of `run` and `launch`): log time 0 is step 0. Nothing comes from
//!   the clock, so the same seed gives the same bytes, and `run` and `launch --lockstep`
//!   record the same file. A viewer that reads log times as Unix times shows step 0 as
//!   1970-01-01T00:00:00Z.
//! * **Wall clock** (the default of the rover bridge): log time 0 is the Unix epoch and step 0
//!   is the wall-clock time the run started, so a rover's recording lines up with a rosbag2
//!   recording (or any other log on the wall clock) of the same rover.
//!
//! Sans-IO: the caller reads the clock once, at the start, and passes it in
//! ([`TimeBase::at`]); a log time is then `start_unix_ns + step × step period`.

use std::fmt;
use std::str::FromStr;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

/// The choice (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum TimeOrigin {
    #[default]
    #[serde(rename = "fixed")]
    Fixed,
    #[serde(rename = "wall-clock")]
    WallClock,
}

impl TimeOrigin {
    pub fn name(self) -> &'static str {
        match self {
            TimeOrigin::Fixed => "fixed",
            TimeOrigin::WallClock => "wall-clock",
        }
    }
}

impl fmt::Display for TimeOrigin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is not `fixed` or `wall-clock`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown time origin {0:?} (fixed or wall-clock)")]
pub struct UnknownTimeOrigin(pub String);

impl FromStr for TimeOrigin {
    type Err = UnknownTimeOrigin;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "fixed" => Ok(TimeOrigin::Fixed),
            "wall-clock" => Ok(TimeOrigin::WallClock),
            _ => Err(UnknownTimeOrigin(s.to_string())),
        }
    }
}

/// The origin of one recording, resolved at its start: where step 0 is on the log-time axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TimeBase {
    pub origin: TimeOrigin,
    /// The log time of step 0, in ns since the Unix epoch (0 with a fixed origin).
    pub start_unix_ns: u64,
}

impl TimeBase {
    /// A fixed origin: step 0 at log time 0.
    pub const FIXED: TimeBase = TimeBase {
        origin: TimeOrigin::Fixed,
        start_unix_ns: 0,
    };

    /// `origin` for a run that starts at `now` (read only for the wall clock; a clock before
    /// 1970 counts as 1970).
    pub fn at(origin: TimeOrigin, now: SystemTime) -> TimeBase {
        match origin {
            TimeOrigin::Fixed => TimeBase::FIXED,
            TimeOrigin::WallClock => TimeBase {
                origin,
                start_unix_ns: now
                    .duration_since(UNIX_EPOCH)
                    .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)),
            },
        }
    }

    pub fn is_fixed(&self) -> bool {
        *self == TimeBase::FIXED
    }

    /// The log time of `step` with steps of `period_ns`.
    pub fn log_time(&self, step: u64, period_ns: u64) -> u64 {
        self.start_unix_ns
            .saturating_add(step.saturating_mul(period_ns))
    }

    /// The step of a log time (the inverse of [`Self::log_time`], rounding down).
    pub fn step_of(&self, log_time: u64, period_ns: u64) -> u64 {
        log_time.saturating_sub(self.start_unix_ns) / period_ns.max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn names_parse_back_and_others_are_refused() {
        for o in [TimeOrigin::Fixed, TimeOrigin::WallClock] {
            assert_eq!(o.name().parse::<TimeOrigin>(), Ok(o));
        }
        let err = "wall".parse::<TimeOrigin>().unwrap_err();
        assert!(err.to_string().contains("fixed or wall-clock"), "{err}");
    }

    #[test]
    fn log_times_count_from_the_origin() {
        let now = UNIX_EPOCH + Duration::from_nanos(1_700_000_000_123_456_789);
        let fixed = TimeBase::at(TimeOrigin::Fixed, now);
        assert!(fixed.is_fixed());
        assert_eq!(fixed.log_time(3, 1_000_000_000), 3_000_000_000);
        let wall = TimeBase::at(TimeOrigin::WallClock, now);
        assert_eq!(wall.start_unix_ns, 1_700_000_000_123_456_789);
        let t = wall.log_time(250, 1_000_000);
        assert_eq!(t, 1_700_000_000_373_456_789);
        assert_eq!(wall.step_of(t, 1_000_000), 250);
        assert_eq!(wall.step_of(t + 999_999, 1_000_000), 250);
    }
}
