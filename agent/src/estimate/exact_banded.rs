//! The exact solve of one large component as a banded system: reverse Cuthill–McKee order,
//! banded Cholesky `A = L Lᵀ`, the means by two triangular solves and the marginal
//! variances — the diagonal of `A⁻¹` — by Takahashi's recurrence on the band, which never
//! forms the (dense) inverse. Time O(m·b²), memory O(m·b) for bandwidth b; on a W × H grid
//! graph b ≈ min(W, H), so 10 000 nodes cost about 10⁸ flops and 8 MB instead of the dense
//! path's 10¹² flops and 800 MB.
//!
//! Takahashi (Takahashi, Fagan, Chen 1973): with `Σ = A⁻¹` and `L` lower triangular,
//! `Σᵢⱼ = (δᵢⱼ / Lᵢᵢ − Σ_{k>i} Lₖᵢ Σₖⱼ) / Lᵢᵢ` for `j ≥ i`; the sum runs over `L`'s band,
//! and every `Σₖⱼ` it needs lies in the band too, so computing the band of `Σ` from the last
//! row up gives the diagonal exactly (up to rounding).

use std::collections::VecDeque;

/// A symmetric band matrix, lower part: row `i` holds columns `i − b ..= i` at offsets
/// `0 ..= b` (column `j` at `j + b − i`).
struct Band {
    b: usize,
    data: Vec<f64>,
}

impl Band {
    fn new(m: usize, b: usize) -> Band {
        Band {
            b,
            data: vec![0.0; m * (b + 1)],
        }
    }
    /// Entry `(i, j)` with `j ≤ i ≤ j + b`.
    fn at(&self, i: usize, j: usize) -> f64 {
        self.data[i * (self.b + 1) + j + self.b - i]
    }
    fn set(&mut self, i: usize, j: usize, v: f64) {
        self.data[i * (self.b + 1) + j + self.b - i] = v;
    }
    /// Symmetric read of `(i, j)` (either order, inside the band).
    fn sym(&self, i: usize, j: usize) -> f64 {
        if i >= j { self.at(i, j) } else { self.at(j, i) }
    }
}

/// Solves the component whose matrix has diagonal `diag` and off-diagonal entries `−w` for
/// every `(p, q, w)` of `off` (parallel pairs add up), right-hand side `rhs` (overwritten).
/// Returns `(mean, variance)` per node, or `None` when the matrix is not numerically
/// positive definite.
pub fn banded_solve(
    diag: &[f64],
    off: &[(usize, usize, f64)],
    rhs: &mut [f64],
) -> Option<Vec<(f64, f64)>> {
    let m = diag.len();
    let order = reverse_cuthill_mckee(m, off);
    let mut pos = vec![0usize; m];
    for (k, &v) in order.iter().enumerate() {
        pos[v] = k;
    }
    let b = off
        .iter()
        .map(|&(p, q, _)| pos[p].abs_diff(pos[q]))
        .max()
        .unwrap_or(0);
    let mut a = Band::new(m, b);
    for (v, &d) in diag.iter().enumerate() {
        a.set(pos[v], pos[v], d);
    }
    for &(p, q, w) in off {
        let (i, j) = (pos[p].max(pos[q]), pos[p].min(pos[q]));
        a.set(i, j, a.at(i, j) - w);
    }
    let l = cholesky(a, m)?;
    let mut x: Vec<f64> = order.iter().map(|&v| rhs[v]).collect();
    solve_in_place(&l, m, &mut x);
    let var = inverse_diagonal(&l, m);
    for (k, &v) in order.iter().enumerate() {
        rhs[v] = x[k];
    }
    Some((0..m).map(|v| (rhs[v], var[pos[v]])).collect())
}

/// In-place banded Cholesky: `a` becomes `L` (lower, same band).
fn cholesky(mut a: Band, m: usize) -> Option<Band> {
    let b = a.b;
    for i in 0..m {
        for j in i.saturating_sub(b)..=i {
            let lo = i.saturating_sub(b).max(j.saturating_sub(b));
            let mut s = a.at(i, j);
            for k in lo..j {
                s -= a.at(i, k) * a.at(j, k);
            }
            if i == j {
                if !(s > 0.0 && s.is_finite()) {
                    return None;
                }
                a.set(i, i, s.sqrt());
            } else {
                a.set(i, j, s / a.at(j, j));
            }
        }
    }
    Some(a)
}

/// `L Lᵀ x = y`, `y` given in `x`.
fn solve_in_place(l: &Band, m: usize, x: &mut [f64]) {
    let b = l.b;
    for i in 0..m {
        let lo = i.saturating_sub(b);
        let s = (lo..i).fold(x[i], |s, k| s - l.at(i, k) * x[k]);
        x[i] = s / l.at(i, i);
    }
    for i in (0..m).rev() {
        let hi = (i + b + 1).min(m);
        let s = (i + 1..hi).fold(x[i], |s, k| s - l.at(k, i) * x[k]);
        x[i] = s / l.at(i, i);
    }
}

/// The diagonal of `(L Lᵀ)⁻¹` by Takahashi's recurrence over the band.
fn inverse_diagonal(l: &Band, m: usize) -> Vec<f64> {
    let b = l.b;
    let mut sigma = Band::new(m, b);
    for i in (0..m).rev() {
        let top = (i + b).min(m - 1);
        let lii = l.at(i, i);
        for j in (i..=top).rev() {
            let mut s = if i == j { 1.0 / lii } else { 0.0 };
            for k in i + 1..=top {
                s -= l.at(k, i) * sigma.sym(k, j);
            }
            sigma.set(j, i, s / lii);
        }
    }
    (0..m).map(|i| sigma.at(i, i)).collect()
}

