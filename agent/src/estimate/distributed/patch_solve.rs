//! The exact solve of one robot's patch given its boundary messages: what an owner does with
//! a message instead of a few GBP sweeps (docs/model.md §10 (c)).
//!
//! A patch is the robot's owned variables, the edges between them (internal, exact couplings
//! here) and, on every cut edge, one incoming factor → variable message, a unary term on the
//! owned end. Given those, the patch posterior is the Gaussian with precision
//! `Σ unaries + Σ incoming Λ + L_internal` and information `Σ sums + Σ incoming η`: one small
//! sparse system per connected piece of the patch, factored banded in RCM order
//! ([`crate::estimate::banded`]) for the means and the marginal variances (the diagonal of
//! the inverse). The belief of an owned node is that exact patch marginal, and the message it
//! sends along a cut edge is the cavity: the marginal less that edge's incoming message
//! (exact, since the message enters as a unary on that node only).
//!
//! **Why the fixed point is still the exact solve of everyone's measurements.** At a fixed
//! point, on a cut edge `e = (a, b)` the pairwise belief `φ_e · cavity_a · cavity_b` has as
//! marginals the two patches' marginals of `a` and `b` (each patch marginal is its cavity
//! times the incoming message, and the incoming message is the factor's Schur complement of
//! the other cavity). Its stationarity gives `w (μ_a − μ_b) = Λ'_e (μ_a − ν_b)`, where
//! `(ν_b, Λ'_e)` is the incoming message's mean and precision: the term the patch system
//! holds is the edge's true pull. So every patch's stationarity is the global one's rows:
//! the means solve the global system exactly (as in scalar GBP, Weiss and Freeman). The
//! marginal variances are the patch's exact ones (no longer GBP's loopy approximation inside
//! a patch). A whole patch now equilibrates per message instead of three hops per message,
//! so information crosses a patch at once and only the cut edges cost radio rounds.

use crate::estimate::band_order::{BandOrder, rcm};
use crate::estimate::banded::BandMatrix;

/// One connected piece of the patch under its internal edges.
#[derive(Debug, Clone)]
struct Piece {
    /// Local variable indices of its nodes.
    vars: Vec<u32>,
    /// Its internal edges `(i, j, w)` in piece-local indices.
    edges: Vec<(u32, u32, f64)>,
    order: BandOrder,
}

/// The pieces of a patch, computed once from its internal edges.
#[derive(Debug, Clone, Default)]
pub(super) struct PatchSolve {
    pieces: Vec<Piece>,
}

/// What the solve writes: `[η, Λ]` per local variable (zero where a piece has no
/// information at all, or did not factor).
pub(super) type Beliefs = [f64; 2];

impl PatchSolve {
    /// The pieces of `vars` local variables joined by `internal` edges `(i, j, w)` (local
    /// variable indices), in order of their lowest variable.
    pub fn new(vars: usize, internal: &[(u32, u32, f64)]) -> PatchSolve {
        let mut label = vec![u32::MAX; vars];
        let mut adj: Vec<Vec<u32>> = vec![Vec::new(); vars];
        for &(i, j, _) in internal {
            adj[i as usize].push(j);
            adj[j as usize].push(i);
        }
        let mut pieces: Vec<Piece> = Vec::new();
        for s in 0..vars {
            if label[s] != u32::MAX {
                continue;
            }
            let id = pieces.len() as u32;
            label[s] = id;
            let mut members = vec![s as u32];
            let mut head = 0;
            while head < members.len() {
                let v = members[head] as usize;
                head += 1;
                for &w in &adj[v] {
                    if label[w as usize] == u32::MAX {
                        label[w as usize] = id;
                        members.push(w);
                    }
                }
            }
            members.sort_unstable();
            pieces.push(Piece {
                vars: members,
                edges: Vec::new(),
                order: BandOrder {
                    order: Vec::new(),
                    position: Vec::new(),
                    bandwidth: 0,
                },
            });
        }
        // Piece-local index of every variable.
        let mut at = vec![0u32; vars];
        for p in &pieces {
            for (k, &v) in p.vars.iter().enumerate() {
                at[v as usize] = k as u32;
            }
        }
        for &(i, j, w) in internal {
            let p = &mut pieces[label[i as usize] as usize];
            p.edges.push((at[i as usize], at[j as usize], w));
        }
        for p in &mut pieces {
            let pairs: Vec<(usize, usize)> = p
                .edges
                .iter()
                .map(|&(i, j, _)| (i as usize, j as usize))
                .collect();
            p.order = rcm(p.vars.len(), &pairs);
        }
        PatchSolve { pieces }
    }

