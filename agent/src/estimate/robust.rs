//! Robust measurement factors by reweighting (docs/model.md §14): Huber and dynamic covariance
//! scaling (DCS, Agarwal et al., ICRA 2013).
//!
//! A factor with residual `r` and standard error `se` has `χ = |r| / se`; its precision is
//! multiplied by a weight `w(χ) ∈ (0, 1]` recomputed from the current solution between GBP
//! sweeps (iteratively reweighted least squares). The unit reweighted here is one replica
//! row, the aggregate of one robot's readings at one node, tested against its cavity (see
//! [`super::model_fit::ModelFit::reweight_node`]). That is what a stuck or biased robot
//! corrupts; single outliers inside a row only move its mean.
//!
//! Both kernels are exactly the plain factor (weight 1.0, bit for bit) while `χ` stays at or
//! below the threshold `k`, so robust GBP equals plain GBP on data without outliers.

use serde::{Deserialize, Serialize};

/// The kernel applied to measurement rows.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub enum RobustKernel {
    /// Plain Gaussian factors.
    #[default]
    None,
    /// Huber: `w = 1` for `χ ≤ k`, else `k / χ` (influence bounded, never zero).
    Huber { k: f64 },
    /// DCS with `Φ = k²`: `s = min(1, 2Φ / (Φ + χ²))`, `w = s²` (influence falls to zero far
    /// out). Its weight is 1 exactly while `χ ≤ k`, like Huber's.
    Dcs { k: f64 },
}

/// Huber's classical threshold (95 % efficiency under Gaussian noise).
pub const DEFAULT_THRESHOLD: f64 = 1.345;

impl RobustKernel {
    pub fn is_none(self) -> bool {
        self == RobustKernel::None
    }

    /// The threshold `k`, if any.
    pub fn threshold(self) -> Option<f64> {
        match self {
            RobustKernel::None => None,
            RobustKernel::Huber { k } | RobustKernel::Dcs { k } => Some(k),
        }
    }

    /// Whether the threshold is a finite positive number.
    pub fn is_valid(self) -> bool {
        self.threshold().is_none_or(|k| k.is_finite() && k > 0.0)
    }

    /// The weight of a factor with normalised residual `chi ≥ 0` (1 for a non-finite `chi`:
    /// no evidence against the factor can be read from it).
    pub fn weight(self, chi: f64) -> f64 {
        if !chi.is_finite() {
            return 1.0;
        }
        match self {
            RobustKernel::None => 1.0,
            RobustKernel::Huber { k } => {
                if chi <= k {
                    1.0
                } else {
                    k / chi
                }
            }
            RobustKernel::Dcs { k } => {
                let phi = k * k;
                let chi2 = chi * chi;
                if chi2 <= phi {
                    1.0
                } else {
                    let s = (2.0 * phi / (phi + chi2)).min(1.0);
                    s * s
                }
            }
        }
    }
}

/// One measurement row at a node as the kernel judges it: its mean `S / P` (`None`: no
/// readings), its robot's reliability, its pose factor and noise scale, and its raw sums.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct RowTerms {
    pub mean: Option<f64>,
    pub rel: f64,
    pub pose: f64,
    pub scale: f64,
    pub sum: f64,
    pub prec: f64,
}

/// Re-weights the rows at one node (`weights[k]` is row `k`'s, in and out) against their
/// cavities: the messages flowing in (`inflow`, `(η, Λ)`) plus the other rows at the weights
/// the node had on entry. `χ = |z̄ − m_cav| / √(1/p + v_cav)`; a cavity without information
/// leaves the row's weight alone. The one rule of both fusion modes (the replica's rows,
/// [`super::model_fit::ModelFit::reweight_node`], and an owner's in mode `gbp`).
pub(crate) fn reweight_rows(
    kernel: RobustKernel,
    inflow: (f64, f64),
    rows: &[RowTerms],
    weights: &mut [f64],
) {
    let (mut eta, mut lam) = inflow;
    for (r, w) in rows.iter().zip(weights.iter()) {
        let f = r.rel * *w;
        eta += f * r.pose * r.sum / r.scale;
        lam += f * r.pose * r.prec / r.scale;
    }
    for (r, w) in rows.iter().zip(weights.iter_mut()) {
        let Some(z) = r.mean else {
            continue;
        };
        let (p, f) = (r.pose * r.prec / r.scale, r.rel * *w);
        let (ce, cl) = (eta - f * r.pose * r.sum / r.scale, lam - f * p);
        if cl.partial_cmp(&(1e-12 * p)) != Some(std::cmp::Ordering::Greater) {
            continue;
        }
        let chi = (z - ce / cl).abs() / (1.0 / p + 1.0 / cl).sqrt();
        *w = kernel.weight(chi);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_are_one_inside_the_threshold_and_fall_outside() {
        for kernel in [
            RobustKernel::Huber { k: 1.345 },
            RobustKernel::Dcs { k: 1.345 },
        ] {
            for chi in [0.0, 0.5, 1.0, 1.345] {
                assert_eq!(kernel.weight(chi), 1.0, "{kernel:?} at {chi}");
            }
            let (w2, w10) = (kernel.weight(2.0), kernel.weight(10.0));
            assert!(w2 < 1.0 && w10 < w2 && w10 > 0.0, "{kernel:?}: {w2} {w10}");
        }
        assert_eq!(RobustKernel::Huber { k: 1.0 }.weight(4.0), 0.25);
        // DCS at Φ = 1, χ = 2: s = 2 / 5, w = 0.16.
        assert!((RobustKernel::Dcs { k: 1.0 }.weight(2.0) - 0.16).abs() < 1e-15);
        assert_eq!(RobustKernel::None.weight(100.0), 1.0);
        assert!(!RobustKernel::Huber { k: 0.0 }.is_valid());
    }
}
