//! Banded LDLᵀ of a symmetric positive-definite system: solve, log-determinant and the
//! diagonal of the inverse, all in O(m b²) for m unknowns and bandwidth b.
//!
//! The model's systems (`κ L + diag P`, docs/model.md §3) are as sparse as the patrol graph; in the
//! order of [`super::band_order`] they are banded. The exact solve needs the means and the
//! marginal variances (the diagonal of the inverse), the κ evidence the means and log det. A
//! dense Cholesky and a full inverse did both in O(m³): at 512 robots every robot re-solving
//! broughton's 163 nodes each step spent 70 % of a run there, and a 10 000-node map could not
//! be solved at all. The variances come from the Takahashi recursion, which needs only the
//! entries of the inverse inside the band. Hand-written because the chosen crates have no
//! such thing: nalgebra's Cholesky is dense, nalgebra-sparse's has neither a fill-reducing
//! order nor a selected inverse.

/// A symmetric matrix's lower band: row `i` holds columns `i − b ..= i`.
#[derive(Debug, Clone, PartialEq)]
pub struct BandMatrix {
    n: usize,
    b: usize,
    data: Vec<f64>,
}

impl BandMatrix {
    pub fn zeros(n: usize, bandwidth: usize) -> BandMatrix {
        BandMatrix {
            n,
            b: bandwidth,
            data: vec![0.0; n * (bandwidth + 1)],
        }
    }

    pub fn size(&self) -> usize {
        self.n
    }

    /// Where (i, j), i ≥ j, i − j ≤ b, is stored.
    fn at(&self, i: usize, j: usize) -> usize {
        i * (self.b + 1) + (self.b + j - i)
    }

    /// Adds `v` to entry (i, j) (and so to (j, i)).
    ///
    /// # Panics
    /// If |i − j| exceeds the bandwidth or an index is out of range: the caller's order
    /// promised the band.
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        let (hi, lo) = if i >= j { (i, j) } else { (j, i) };
        assert!(
            hi < self.n && hi - lo <= self.b,
            "({i}, {j}) outside the band"
        );
        let k = self.at(hi, lo);
        self.data[k] += v;
    }

    /// The LDLᵀ factorisation, or `None` if the matrix is not positive definite (a pivot
    /// ≤ 0 or not finite).
    pub fn factor(mut self) -> Option<BandLdl> {
        let (n, b) = (self.n, self.b);
        let width = b + 1;
        let mut d = vec![0.0; n];
        // w[k − lo] = L_ik d_k for the current row i.
        let mut w = vec![0.0; b];
        for i in 0..n {
            let lo = i.saturating_sub(b);
            let (done, rest) = self.data.split_at_mut(i * width);
            let row = &mut rest[..width];
            for j in lo..i {
                // Σ_k L_ik d_k L_jk over the k both rows hold: row j's band starts at j − b.
                let klo = lo.max(j.saturating_sub(b));
                let row_j = &done[j * width..(j + 1) * width];
                let dot: f64 = w[klo - lo..j - lo]
                    .iter()
                    .zip(&row_j[b + klo - j..b])
                    .map(|(x, y)| x * y)
                    .sum();
                let l = (row[b + j - i] - dot) / d[j];
                w[j - lo] = l * d[j];
                row[b + j - i] = l;
            }
            let p = row[b]
                - w[..i - lo]
                    .iter()
                    .zip(&row[b + lo - i..b])
                    .map(|(x, y)| x * y)
                    .sum::<f64>();
            if !(p.is_finite() && p > 0.0) {
                return None;
            }
            d[i] = p;
        }
        Some(BandLdl { l: self, d })
    }
}

/// `A = L D Lᵀ` with L unit lower-banded (stored in a [`BandMatrix`], diagonal unused).
#[derive(Debug, Clone, PartialEq)]
pub struct BandLdl {
    l: BandMatrix,
    d: Vec<f64>,
}

impl BandLdl {
    fn l(&self, i: usize, j: usize) -> f64 {
        self.l.data[self.l.at(i, j)]
    }

