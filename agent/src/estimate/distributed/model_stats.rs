//! The statistics of the decentralised EM for κ, computed where the factors live, and the
//! step that turns the swarm's sums into the next model (docs/model.md, "Learning without
//! anyone holding all the data").
//!
//! The type-II ML κ of the replica ([`crate::estimate::evidence`]) is the root of
//! `(N − c) / κ = Σ_edges b_ij E[(x_i − x_j)²]` (the stationarity condition of the evidence;
//! `b_ij` the edge model's base weight `1/d_ij` or 1, the expectation under the posterior at
//! κ). Every term of the right-hand sum belongs to the robot holding that edge factor: the
//! factor's belief (the factor with its two incoming variable → factor messages) is the 2×2
//! Gaussian of `(x_i, x_j)`, so
//! `E[(x_i − x_j)²] = (μ_i − μ_j)² + Σ_ii + Σ_jj − 2Σ_ij` needs nothing from anyone else. It
//! is exact on a tree and GBP's Bethe approximation on a loopy graph (marginal covariances
//! over-confident, means exact). `N − c` counts the nodes of every component with a measured
//! node less one per such component: each owner reports which components it has measured
//! nodes in (a bit mask), and the sizes come from the map.
//!
//! The noise scales are the replica's (within-row scatter, [`crate::estimate::model_fit`]),
//! from every robot's own `(Σ p (z − z̄)², Σ (n − 1))`.

use super::local::LocalGraph;
use crate::estimate::model_fit::noise_scales;

/// Components a learned model can tell apart in its mask (an f64 holds 52 bits exactly).
pub const MAX_COMPONENTS: usize = 52;
/// A run of epochs ends when κ moves less than this (relative) in one step.
pub const KAPPA_TOL: f64 = 1e-4;
/// ... or after this many epochs (the clamp on a slow or noisy iteration).
pub const MAX_EPOCHS_PER_RUN: u32 = 30;
/// κ moves at most this factor either way in one epoch: the clamp that keeps a handful of
/// readings from sending κ to 0 or ∞ (the replica's bracket around its variogram estimate).
pub const MAX_STEP_FACTOR: f64 = 100.0;

/// The model of one epoch, as every record of that epoch carries it, and the memory of the
/// iteration that produced it (a secant on `ln κ`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochModel {
    pub kappa: f64,
    /// The team's noise scale `s²`.
    pub noise: f64,
    /// `ln κ` and the EM step `h` of the previous epoch (meaningful when `iter > 0`).
    pub t_prev: f64,
    pub h_prev: f64,
    /// Epochs of the current run so far.
    pub iter: u32,
    /// The run has ended: κ stays until some robot's data grow.
    pub settled: bool,
}

impl EpochModel {
    /// Epoch 0: the configured κ, noise scale 1, no run under way.
    pub fn initial(kappa: f64) -> EpochModel {
        EpochModel {
            kappa,
            noise: 1.0,
            t_prev: kappa.ln(),
            h_prev: 0.0,
            iter: 0,
            settled: true,
        }
    }
}

/// One robot's statistics for one epoch.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OwnerStats {
    /// `Σ b_ij E[(x_i − x_j)²]` over the edge factors it holds.
    pub q: f64,
    /// Components holding a measured node it owns (bit per component).
    pub mask: u64,
    /// Its own within-row scatter and degrees of freedom.
    pub ss: f64,
    pub dof: f64,
    /// Readings it took, and readings held at the nodes it owns.
    pub own: u64,
    pub held: u64,
}

/// `E[(x_a − x_b)²]` under the belief of an edge factor of precision `w` with incoming
/// messages `from_a`, `from_b` (`[η, Λ]`), or `None` when neither end is informed.
pub fn edge_expectation(w: f64, from_a: [f64; 2], from_b: [f64; 2]) -> Option<f64> {
    let (la, lb) = (from_a[1], from_b[1]);
    let det = (w + la) * (w + lb) - w * w;
    if !(la + lb > 0.0 && det > 0.0) {
        return None;
    }
    let mu_a = ((w + lb) * from_a[0] + w * from_b[0]) / det;
    let mu_b = (w * from_a[0] + (w + la) * from_b[0]) / det;
    let e = (mu_a - mu_b).powi(2) + (la + lb) / det;
    e.is_finite().then_some(e)
}

