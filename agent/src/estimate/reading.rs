//! One sensor reading as the robot attributes it: the value, and how sure the robot was of
//! where it stood when it took it.
//!
//! The robot attributes every reading to the node it believes it is at. Its localiser's
//! uncertainty (a simulated pose error, or AMCL's `PoseWithCovarianceStamped` on a rover)
//! comes along as one per-axis variance in m², so a pose-aware model can widen the reading's
//! variance where the field changes fast (see the model fit). 0 means "exactly on the node":
//! the paper's setting, in which the reading is what it always was.

use serde::{Deserialize, Serialize};

/// The largest magnitude a recorded reading may have. A severity lies in [0, 1] and an RSSI
/// within about ±130 dBm; the estimators keep sums of squared readings, which overflow to
/// infinity from about 1e154, and GBP's messages lose every digit of an ordinary field next to
/// huge values long before that (readings of ±1e200 gave estimates of 1e202 while the exact
/// solve said 0). A reading beyond this bound is a unit or file mistake, refused where it is read.
pub const MAX_READING_MAGNITUDE: f64 = 1e9;

/// Whether `v` can be a reading: finite and within [`MAX_READING_MAGNITUDE`].
pub fn plausible_reading(v: f64) -> bool {
    v.is_finite() && v.abs() <= MAX_READING_MAGNITUDE
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Reading {
    pub value: f64,
    /// Per-axis variance of the robot's believed position (m²): the mean of the x and y
    /// variances of its pose covariance.
    pub pose_var: f64,
}

impl Reading {
    /// A reading taken where the robot knew its position.
    pub fn exact(value: f64) -> Reading {
        Reading {
            value,
            pose_var: 0.0,
        }
    }

    /// The per-axis variance of a 2-D pose covariance `[[xx, xy], [xy, yy]]`: `(xx + yy) / 2`,
    /// the variance along a direction the caller does not know (the field's gradient).
    /// `None` unless both are finite and non-negative.
    pub fn per_axis_variance(xx: f64, yy: f64) -> Option<f64> {
        (xx.is_finite() && yy.is_finite() && xx >= 0.0 && yy >= 0.0).then_some(0.5 * (xx + yy))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn readings_beyond_the_bound_are_implausible() {
        assert!(plausible_reading(-95.0) && plausible_reading(1e9) && plausible_reading(-1e9));
        assert!(!plausible_reading(1.000_000_1e9) && !plausible_reading(-1e200));
        assert!(!plausible_reading(f64::NAN) && !plausible_reading(f64::INFINITY));
    }

    #[test]
    fn per_axis_variance_is_the_mean_of_the_diagonal() {
        assert_eq!(Reading::per_axis_variance(0.25, 0.75), Some(0.5));
        assert_eq!(Reading::per_axis_variance(f64::NAN, 0.1), None);
        assert_eq!(Reading::per_axis_variance(-1.0, 0.1), None);
        assert_eq!(Reading::exact(0.3).pose_var, 0.0);
    }
}