    /// x with A x = rhs (`rhs.len()` must be the size).
    pub fn solve(&self, rhs: &[f64]) -> Vec<f64> {
        let (n, b) = (self.l.n, self.l.b);
        let width = b + 1;
        let mut x = rhs.to_vec();
        for i in 0..n {
            let lo = i.saturating_sub(b);
            let row = &self.l.data[i * width + b + lo - i..i * width + b];
            let dot: f64 = row.iter().zip(&x[lo..i]).map(|(l, y)| l * y).sum();
            x[i] -= dot;
        }
        for (xi, di) in x.iter_mut().zip(&self.d) {
            *xi /= di;
        }
        for i in (0..n).rev() {
            let hi = n.min(i + b + 1);
            let dot: f64 = x[i + 1..hi]
                .iter()
                .enumerate()
                .map(|(o, xk)| self.l(i + 1 + o, i) * xk)
                .sum();
            x[i] -= dot;
        }
        x
    }

    /// ln det A = Σ ln d_i.
    pub fn log_det(&self) -> f64 {
        self.d.iter().map(|d| d.ln()).sum()
    }

    /// The diagonal of A⁻¹ (Takahashi: Z_ij = δ_ij / d_i − Σ_{k>i} L_ki Z_kj, row by row from
    /// the last; only entries inside the band are ever needed).
    pub fn inverse_diagonal(&self) -> Vec<f64> {
        let (n, b) = (self.l.n, self.l.b);
        let mut z = BandMatrix::zeros(n, b);
        let get = |z: &BandMatrix, i: usize, j: usize| {
            let (hi, lo) = if i >= j { (i, j) } else { (j, i) };
            z.data[z.at(hi, lo)]
        };
        for i in (0..n).rev() {
            let hi = (n - 1).min(i + b);
            for j in i + 1..=hi {
                let mut s = 0.0;
                for k in i + 1..=hi {
                    s -= self.l(k, i) * get(&z, k, j);
                }
                let at = z.at(j, i);
                z.data[at] = s;
            }
            let mut s = 1.0 / self.d[i];
            for k in i + 1..=hi {
                s -= self.l(k, i) * get(&z, k, i);
            }
            let at = z.at(i, i);
            z.data[at] = s;
        }
        (0..n).map(|i| get(&z, i, i)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    /// A random-ish SPD band matrix (diagonally dominant) and the same matrix dense.
    fn sample(n: usize, b: usize) -> (BandMatrix, DMatrix<f64>) {
        let mut band = BandMatrix::zeros(n, b);
        let mut dense = DMatrix::zeros(n, n);
        for i in 0..n {
            for j in i.saturating_sub(b)..i {
                let v = -(((i * 7 + j * 13) % 11) as f64) / 11.0;
                band.add(i, j, v);
                dense[(i, j)] += v;
                dense[(j, i)] += v;
            }
        }
        for i in 0..n {
            let v = 2.0 * b as f64 + 0.5 + (i % 3) as f64;
            band.add(i, i, v);
            dense[(i, i)] += v;
        }
        (band, dense)
    }

    #[test]
    fn solve_log_det_and_variances_match_a_dense_cholesky() {
        for (n, b) in [(1usize, 0usize), (5, 1), (12, 3), (40, 7), (9, 8), (6, 20)] {
            let b = b.min(n.saturating_sub(1));
            let (band, dense) = sample(n, b);
            let rhs: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
            let ldl = band.factor().expect("SPD");
            let chol = dense.clone().cholesky().expect("SPD");
            let x = ldl.solve(&rhs);
            let xd = chol.solve(&nalgebra::DVector::from_vec(rhs.clone()));
            let inv = chol.inverse();
            let logdet: f64 = 2.0
                * chol
                    .l_dirty()
                    .diagonal()
                    .iter()
                    .map(|d| d.ln())
                    .sum::<f64>();
            assert!((ldl.log_det() - logdet).abs() < 1e-10 * logdet.abs().max(1.0));
            for (i, v) in ldl.inverse_diagonal().iter().enumerate() {
                assert!((x[i] - xd[i]).abs() < 1e-12, "n={n} b={b} x[{i}]");
                assert!((v - inv[(i, i)]).abs() < 1e-12, "n={n} b={b} var[{i}]");
            }
        }
    }

    #[test]
    fn an_indefinite_or_singular_matrix_is_refused() {
        let mut m = BandMatrix::zeros(2, 1);
        m.add(0, 0, 1.0);
        m.add(1, 1, 1.0);
        m.add(0, 1, -1.0);
        assert!(m.factor().is_none(), "singular");
        let mut m = BandMatrix::zeros(1, 0);
        m.add(0, 0, f64::NAN);
        assert!(m.factor().is_none());
    }

    #[test]
    #[should_panic(expected = "outside the band")]
    fn an_entry_outside_the_band_is_a_bug() {
        BandMatrix::zeros(4, 1).add(3, 0, 1.0);
    }
}
