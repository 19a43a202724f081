//! Mis-ordering calibration: which sensor noise σ makes noise mis-order a given fraction of
//! node pairs (the paper's Figure 2 and its table of σ per mis-ordering level).
//!
//! # Definition
//! For two nodes with true values `v_i`, `v_j` and a sensor with noise σ, a single reading of
//! each is distributed `N(v_i, σ²)` and `N(v_j, σ²)`. The pair's mis-ordering probability is
//! one of ([`MisorderDefinition`]):
//!
//! * [`BayesError`](MisorderDefinition::BayesError) (the default, as the paper describes it):
//!   the Bayes error of telling the two measurement distributions apart with equal priors.
//!   Two equal-variance Gaussians cross at the midpoint `(v_i + v_j)/2`, so the error of the
//!   optimal (midpoint) classifier is `Φ(−|v_i − v_j| / (2σ))`.
//! * [`ReadingSwap`](MisorderDefinition::ReadingSwap): the probability that one noisy reading
//!   of each node comes out in the wrong order. The difference of the readings is
//!   `N(v_i − v_j, 2σ²)`, so this is `Φ(−|v_i − v_j| / (σ√2))`.
//!
//! Both depend on σ only through `|Δ|/σ`, and `ReadingSwap(σ) = BayesError(σ·√2)`: for the same
//! level the swap definition needs √2 times the σ. Both are 0 at σ = 0 (for Δ ≠ 0), increase
//! strictly with σ and tend to ½ as σ → ∞.
//!
//! The calibration value at σ is the pair probability averaged over all `N(N−1)/2` unordered
//! node pairs of a field and over `M` Monte Carlo fields, each a fresh set of `N` Beta(α, β)
//! values (defaults: N = 40 nodes, α = β = 5, M = 2000). Only the values matter, not where
//! they sit on the map, so no graph is needed. The `M·N(N−1)/2` gaps `|Δ|` are drawn once at
//! construction; every evaluation of σ reuses them.
//!
//! # Inversion
//! [`Calibration::sigma_for`] finds σ for a level `p ∈ [0, ½)` by bisection accelerated with
//! Newton steps: each step keeps a bracket on which the (monotone) curve crosses `p` (the upper
//! end found by doubling), and a Newton step is only taken when it lands inside the bracket, so
//! convergence is as certain as plain bisection but needs a handful of evaluations instead of
//! ~40. A first solve on 1/16 of the draws gives the start for the solve on all of them. Level
//! 0 maps to σ = 0 exactly.

use std::f64::consts::{FRAC_1_SQRT_2, PI, SQRT_2};

use serde::{Deserialize, Serialize};
use swarmrank_agent::rng::SimRng;
use thiserror::Error;

use super::beta_field::draw_severities;
use super::error::FieldError;
use super::normal::{erfc, erfc_and_gauss};

/// The paper's mis-ordering levels: 0 %, 5 %, …, 45 %.
pub const PAPER_LEVELS: [f64; 10] = [0.0, 0.05, 0.10, 0.15, 0.20, 0.25, 0.30, 0.35, 0.40, 0.45];

/// Default number of Monte Carlo fields.
pub const DEFAULT_DRAWS: usize = 2000;

/// How one pair's mis-ordering probability is defined (see the module header).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MisorderDefinition {
    /// Bayes error of the two measurement distributions, equal priors: `Φ(−|Δ|/(2σ))`.
    #[default]
    BayesError,
    /// Probability that two single noisy readings come out swapped: `Φ(−|Δ|/(σ√2))`.
    ReadingSwap,
}

impl MisorderDefinition {
    /// `k` in `Φ(−|Δ|/(kσ))`.
    fn divisor(self) -> f64 {
        match self {
            MisorderDefinition::BayesError => 2.0,
            MisorderDefinition::ReadingSwap => SQRT_2,
        }
    }

    /// Mis-ordering probability of one pair whose true values differ by `delta`, at noise
    /// `sigma ≥ 0`. Identical values are indistinguishable at any σ (½); at σ = 0 distinct
    /// values are never mis-ordered (0).
    pub fn pair_probability(self, delta: f64, sigma: f64) -> f64 {
        let d = delta.abs();
        if d == 0.0 {
            0.5
        } else if sigma == 0.0 {
            0.0
        } else {
            // Φ(−t) = erfc(t/√2)/2 with t = d/(kσ).
            0.5 * erfc(d / (self.divisor() * sigma) * FRAC_1_SQRT_2)
        }
    }
}

/// Why a calibration could not be built or inverted.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CalibrationError {
    #[error("calibration needs at least 2 nodes to form a pair (got {0})")]
    TooFewNodes(usize),
    #[error("calibration needs at least one Monte Carlo draw")]
    NoDraws,
    #[error(transparent)]
    Field(#[from] FieldError),
    #[error("mis-ordering level must be in [0, 0.5) (got {0}); 0.5 is reached only as σ → ∞")]
    LevelOutOfRange(f64),
    #[error("mis-ordering level {0} needs a σ beyond 1e15; it is too close to 0.5 to resolve")]
    Unresolvable(f64),
}