    /// Solves every piece: `unary[v]` is variable `v`'s `[Σ η, Σ Λ]` of its measurement
    /// factors and incoming cut-edge messages; the exact patch marginals go to `out[v]` in
    /// information form.
    pub fn solve(&self, unary: &[[f64; 2]], out: &mut [Beliefs]) {
        for p in &self.pieces {
            if let [v] = p.vars[..] {
                // A lone node (the common case in a large team): its unary is its marginal.
                out[v as usize] = unary[v as usize];
                continue;
            }
            let solved = solve_piece(p, unary, out);
            if !solved {
                for &v in &p.vars {
                    out[v as usize] = [0.0; 2];
                }
            }
        }
    }

    /// Approximate heap bytes held.
    pub fn heap_bytes(&self) -> usize {
        use std::mem::size_of;
        self.pieces.capacity() * size_of::<Piece>()
            + self
                .pieces
                .iter()
                .map(|p| {
                    p.vars.capacity() * size_of::<u32>()
                        + p.edges.capacity() * size_of::<(u32, u32, f64)>()
                        + (p.order.order.capacity() + p.order.position.capacity())
                            * size_of::<usize>()
                })
                .sum::<usize>()
    }
}

/// One piece's marginals into `out`; false when it holds no information (its system is
/// the bare Laplacian, singular) or did not factor.
fn solve_piece(p: &Piece, unary: &[[f64; 2]], out: &mut [Beliefs]) -> bool {
    if p.vars.iter().all(|&v| unary[v as usize][1] <= 0.0) {
        return false;
    }
    let m = p.vars.len();
    let pos = &p.order.position;
    let mut a = BandMatrix::zeros(m, p.order.bandwidth);
    let mut rhs = vec![0.0; m];
    for (k, &v) in p.vars.iter().enumerate() {
        a.add(pos[k], pos[k], unary[v as usize][1]);
        rhs[pos[k]] = unary[v as usize][0];
    }
    for &(i, j, w) in &p.edges {
        let (i, j) = (pos[i as usize], pos[j as usize]);
        a.add(i, i, w);
        a.add(j, j, w);
        a.add(i, j, -w);
    }
    let Some(ldl) = a.factor() else {
        return false;
    };
    let x = ldl.solve(&rhs);
    let var = ldl.inverse_diagonal();
    for (k, &v) in p.vars.iter().enumerate() {
        let (mean, var) = (x[pos[k]], var[pos[k]]);
        if !(mean.is_finite() && var.is_finite() && var > 0.0) {
            return false;
        }
        out[v as usize] = [mean / var, 1.0 / var];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_chain_piece_matches_its_dense_solve() {
        // Three nodes 0 – 1 – 2 (w = 2), unaries on the ends only; and a lone node 3.
        let patch = PatchSolve::new(4, &[(0, 1, 2.0), (1, 2, 2.0)]);
        let unary = [[3.0, 1.0], [0.0, 0.0], [2.0, 4.0], [1.0, 0.5]];
        let mut out = [[0.0; 2]; 4];
        patch.solve(&unary, &mut out);
        // A = [[3, -2, 0], [-2, 4, -2], [0, -2, 6]], b = [3, 0, 2].
        let det = 3.0 * (24.0 - 4.0) + 2.0 * (-12.0);
        let inv_diag = [(24.0 - 4.0) / det, 18.0 / det, (12.0 - 4.0) / det];
        // x₀ = (A⁻¹ b)₀ from the first row of the adjugate, [20, 12, 4].
        let x0 = (20.0 * 3.0 + 12.0 * 0.0 + 4.0 * 2.0) / det;
        for (k, want) in inv_diag.iter().enumerate() {
            assert!((1.0 / out[k][1] - want).abs() < 1e-12, "var {k}");
        }
        assert!((out[0][0] / out[0][1] - x0).abs() < 1e-12);
        assert_eq!(out[3], [1.0, 0.5]);
    }

    #[test]
    fn a_piece_without_information_stays_unknown() {
        let patch = PatchSolve::new(2, &[(0, 1, 1.0)]);
        let mut out = [[9.0; 2]; 2];
        patch.solve(&[[0.0; 2]; 2], &mut out);
        assert_eq!(out, [[0.0; 2]; 2]);
    }
}