/// Reverse Cuthill–McKee order of the `m` nodes joined by `off` (one component): breadth-first
/// from a pseudo-peripheral node, neighbours by ascending degree (then id), reversed.
/// Deterministic.
fn reverse_cuthill_mckee(m: usize, off: &[(usize, usize, f64)]) -> Vec<usize> {
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); m];
    for &(p, q, _) in off {
        if p != q {
            adj[p].push(q);
            adj[q].push(p);
        }
    }
    for a in &mut adj {
        a.sort_unstable();
        a.dedup();
    }
    let degree: Vec<usize> = adj.iter().map(Vec::len).collect();
    for a in &mut adj {
        a.sort_by_key(|&v| (degree[v], v));
    }
    let start = (0..m).min_by_key(|&v| (degree[v], v)).unwrap_or(0);
    // Two sweeps towards the farthest node: a pseudo-peripheral start (George–Liu).
    let start = farthest(&adj, farthest(&adj, start));
    let mut order = Vec::with_capacity(m);
    let mut seen = vec![false; m];
    let mut queue = VecDeque::new();
    // Each component from its own start (a caller passes one component; be safe anyway).
    for s in std::iter::once(start).chain(0..m) {
        if seen[s] {
            continue;
        }
        seen[s] = true;
        queue.push_back(s);
        while let Some(v) = queue.pop_front() {
            order.push(v);
            for &nb in &adj[v] {
                if !seen[nb] {
                    seen[nb] = true;
                    queue.push_back(nb);
                }
            }
        }
    }
    order.reverse();
    order
}

/// The last node a breadth-first search from `s` reaches (lowest degree among the last level
/// by the neighbour order).
fn farthest(adj: &[Vec<usize>], s: usize) -> usize {
    let mut seen = vec![false; adj.len()];
    let mut queue = VecDeque::from([s]);
    seen[s] = true;
    let mut last = s;
    while let Some(v) = queue.pop_front() {
        last = v;
        for &nb in &adj[v] {
            if !seen[nb] {
                seen[nb] = true;
                queue.push_back(nb);
            }
        }
    }
    last
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// A dense solve of the same system, the reference.
    fn dense(diag: &[f64], off: &[(usize, usize, f64)], rhs: &[f64]) -> Vec<(f64, f64)> {
        let m = diag.len();
        let mut a = DMatrix::<f64>::zeros(m, m);
        for (i, &d) in diag.iter().enumerate() {
            a[(i, i)] = d;
        }
        for &(p, q, w) in off {
            a[(p, q)] -= w;
            a[(q, p)] -= w;
        }
        let chol = a.cholesky().expect("positive definite");
        let x = chol.solve(&nalgebra::DVector::from_column_slice(rhs));
        let inv = chol.inverse();
        (0..m).map(|i| (x[i], inv[(i, i)])).collect()
    }

    /// Diagonal, off-diagonal weights and right-hand side of a system.
    type System = (Vec<f64>, Vec<(usize, usize, f64)>, Vec<f64>);

    /// A w × h grid with some measured nodes, in a scrambled node numbering.
    fn grid_system(w: usize, h: usize) -> System {
        let m = w * h;
        let id = |c: usize, r: usize| (r * w + c) * 7919 % m;
        let mut diag = vec![0.0; m];
        let mut rhs = vec![0.0; m];
        let mut off = Vec::new();
        for r in 0..h {
            for c in 0..w {
                let mut link = |a: usize, b: usize, wt: f64| {
                    diag[a] += wt;
                    diag[b] += wt;
                    off.push((a, b, wt));
                };
                if c + 1 < w {
                    link(id(c, r), id(c + 1, r), 2.0 + (c % 3) as f64);
                }
                if r + 1 < h {
                    link(id(c, r), id(c, r + 1), 1.5);
                }
            }
        }
        for k in (0..m).step_by(5) {
            diag[k] += 4.0;
            rhs[k] = 4.0 * (k as f64 * 0.37).sin();
        }
        (diag, off, rhs)
    }

    #[test]
    fn banded_equals_dense_on_a_scrambled_grid() {
        let (diag, off, rhs) = grid_system(13, 9);
        let want = dense(&diag, &off, &rhs);
        let mut r = rhs.clone();
        let got = banded_solve(&diag, &off, &mut r).expect("positive definite");
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert!((g.0 - w.0).abs() <= 1e-10 * (1.0 + w.0.abs()), "mean {i}");
            assert!(
                (g.1 - w.1).abs() <= 1e-10 * w.1,
                "var {i}: {} vs {}",
                g.1,
                w.1
            );
        }
    }

    #[test]
    fn rcm_keeps_a_grid_band_narrow() {
        let (_, off, _) = grid_system(40, 30);
        let order = reverse_cuthill_mckee(1200, &off);
        let mut pos = vec![0; 1200];
        for (k, &v) in order.iter().enumerate() {
            pos[v] = k;
        }
        let b = off.iter().map(|&(p, q, _)| pos[p].abs_diff(pos[q])).max();
        assert!(b <= Some(40), "bandwidth {b:?}");
    }

    #[test]
    fn a_singular_system_is_refused() {
        // Two nodes, one edge, nothing measured: the Laplacian alone.
        let mut rhs = vec![0.0, 0.0];
        assert!(banded_solve(&[1.0, 1.0], &[(0, 1, 1.0)], &mut rhs).is_none());
    }
}