/// Mis-ordering probability as a function of σ, estimated by Monte Carlo over Beta fields.
#[derive(Debug, Clone)]
pub struct Calibration {
    n_nodes: usize,
    alpha: f64,
    beta: f64,
    draws: usize,
    definition: MisorderDefinition,
    /// `|v_i − v_j|` for every pair of every draw, in draw order then (i, j) order.
    gaps: Vec<f64>,
}

impl Calibration {
    /// Draws `draws` fields of `n_nodes` Beta(α, β) values from `rng` (use the `Calibration`
    /// stream) and keeps their pairwise gaps.
    pub fn new(
        n_nodes: usize,
        alpha: f64,
        beta: f64,
        draws: usize,
        definition: MisorderDefinition,
        rng: &mut SimRng,
    ) -> Result<Self, CalibrationError> {
        if n_nodes < 2 {
            return Err(CalibrationError::TooFewNodes(n_nodes));
        }
        if draws == 0 {
            return Err(CalibrationError::NoDraws);
        }
        let pairs = n_nodes * (n_nodes - 1) / 2;
        let mut gaps = Vec::with_capacity(pairs * draws);
        for _ in 0..draws {
            let v = draw_severities(n_nodes, alpha, beta, rng)?;
            for i in 0..n_nodes {
                for j in (i + 1)..n_nodes {
                    gaps.push((v[i] - v[j]).abs());
                }
            }
        }
        Ok(Calibration {
            n_nodes,
            alpha,
            beta,
            draws,
            definition,
            gaps,
        })
    }

    /// The same Monte Carlo gaps read under another definition (no new draws), so both
    /// definitions can be compared on identical samples.
    pub fn with_definition(mut self, definition: MisorderDefinition) -> Self {
        self.definition = definition;
        self
    }

    pub fn definition(&self) -> MisorderDefinition {
        self.definition
    }
    pub fn n_nodes(&self) -> usize {
        self.n_nodes
    }
    pub fn draws(&self) -> usize {
        self.draws
    }
    pub fn shape(&self) -> (f64, f64) {
        (self.alpha, self.beta)
    }

    /// Mean mis-ordering probability at noise `sigma` (0 at σ = 0). NaN for a negative or NaN σ.
    pub fn misorder_at(&self, sigma: f64) -> f64 {
        self.value_and_slope(sigma).0
    }

    /// The mean and its derivative in σ. With `u = |Δ|/(kσ√2)` each term is `erfc(u)/2`, whose
    /// σ-derivative is `u·exp(−u²)/(σ√π)`.
    fn value_and_slope(&self, sigma: f64) -> (f64, f64) {
        mean_and_slope(&self.gaps, self.definition, sigma)
    }

    /// σ at which the mean mis-ordering probability equals `level`.
    ///
    /// Solved first on the gaps of the first 1/16 of the draws (independent draws, so a fair
    /// subsample) to get a start within Monte Carlo error of the answer, then polished on all
    /// gaps, where Newton from that start needs about three full evaluations.
    pub fn sigma_for(&self, level: f64) -> Result<f64, CalibrationError> {
        if !(0.0..0.5).contains(&level) {
            return Err(CalibrationError::LevelOutOfRange(level));
        }
        if level == 0.0 {
            return Ok(0.0);
        }
        let pairs = self.gaps.len() / self.draws;
        let subset = &self.gaps[..pairs * self.draws.div_ceil(16)];
        // Values lie in [0, 1], so σ = 1 is a natural start for the coarse solve (and the
        // fallback if the subsample cannot resolve a level very close to ½).
        let start = invert(subset, self.definition, level, 1.0).unwrap_or(1.0);
        invert(&self.gaps, self.definition, level, start)
    }

    /// `(level, σ)` for each level, in the given order.
    pub fn table(&self, levels: &[f64]) -> Result<Vec<(f64, f64)>, CalibrationError> {
        levels
            .iter()
            .map(|&p| self.sigma_for(p).map(|s| (p, s)))
            .collect()
    }

    /// `(σ, mis-ordering probability)` for each σ, in the given order.
    pub fn curve(&self, sigmas: &[f64]) -> Vec<(f64, f64)> {
        sigmas.iter().map(|&s| (s, self.misorder_at(s))).collect()
    }
}

/// Mean of `pair_probability` over `gaps` at `sigma > 0` and its σ-derivative; see
/// [`Calibration::misorder_at`] for σ = 0 and invalid σ.
fn mean_and_slope(gaps: &[f64], definition: MisorderDefinition, sigma: f64) -> (f64, f64) {
    if sigma.is_nan() || sigma < 0.0 {
        return (f64::NAN, f64::NAN);
    }
    if sigma == 0.0 {
        // Beta draws are continuous: a zero gap has probability 0, but count it as ½ to agree
        // with `pair_probability`.
        let ties = gaps.iter().filter(|&&d| d == 0.0).count();
        return (0.5 * ties as f64 / gaps.len() as f64, 0.0);
    }
    let scale = FRAC_1_SQRT_2 / (definition.divisor() * sigma);
    let (mut sum, mut slope) = (0.0, 0.0);
    for &d in gaps {
        let u = d * scale;
        let (e, g) = erfc_and_gauss(u);
        sum += e;
        slope += u * g;
    }
    let n = gaps.len() as f64;
    (0.5 * sum / n, slope / (sigma * PI.sqrt()) / n)
}

