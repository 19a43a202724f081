//! How a measurement's noise becomes the precision `p` of its unary factor.
//!
//! GBP itself never sees a sigma: it receives per-node sufficient statistics
//! `(P_i, S_i) = (Σ p_k, Σ p_k z_k)`. Which `p` a measurement gets is the caller's modelling
//! choice, and it changes the balance between data and the smoothness prior completely
//! (docs/model.md §8): with `p = 1/σ²` and σ in 0.05–0.3, one measurement outweighs a 10 m edge at
//! κ = 1 by a factor 100–4000; with `p = 1` the smoothing is far stronger.

use serde::{Deserialize, Serialize};

use super::choice::NumberOrWord;

/// The measurement precision model (`measurement_precision`): written as a number (a constant
/// precision) or `inverse-variance`, in TOML and on the command line alike.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum MeasurementPrecision {
    /// `p = 1 / σ²` (default): the statistically correct weight for Gaussian noise of std σ.
    #[default]
    InverseVariance,
    /// The same precision for every measurement, whatever its σ (e.g. `Constant(1.0)`, one
    /// reading of the paper). Must be positive.
    Constant(f64),
}

impl MeasurementPrecision {
    /// The precision of a measurement with noise std `sigma`, or `None` if it would not be a
    /// finite positive number (σ ≤ 0 under `InverseVariance`, or a bad constant).
    pub fn precision(self, sigma: f64) -> Option<f64> {
        let p = match self {
            MeasurementPrecision::InverseVariance => 1.0 / (sigma * sigma),
            MeasurementPrecision::Constant(p) => p,
        };
        (p.is_finite() && p > 0.0).then_some(p)
    }

    /// `inverse-variance` or the number, as runs.csv and sweep labels write it.
    pub fn label(self) -> String {
        match self {
            MeasurementPrecision::InverseVariance => "inverse-variance".to_owned(),
            MeasurementPrecision::Constant(p) => p.to_string(),
        }
    }
}

impl Serialize for MeasurementPrecision {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            MeasurementPrecision::Constant(p) => s.serialize_f64(*p),
            MeasurementPrecision::InverseVariance => s.serialize_str("inverse-variance"),
        }
    }
}

impl<'de> Deserialize<'de> for MeasurementPrecision {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(NumberOrWord::<MeasurementPrecision>::new(
            "`measurement_precision`: a positive number or \"inverse-variance\"",
            |p| Some(MeasurementPrecision::Constant(p)),
            |w| (w == "inverse-variance").then_some(MeasurementPrecision::InverseVariance),
        ))
    }
}

impl std::str::FromStr for MeasurementPrecision {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "inverse-variance" {
            return Ok(MeasurementPrecision::InverseVariance);
        }
        match s.parse::<f64>() {
            Ok(p) if p.is_finite() && p > 0.0 => Ok(MeasurementPrecision::Constant(p)),
            _ => Err(format!(
                "expected `inverse-variance` or a positive number, got `{s}`"
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn models() {
        assert_eq!(
            MeasurementPrecision::InverseVariance.precision(0.5),
            Some(4.0)
        );
        assert_eq!(MeasurementPrecision::InverseVariance.precision(0.0), None);
        assert_eq!(
            MeasurementPrecision::Constant(1.0).precision(0.3),
            Some(1.0)
        );
        assert_eq!(MeasurementPrecision::Constant(0.0).precision(0.3), None);
    }
}
