//! How a measurement's noise becomes the precision `p` of its unary factor.
//!
//! GBP itself never sees a sigma: it receives per-node sufficient statistics
//! `(P_i, S_i) = (Σ p_k, Σ p_k z_k)`. Which `p` a measurement gets is the caller's modelling
//! choice, and it changes the balance between data and the smoothness prior completely
//! (docs/model.md §8): with `p = 1/σ²` and σ in 0.05–0.3, one measurement outweighs a 10 m edge at
//! κ = 1 by a factor 100–4000; with `p = 1` the smoothing is far stronger.

use serde::{Deserialize, Serialize};

/// The measurement precision model.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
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