/// Solves `mean(σ) = level` for `level ∈ (0, ½)` from `start`, keeping a bracket `[lo, hi]`
/// (`hi` unbounded until a point above the level is seen, expanding by doubling). A Newton
/// step is taken only if it lands inside the bracket, else the bracket is bisected (or the
/// point doubled while unbounded), so it converges whenever plain bisection would.
///
/// Stops after a Newton step smaller than 1e-7·σ and returns the point it reached: Newton's
/// error after a step of relative size δ is O(δ²), so the result is good to ~1e-14, far below
/// the Monte Carlo error. (A tolerance on the residual alone might never be met: the mean over
/// millions of terms carries rounding noise.)
fn invert(
    gaps: &[f64],
    definition: MisorderDefinition,
    level: f64,
    start: f64,
) -> Result<f64, CalibrationError> {
    let (mut lo, mut hi) = (0.0_f64, f64::INFINITY);
    let mut x = start;
    for _ in 0..300 {
        let (f, slope) = mean_and_slope(gaps, definition, x);
        let r = f - level;
        if r == 0.0 {
            return Ok(x);
        }
        if r < 0.0 {
            lo = x;
        } else {
            hi = x;
        }
        let newton = x - r / slope;
        let next = if newton.is_finite() && newton > lo && newton < hi {
            newton
        } else if hi.is_finite() {
            0.5 * (lo + hi)
        } else {
            2.0 * x
        };
        if next > 1e15 {
            return Err(CalibrationError::Unresolvable(level));
        }
        if (next - x).abs() <= 1e-7 * x || (hi.is_finite() && hi - lo <= 1e-12 * hi) {
            return Ok(next);
        }
        x = next;
    }
    Ok(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarmrank_agent::rng::{Stream, rng_for};

    fn small(def: MisorderDefinition) -> Calibration {
        Calibration::new(10, 5.0, 5.0, 50, def, &mut rng_for(1, Stream::Calibration)).unwrap()
    }

    #[test]
    fn pair_probability_matches_both_formulas() {
        // Δ = 0.2, σ = 0.1: Bayes Φ(−1) and swap Φ(−√2).
        let b = MisorderDefinition::BayesError.pair_probability(0.2, 0.1);
        let s = MisorderDefinition::ReadingSwap.pair_probability(-0.2, 0.1);
        assert!((b - 0.158655254).abs() < 1e-9);
        assert!((s - 0.0786496035).abs() < 1e-9);
        assert_eq!(
            MisorderDefinition::BayesError.pair_probability(0.2, 0.0),
            0.0
        );
        assert_eq!(
            MisorderDefinition::BayesError.pair_probability(0.0, 0.3),
            0.5
        );
    }

    #[test]
    fn mean_equals_brute_force_average() {
        let c = small(MisorderDefinition::BayesError);
        let sigma = 0.07;
        let brute: f64 = c
            .gaps
            .iter()
            .map(|&d| MisorderDefinition::BayesError.pair_probability(d, sigma))
            .sum::<f64>()
            / c.gaps.len() as f64;
        assert!((c.misorder_at(sigma) - brute).abs() < 1e-14);
        assert_eq!(c.gaps.len(), 50 * 45);
    }

    #[test]
    fn slope_matches_finite_difference() {
        let c = small(MisorderDefinition::ReadingSwap);
        let (s, h) = (0.05, 1e-6);
        let fd = (c.misorder_at(s + h) - c.misorder_at(s - h)) / (2.0 * h);
        let (_, slope) = c.value_and_slope(s);
        assert!((fd - slope).abs() < 1e-6 * slope, "fd {fd} vs {slope}");
    }

    #[test]
    fn invalid_inputs_are_refused() {
        let mut rng = rng_for(0, Stream::Calibration);
        let def = MisorderDefinition::default();
        assert_eq!(
            Calibration::new(1, 5.0, 5.0, 10, def, &mut rng).err(),
            Some(CalibrationError::TooFewNodes(1))
        );
        assert_eq!(
            Calibration::new(5, 5.0, 5.0, 0, def, &mut rng).err(),
            Some(CalibrationError::NoDraws)
        );
        assert!(matches!(
            Calibration::new(5, -1.0, 5.0, 3, def, &mut rng),
            Err(CalibrationError::Field(FieldError::BadShape { .. }))
        ));
        let c = small(def);
        assert!(c.sigma_for(0.5).is_err());
        assert!(c.sigma_for(-0.01).is_err());
        assert!(c.sigma_for(f64::NAN).is_err());
        assert!(c.misorder_at(-1.0).is_nan());
    }
}
