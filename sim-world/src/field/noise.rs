//! The sensor model: a reading is the true value plus zero-mean Gaussian noise,
//! `measurement = value + N(0, σ²)`, with σ = 0 giving exact readings.
//!
//! Readings are not clamped to the field's range: the paper adds plain Gaussian noise, and the
//! estimators (Gaussian belief propagation) assume exactly that likelihood; clamping would bias
//! the readings of nodes near 0 or 1 and break the Gaussian model.
//!
//! Every call draws exactly one standard normal `z` and returns `value + σ·z`, including when
//! σ = 0. So the `SensorNoise` stream advances identically at every noise level and runs that
//! differ only in σ use common random numbers (the same `z` sequence, scaled).

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::error::FieldError;

/// Additive Gaussian sensor noise with standard deviation `sigma`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GaussianSensor {
    sigma: f64,
}

impl GaussianSensor {
    /// A sensor with noise standard deviation `sigma` (must be finite and ≥ 0).
    pub fn new(sigma: f64) -> Result<Self, FieldError> {
        if sigma.is_finite() && sigma >= 0.0 {
            Ok(GaussianSensor { sigma })
        } else {
            Err(FieldError::BadSigma(sigma))
        }
    }

    /// A noiseless sensor.
    pub fn exact() -> Self {
        GaussianSensor { sigma: 0.0 }
    }

    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// One noisy reading of `value`. Draws exactly one standard normal from `rng`.
    pub fn measure<R: Rng + ?Sized>(&self, value: f64, rng: &mut R) -> f64 {
        value + self.noise(rng)
    }

    /// The noise of one reading, `σ·z` (what [`GaussianSensor::measure`] adds), so a faulty
    /// sensor can scale or replace it after the same single draw.
    pub fn noise<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        let z: f64 = StandardNormal.sample(rng);
        self.sigma * z
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarmrank_agent::rng::{Stream, rng_for};

    #[test]
    fn zero_sigma_is_exact_but_still_advances_the_stream() {
        let s = GaussianSensor::exact();
        let mut a = rng_for(4, Stream::SensorNoise);
        let mut b = rng_for(4, Stream::SensorNoise);
        assert_eq!(s.measure(0.37, &mut a), 0.37);
        let noisy = GaussianSensor::new(0.1).unwrap();
        noisy.measure(0.0, &mut b);
        // Both streams consumed one normal: the next draws agree.
        assert_eq!(noisy.measure(0.0, &mut a), noisy.measure(0.0, &mut b));
    }

    #[test]
    fn invalid_sigma_is_refused() {
        assert_eq!(GaussianSensor::new(-0.1), Err(FieldError::BadSigma(-0.1)));
        assert!(GaussianSensor::new(f64::INFINITY).is_err());
        assert!(GaussianSensor::new(f64::NAN).is_err());
    }
}
