//! One robot's chain of pose-offset variables and its exact message passing
//! (docs/model.md §18).
//!
//! The chain holds one unit-variance 2-D variable `u_k` per visit; the visit's offset is
//! `e_k = s_k u_k` with `s_k` the square root of the per-axis pose variance the robot reported.
//! The localiser's error is an AR(1) in time, so `u_0 ~ N(0, I)` and
//! `u_{k+1} | u_k ~ N(a_k u_k, (1 − a_k²) I)` with `a_k = exp(−Δt_k / τ)`: the exact
//! discretisation of the simulated error at any spacing of the visits. The chain is a tree,
//! so one forward and one backward sweep of Gaussian BP give every variable's exact cavity
//! (its belief without the reading factor's message), which is what the reading factor needs.

/// A symmetric 2×2 matrix `[[xx, xy], [xy, yy]]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sym2 {
    pub xx: f64,
    pub xy: f64,
    pub yy: f64,
}

impl Sym2 {
    pub const ZERO: Sym2 = Sym2 {
        xx: 0.0,
        xy: 0.0,
        yy: 0.0,
    };

    pub fn scaled_identity(c: f64) -> Sym2 {
        Sym2 {
            xx: c,
            xy: 0.0,
            yy: c,
        }
    }

    /// `c · h hᵀ`.
    pub fn outer(h: [f64; 2], c: f64) -> Sym2 {
        Sym2 {
            xx: c * h[0] * h[0],
            xy: c * h[0] * h[1],
            yy: c * h[1] * h[1],
        }
    }

    pub fn plus(self, o: Sym2) -> Sym2 {
        Sym2 {
            xx: self.xx + o.xx,
            xy: self.xy + o.xy,
            yy: self.yy + o.yy,
        }
    }

    pub fn scale(self, c: f64) -> Sym2 {
        Sym2 {
            xx: c * self.xx,
            xy: c * self.xy,
            yy: c * self.yy,
        }
    }

    /// The inverse; the chain's matrices are positive definite (each holds at least the
    /// transition's precision), so the determinant is positive.
    pub fn inverse(self) -> Sym2 {
        let det = self.xx * self.yy - self.xy * self.xy;
        Sym2 {
            xx: self.yy / det,
            xy: -self.xy / det,
            yy: self.xx / det,
        }
    }

    pub fn mul_vec(self, v: [f64; 2]) -> [f64; 2] {
        [
            self.xx * v[0] + self.xy * v[1],
            self.xy * v[0] + self.yy * v[1],
        ]
    }

    /// `hᵀ M h`.
    pub fn quad(self, h: [f64; 2]) -> f64 {
        h[0] * (self.xx * h[0] + self.xy * h[1]) + h[1] * (self.xy * h[0] + self.yy * h[1])
    }
}

/// A 2-D Gaussian in information form `(Λ, η)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Info2 {
    pub lam: Sym2,
    pub eta: [f64; 2],
}

impl Info2 {
    pub const ZERO: Info2 = Info2 {
        lam: Sym2::ZERO,
        eta: [0.0; 2],
    };

    pub fn plus(self, o: Info2) -> Info2 {
        Info2 {
            lam: self.lam.plus(o.lam),
            eta: [self.eta[0] + o.eta[0], self.eta[1] + o.eta[1]],
        }
    }

    /// Mean and covariance.
    pub fn moments(self) -> ([f64; 2], Sym2) {
        let cov = self.lam.inverse();
        (cov.mul_vec(self.eta), cov)
    }
}

/// The smallest `1 − a²` a transition may have: two visits at the same instant share their
/// offset all but exactly, and a precision of 1e9 says so without an infinity.
const MIN_INNOVATION: f64 = 1e-9;

/// The AR(1) coefficient between visits `dt` apart (`None`: unknown spacing, independent).
pub fn coefficient(dt: Option<f64>, tau: f64) -> f64 {
    match dt {
        Some(dt) if dt.is_finite() && dt >= 0.0 => (-dt / tau).exp(),
        _ => 0.0,
    }
}

/// The message through the transition `u' = a u + w`, `w ~ N(0, (1 − a²) I)`, of a belief
/// `local` on one end to the other end (the transition is symmetric in form: forward the
/// source's `B = local + q a² I`, backward `B = local + q I`, see [`forward`], [`backward`]).
fn through(local: Info2, a: f64, forward: bool) -> Info2 {
    let q = 1.0 / (1.0 - a * a).max(MIN_INNOVATION);
    let (own, other) = if forward {
        (q * a * a, q)
    } else {
        (q, q * a * a)
    };
    let b = local.lam.plus(Sym2::scaled_identity(own)).inverse();
    let bm = b.mul_vec(local.eta);
    Info2 {
        lam: Sym2::scaled_identity(other).plus(b.scale(-q * q * a * a)),
        eta: [q * a * bm[0], q * a * bm[1]],
    }
}

/// Every variable's cavity on a chain with unit prior on `u_0`, reading messages
/// `readings[k]` and coefficients `a[k]` between `k` and `k + 1`, into `out` (one per visit).
/// The cavity of `k` is the prior (at 0), the forward and the backward messages.
pub fn cavities(readings: &[Info2], a: &[f64], out: &mut Vec<Info2>) {
    let n = readings.len();
    out.clear();
    out.resize(n, Info2::ZERO);
    if n == 0 {
        return;
    }
    // Forward: out[k] = prior_k + message from k − 1.
    out[0] = Info2 {
        lam: Sym2::scaled_identity(1.0),
        eta: [0.0; 2],
    };
    for k in 1..n {
        out[k] = through(out[k - 1].plus(readings[k - 1]), a[k - 1], true);
    }
    // Backward: add the message from k + 1, built from k + 1's reading and its own backward.
    let mut back = Info2::ZERO;
    for k in (0..n).rev() {
        if k + 1 < n {
            back = through(back.plus(readings[k + 1]), a[k], false);
            out[k] = out[k].plus(back);
        }
    }
}
