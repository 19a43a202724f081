//! Where each robot believes it is: the true position plus a localisation error (#11, the
//! paper's stated future work).
//!
//! A robot drives to a node by its own pose estimate, so it stops where it *believes* the
//! node is: its believed position is the node's, its true position is `p_node − e`, and the
//! world reads the field there. The error `e` of each robot is a 2-D Gaussian AR(1) in steps,
//! stationary with per-axis std `sigma_m`:
//! `e_t = ρ e_{t−1} + √(1 − ρ²) σ ξ_t`, `ρ = exp(−1 / tau_steps)` (a localiser's error drifts
//! slowly; readings a few steps apart share most of it, a revisit hundreds of steps later
//! does not). The robot is told the variance `sigma_m²` with each reading, as AMCL's
//! covariance would tell a rover.
//!
//! Randomness: robot `a`'s error draws from its own `Stream::PoseError { agent: a }`, two
//! standard normals at placement and two per step whether or not the robot moves (a killed
//! robot's error drifts on), so neither the team, faults nor `sigma_m` shift any other stream;
//! with `sigma_m = 0` nothing is drawn and the error is exactly 0.

use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use swarmrank_agent::rng::{SimRng, Stream, rng_for};

/// The pose-error model of a run (the `[pose]` table of a run file).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseErrorParams {
    /// Per-axis standard deviation of the error, metres (0: robots know where they are).
    pub sigma_m: f64,
    /// Correlation time of the error, steps.
    pub tau_steps: f64,
}

impl Default for PoseErrorParams {
    fn default() -> Self {
        PoseErrorParams {
            sigma_m: 0.0,
            tau_steps: DEFAULT_TAU_STEPS,
        }
    }
}

/// About the steps a robot takes to cross a few cells: the error of consecutive readings
/// along a corridor is shared, that of a revisit is not.
pub const DEFAULT_TAU_STEPS: f64 = 20.0;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseErrorError {
    #[error("`pose.sigma_m` must be a finite number of metres ≥ 0, got {0}")]
    BadSigma(f64),
    #[error("`pose.tau_steps` must be a finite number of steps > 0, got {0}")]
    BadTau(f64),
}

impl PoseErrorParams {
    pub fn validate(&self) -> Result<(), PoseErrorError> {
        if !(self.sigma_m.is_finite() && self.sigma_m >= 0.0) {
            return Err(PoseErrorError::BadSigma(self.sigma_m));
        }
        if !(self.tau_steps.is_finite() && self.tau_steps > 0.0) {
            return Err(PoseErrorError::BadTau(self.tau_steps));
        }
        Ok(())
    }

    pub fn is_default(&self) -> bool {
        *self == PoseErrorParams::default()
    }

    /// The per-axis variance robots are told with each reading (m²).
    pub fn variance(&self) -> f64 {
        self.sigma_m * self.sigma_m
    }
}

/// Every robot's current pose error.
#[derive(Debug, Clone)]
pub struct PoseErrors {
    params: PoseErrorParams,
    rho: f64,
    errors: Vec<[f64; 2]>,
    rngs: Vec<SimRng>,
}

impl PoseErrors {
    /// Stationary errors for `agents` robots of run `seed`.
    pub fn new(params: PoseErrorParams, seed: u64, agents: usize) -> Result<Self, PoseErrorError> {
        params.validate()?;
        let mut p = PoseErrors {
            params,
            rho: (-1.0 / params.tau_steps).exp(),
            errors: vec![[0.0; 2]; agents],
            rngs: (0..agents)
                .map(|a| rng_for(seed, Stream::PoseError { agent: a as u32 }))
                .collect(),
        };
        if p.active() {
            for a in 0..agents {
                let [x, y] = p.draw(a);
                p.errors[a] = [params.sigma_m * x, params.sigma_m * y];
            }
        }
        Ok(p)
    }

    pub fn params(&self) -> PoseErrorParams {
        self.params
    }

    fn active(&self) -> bool {
        self.params.sigma_m > 0.0
    }

    fn draw(&mut self, agent: usize) -> [f64; 2] {
        let rng = &mut self.rngs[agent];
        [StandardNormal.sample(rng), StandardNormal.sample(rng)]
    }

    /// One step of every robot's error.
    pub fn step(&mut self) {
        if !self.active() {
            return;
        }
        let innovation = self.params.sigma_m * (1.0 - self.rho * self.rho).sqrt();
        for a in 0..self.errors.len() {
            let [x, y] = self.draw(a);
            let e = &mut self.errors[a];
            e[0] = self.rho * e[0] + innovation * x;
            e[1] = self.rho * e[1] + innovation * y;
        }
    }

    /// Robot `agent`'s error `e` (believed minus true position), metres.
    pub fn error(&self, agent: usize) -> [f64; 2] {
        self.errors.get(agent).copied().unwrap_or([0.0; 2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_sigma_is_exactly_zero_and_draws_nothing() {
        let mut p = PoseErrors::new(PoseErrorParams::default(), 3, 4).unwrap();
        p.step();
        assert_eq!(p.error(2), [0.0, 0.0]);
        let mut untouched = rng_for(3, Stream::PoseError { agent: 0 });
        let a: f64 = StandardNormal.sample(&mut p.rngs[0]);
        let b: f64 = StandardNormal.sample(&mut untouched);
        assert_eq!(a, b);
    }

    #[test]
    fn the_error_has_the_configured_spread_and_correlation() {
        let params = PoseErrorParams {
            sigma_m: 0.5,
            tau_steps: 10.0,
        };
        let mut p = PoseErrors::new(params, 1, 1).unwrap();
        let (mut ss, mut lag, mut prev, mut n) = (0.0, 0.0, p.error(0)[0], 0.0);
        for _ in 0..200_000 {
            p.step();
            let x = p.error(0)[0];
            ss += x * x;
            lag += x * prev;
            prev = x;
            n += 1.0;
        }
        let sd = (ss / n).sqrt();
        let corr = lag / ss;
        assert!((sd - 0.5).abs() < 0.02, "sd {sd}");
        assert!(
            (corr - (-0.1f64).exp()).abs() < 0.01,
            "lag-1 correlation {corr}"
        );
    }

    #[test]
    fn bad_parameters_are_refused() {
        let bad = PoseErrorParams {
            sigma_m: -1.0,
            tau_steps: 1.0,
        };
        assert!(PoseErrors::new(bad, 1, 1).is_err());
        let bad = PoseErrorParams {
            sigma_m: 1.0,
            tau_steps: 0.0,
        };
        assert!(bad.validate().is_err());
    }
}
