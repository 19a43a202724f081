//! One value of the `range` axis: a communication range in metres, or `"global"` (no range
//! limit, the paper's channel).
//!
//! Deserialised by hand rather than as an untagged enum so that a wrong value gets a message
//! saying what is accepted ("expected a range in metres or \"global\"") instead of serde's
//! "data did not match any variant".

use serde::Deserialize;
use serde::de::{self, Deserializer, Visitor};
use std::fmt;

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RangeValue {
    Metres(f64),
    Global,
}

impl RangeValue {
    /// The value of `comms.range_m` for this axis value (`None`: global).
    pub fn range_m(&self) -> Option<f64> {
        match *self {
            RangeValue::Metres(m) => Some(m),
            RangeValue::Global => None,
        }
    }
}

/// The condition label: `5`, `12.5` or `global`.
impl fmt::Display for RangeValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RangeValue::Metres(m) => write!(f, "{m}"),
            RangeValue::Global => f.write_str("global"),
        }
    }
}

struct RangeVisitor;

impl Visitor<'_> for RangeVisitor {
    type Value = RangeValue;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a range in metres or \"global\"")
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<RangeValue, E> {
        Ok(RangeValue::Metres(v))
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<RangeValue, E> {
        Ok(RangeValue::Metres(v as f64))
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<RangeValue, E> {
        Ok(RangeValue::Metres(v as f64))
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<RangeValue, E> {
        if v == "global" {
            Ok(RangeValue::Global)
        } else {
            Err(E::invalid_value(de::Unexpected::Str(v), &self))
        }
    }
}

impl<'de> Deserialize<'de> for RangeValue {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<RangeValue, D::Error> {
        d.deserialize_any(RangeVisitor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Deserialize)]
    struct Holder {
        range: Vec<RangeValue>,
    }

    #[test]
    fn numbers_and_global_parse_and_print_as_labels() {
        let h: Holder = toml::from_str("range = [2, 7.5, \"global\"]").unwrap();
        assert_eq!(
            h.range,
            [
                RangeValue::Metres(2.0),
                RangeValue::Metres(7.5),
                RangeValue::Global
            ]
        );
        let labels: Vec<String> = h.range.iter().map(ToString::to_string).collect();
        assert_eq!(labels, ["2", "7.5", "global"]);
        assert_eq!(h.range[2].range_m(), None);
        let err = toml::from_str::<Holder>("range = [true]")
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(err.contains("\"global\""), "{err}");
    }
}