/// The edge and node part of a robot's statistics from its patch: `base` the edge model's
/// base weights by graph edge id, `label` every node's component, `known` the components this
/// robot knows to hold a measured node (the last switch's records; its own are added here).
///
/// An edge factor neither of whose incoming messages is informed yet still has a proper
/// belief of the increment `x_i − x_j`: the factor's own, variance `1/w`, mean 0 (the limit of
/// [`edge_expectation`] as both messages vanish). In a component that holds a measured node
/// the M-step counts both its nodes in `N − c`, so its edge must count in `Q` too: left out,
/// as it was, every edge GBP had not reached (a patch out of radio range of the data) took
/// `1/κ` from `Q` and nothing from `N − c`, so `κ Q` stayed below `N − c` at every κ and EM
/// had no fixed point (κ grew by the step clamp each epoch until the solve failed). In a
/// component without a measured node the edge counts in neither.
pub(super) fn patch_stats(
    local: &LocalGraph,
    base: &[f64],
    label: &[usize],
    known: u64,
) -> OwnerStats {
    let mut s = OwnerStats::default();
    for v in &local.vars {
        let readings: u64 = v.rows.iter().map(|r| u64::from(r.count)).sum();
        if readings > 0 {
            s.mask |= 1u64 << label[v.node as usize];
        }
        s.held += readings;
    }
    let informed = known | s.mask;
    for e in local.edges.iter().filter(|e| e.factor_here) {
        let b = base[e.edge as usize];
        match edge_expectation(e.w, e.from_end[0], e.from_end[1]) {
            Some(x) => s.q += b * x,
            None if informed & (1u64 << label[e.ends[0] as usize]) != 0 && e.w > 0.0 => {
                s.q += b / e.w;
            }
            None => {}
        }
    }
    s
}

/// The model of the next epoch from this epoch's model and every robot's statistics (robot
/// id order, so every robot computes the same bits), and every robot's noise scale.
/// `sizes[c]` is component `c`'s node count.
pub fn next_model(m: &EpochModel, stats: &[OwnerStats], sizes: &[usize]) -> (EpochModel, Vec<f64>) {
    let scatter: Vec<(f64, f64)> = stats.iter().map(|s| (s.ss, s.dof)).collect();
    let (noise, scales) = noise_scales(&scatter);
    let mask = stats.iter().fold(0u64, |m, s| m | s.mask);
    let informed: usize = (0..sizes.len().min(MAX_COMPONENTS))
        .filter(|&c| mask & (1u64 << c) != 0)
        .map(|c| sizes[c] - 1)
        .sum();
    let q: f64 = stats.iter().map(|s| s.q).sum();
    let t = m.kappa.ln();
    // A settled model starts a new run: no secant memory across a pause.
    let iter = if m.settled { 0 } else { m.iter };
    if informed == 0 || !(q > 0.0 && q.is_finite()) {
        let next = EpochModel {
            noise,
            t_prev: t,
            h_prev: 0.0,
            iter: iter + 1,
            settled: true,
            ..*m
        };
        return (next, scales);
    }
    // EM: κ' = (N − c) / Q(κ), in ln κ a step of h; a secant on h(t) = 0 where the last two
    // epochs allow it (EM is a contraction there, slope in (−1, 0)).
    let h = (informed as f64).ln() - q.ln() - t;
    let slope = (h - m.h_prev) / (t - m.t_prev);
    let secant = iter > 0 && (t - m.t_prev).abs() > 1e-12 && slope < -1e-3 && slope > -50.0;
    let max = MAX_STEP_FACTOR.ln();
    let step = if secant { -h / slope } else { h }.clamp(-max, max);
    let iter = iter + 1;
    let next = EpochModel {
        kappa: (t + step).exp(),
        noise,
        t_prev: t,
        h_prev: h,
        iter,
        settled: step.abs() < KAPPA_TOL || iter >= MAX_EPOCHS_PER_RUN,
    };
    (next, scales)
}

#[cfg(test)]
mod tests {
    use super::super::local::{EdgeState, UnaryRow, Variable};
    use super::*;

    #[test]
    fn an_edge_with_one_side_uninformed_has_the_prior_variance() {
        // Messages from a only: x_b − x_a is the prior increment, variance 1/w; means equal.
        let e = edge_expectation(4.0, [2.0, 1.0], [0.0, 0.0]).unwrap();
        assert!((e - 0.25).abs() < 1e-15, "{e}");
        assert_eq!(edge_expectation(4.0, [0.0, 0.0], [0.0, 0.0]), None);
    }

