//! The value an estimator reports for one node: either nothing is known, or a mean with a
//! variance.
//!
//! A node with no information (zero precision) is [`Estimate::Unknown`]. It is never encoded
//! as NaN and never as a silent `0.0`, so a consumer cannot mistake "no data" for "severity
//! zero"; metrics and consensus checks must decide explicitly what to do with it.

use serde::{Deserialize, Serialize};

/// One node's estimate of the signal level.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub enum Estimate {
    /// No information reaches this node (zero precision).
    #[default]
    Unknown,
    /// Mean and variance of the node's marginal belief, in severity units (squared for `var`).
    Known { mean: f64, var: f64 },
}

impl Estimate {
    /// From canonical (information) form: mean = eta / lambda, var = 1 / lambda.
    ///
    /// `lambda <= 0` (or a non-finite result, which only a degenerate input can produce)
    /// gives [`Estimate::Unknown`]; this is the single place where the division happens, so no
    /// caller can divide by a zero precision by accident.
    pub fn from_information(eta: f64, lambda: f64) -> Self {
        if lambda > 0.0 {
            let mean = eta / lambda;
            let var = 1.0 / lambda;
            if mean.is_finite() && var.is_finite() {
                return Estimate::Known { mean, var };
            }
        }
        Estimate::Unknown
    }

    pub fn is_known(&self) -> bool {
        matches!(self, Estimate::Known { .. })
    }

    pub fn mean(&self) -> Option<f64> {
        match *self {
            Estimate::Known { mean, .. } => Some(mean),
            Estimate::Unknown => None,
        }
    }

    pub fn var(&self) -> Option<f64> {
        match *self {
            Estimate::Known { var, .. } => Some(var),
            Estimate::Unknown => None,
        }
    }

    /// Standard deviation, `sqrt(var)`.
    pub fn std(&self) -> Option<f64> {
        self.var().map(f64::sqrt)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_precision_is_unknown() {
        assert_eq!(Estimate::from_information(0.0, 0.0), Estimate::Unknown);
        assert_eq!(Estimate::from_information(1.0, -1e-17), Estimate::Unknown);
        assert_eq!(Estimate::from_information(1e300, 1e-300), Estimate::Unknown);
        let e = Estimate::from_information(8.0, 10.0);
        assert_eq!(
            e,
            Estimate::Known {
                mean: 0.8,
                var: 0.1
            }
        );
        assert_eq!(e.mean(), Some(0.8));
        assert!(Estimate::Unknown.mean().is_none());
    }
}