    #[test]
    fn the_edge_expectation_is_the_two_by_two_inverse() {
        let (w, a, b) = (3.0, [1.0, 2.0], [-0.5, 5.0]);
        // A = [[5, −3], [−3, 8]], det 31, Σ = [[8, 3], [3, 5]] / 31.
        let mu_a: f64 = (8.0 * 1.0 + 3.0 * -0.5) / 31.0;
        let mu_b = (3.0 * 1.0 + 5.0 * -0.5) / 31.0;
        let want = (mu_a - mu_b).powi(2) + (8.0 + 5.0 - 6.0) / 31.0;
        assert!((edge_expectation(w, a, b).unwrap() - want).abs() < 1e-15);
    }

    #[test]
    fn the_em_step_is_n_minus_c_over_q_and_a_pause_keeps_kappa() {
        let stats = |q| OwnerStats {
            q,
            mask: 1,
            ..OwnerStats::default()
        };
        let m = EpochModel {
            settled: false,
            ..EpochModel::initial(2.0)
        };
        let (next, scales) = next_model(&m, &[stats(1.0), stats(3.0)], &[9]);
        assert!(
            (next.kappa - 2.0).abs() < 1e-12,
            "κ = 8 / 4 = {}",
            next.kappa
        );
        assert!(next.settled, "a step of 0 ends the run");
        assert_eq!(scales, vec![1.0, 1.0]);
        let (none, _) = next_model(&m, &[OwnerStats::default()], &[9]);
        assert_eq!((none.kappa, none.settled), (2.0, true));
        // A big step is clamped to a factor of 100.
        let (far, _) = next_model(&m, &[stats(1e-9)], &[9]);
        assert!((far.kappa - 200.0).abs() < 1e-9, "{}", far.kappa);
    }

    fn edge(edge: u32, ends: [u32; 2], w: f64, from_end: [[f64; 2]; 2]) -> EdgeState {
        EdgeState {
            edge,
            w,
            ends,
            factor_here: true,
            end_here: [true, true],
            to_end: [[0.0; 2]; 2],
            from_end,
            to_stamp: [None, None],
            from_stamp: [None, None],
        }
    }

    #[test]
    fn edges_gbp_has_not_reached_count_in_q_where_their_component_has_data() {
        // Path 0 – 1 – 2 (node 0 measured) and an unmeasured component 3 – 4, κ = 10, base
        // weights 1. GBP has reached edge (0, 1) from node 0 only, nothing else yet: the patch
        // of a robot out of radio range of the data. Under the prior alone each increment of a
        // tree has variance 1/κ, so the M-step must be neutral (κ Q = N − c = 2). Without the
        // unreached edge κ Q was 1 < 2 at every κ: EM had no fixed point and κ diverged.
        let kappa = 10.0;
        let mut local = LocalGraph::empty();
        local.vars.push(Variable {
            node: 0,
            rows: vec![UnaryRow {
                robot: 0,
                count: 1,
                prec: 100.0,
                sum: 30.0,
            }],
            weights: vec![1.0],
            incident: Vec::new(),
            belief: [0.0; 2],
        });
        local.edges = vec![
            edge(0, [0, 1], kappa, [[30.0, 100.0], [0.0; 2]]),
            edge(1, [1, 2], kappa, [[0.0; 2]; 2]),
            edge(2, [3, 4], kappa, [[0.0; 2]; 2]),
        ];
        let (base, label) = ([1.0; 3], [0, 0, 0, 1, 1]);
        let s = patch_stats(&local, &base, &label, 0);
        assert_eq!(s.mask, 0b01);
        assert!((s.q - 2.0 / kappa).abs() < 1e-15, "Q = {}", s.q);
        let m = EpochModel {
            settled: false,
            ..EpochModel::initial(kappa)
        };
        let (next, _) = next_model(&m, &[s], &[3, 2]);
        assert!((next.kappa - kappa).abs() < 1e-12, "κ' = {}", next.kappa);
        // A component another robot's last record showed measured counts here too.
        let known = patch_stats(&local, &base, &label, 0b10);
        assert!((known.q - 3.0 / kappa).abs() < 1e-15, "Q = {}", known.q);
    }
}
