//! The complementary error function and the standard normal CDF, accurate to double precision.
//!
//! `erfc` follows W. J. Cody, "Rational Chebyshev approximations for the error function",
//! Math. Comp. 23 (1969) 631–638, in the form of his SPECFUN routine CALERF: three rational
//! approximations on `|x| ≤ 0.46875`, `0.46875 < |x| ≤ 4` and `|x| > 4`, with relative error
//! below ~1e-15 (far inside the 1e-7 the calibration needs). The tail intervals compute
//! `exp(-x²)` as `exp(-x₀²)·exp(-(x-x₀)(x+x₀))` with `x₀ = ⌊16x⌋/16`, as Cody does, to avoid the
//! cancellation in `x²` for large `x`.

// Coefficients are kept at their published precision (more digits than an f64 holds).
#![allow(clippy::excessive_precision)]

const A: [f64; 5] = [
    3.16112374387056560e0,
    1.13864154151050156e2,
    3.77485237685302021e2,
    3.20937758913846947e3,
    1.85777706184603153e-1,
];
const B: [f64; 4] = [
    2.36012909523441209e1,
    2.44024637934444173e2,
    1.28261652607737228e3,
    2.84423683343917062e3,
];
const C: [f64; 9] = [
    5.64188496988670089e-1,
    8.88314979438837594e0,
    6.61191906371416295e1,
    2.98635138197400131e2,
    8.81952221241769090e2,
    1.71204761263407058e3,
    2.05107837782607147e3,
    1.23033935479799725e3,
    2.15311535474403846e-8,
];
const D: [f64; 8] = [
    1.57449261107098347e1,
    1.17693950891312499e2,
    5.37181101862009858e2,
    1.62138957456669019e3,
    3.29079923573345963e3,
    4.36261909014324716e3,
    3.43936767414372164e3,
    1.23033935480374942e3,
];
const P: [f64; 6] = [
    3.05326634961232344e-1,
    3.60344899949804439e-1,
    1.25781726111229246e-1,
    1.60837851487422766e-2,
    6.58749161529837803e-4,
    1.63153871373020978e-2,
];
const Q: [f64; 5] = [
    2.56852019228982242e0,
    1.87295284992346047e0,
    5.27905102951428412e-1,
    6.05183413124413191e-2,
    2.33520497626869185e-3,
];
/// 1/√π.
const FRAC_1_SQRT_PI: f64 = 5.6418958354775628695e-1;
/// Beyond this, erfc(x) underflows to 0 in f64.
const X_BIG: f64 = 26.543;

/// `exp(-y²)` computed without the rounding error of forming `y²` directly.
fn exp_neg_sq(y: f64) -> f64 {
    let y0 = (16.0 * y).trunc() / 16.0;
    let del = (y - y0) * (y + y0);
    (-y0 * y0).exp() * (-del).exp()
}

/// Complementary error function `erfc(x) = 1 - erf(x)`, for any finite `x`; NaN stays NaN.
pub fn erfc(x: f64) -> f64 {
    if x.is_nan() {
        f64::NAN
    } else if x < 0.0 {
        2.0 - erfc_and_gauss(-x).0
    } else {
        erfc_and_gauss(x).0
    }
}

/// `(erfc(y), exp(−y²))` for `y ≥ 0`. The calibration's Newton steps need both per term; the
/// tail intervals compute `exp(−y²)` anyway, so returning it halves the work there.
pub(crate) fn erfc_and_gauss(y: f64) -> (f64, f64) {
    if y <= 0.46875 {
        // erf(y) directly; erfc = 1 − erf has no cancellation since erf(y) ≤ 0.49.
        let ysq = if y > 1.11e-16 { y * y } else { 0.0 };
        let mut num = A[4] * ysq;
        let mut den = ysq;
        for i in 0..3 {
            num = (num + A[i]) * ysq;
            den = (den + B[i]) * ysq;
        }
        (1.0 - y * (num + A[3]) / (den + B[3]), (-ysq).exp())
    } else if y <= 4.0 {
        let mut num = C[8] * y;
        let mut den = y;
        for i in 0..7 {
            num = (num + C[i]) * y;
            den = (den + D[i]) * y;
        }
        let g = exp_neg_sq(y);
        (g * (num + C[7]) / (den + D[7]), g)
    } else if y < X_BIG {
        let ysq = 1.0 / (y * y);
        let mut num = P[5] * ysq;
        let mut den = ysq;
        for i in 0..4 {
            num = (num + P[i]) * ysq;
            den = (den + Q[i]) * ysq;
        }
        let r = ysq * (num + P[4]) / (den + Q[4]);
        let g = exp_neg_sq(y);
        (g * (FRAC_1_SQRT_PI - r) / y, g)
    } else {
        // Both underflow (exp(−26.5²) ≈ 1e-306 is negligible next to any other term).
        (0.0, 0.0)
    }
}

/// Standard normal CDF, `Φ(x) = erfc(-x/√2) / 2`; accurate in relative terms in the lower tail.
pub fn normal_cdf(x: f64) -> f64 {
    0.5 * erfc(-x * std::f64::consts::FRAC_1_SQRT_2)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(f64::MIN_POSITIVE)
    }

    #[test]
    fn erfc_matches_reference_values_in_every_interval() {
        // Reference values: CPython's math.erfc (accurate to a few ulp).
        let cases = [
            (0.0, 1.0),
            (0.1, 0.88753708398171510),
            (0.46875, 0.507386526782062),
            (0.5, 0.47950012218695346),
            (1.0, 0.15729920705028513),
            (2.0, 4.6777349810472658e-3),
            (3.5, 7.4309837234141274e-7),
            (4.0, 1.5417257900280018e-8),
            (5.0, 1.5374597944280349e-12),
            (10.0, 2.0884875837625448e-45),
            (-1.0, 1.8427007929497149),
            (-0.3, 1.3286267594591274),
        ];
        for (x, want) in cases {
            let got = erfc(x);
            assert!(close(got, want, 1e-13), "erfc({x}) = {got}, want {want}");
        }
        assert_eq!(erfc(30.0), 0.0);
        assert_eq!(erfc(-30.0), 2.0);
        assert!(erfc(f64::NAN).is_nan());
    }

    #[test]
    fn normal_cdf_known_values() {
        assert_eq!(normal_cdf(0.0), 0.5);
        assert!((normal_cdf(-1.0) - 0.158655254).abs() < 1e-9);
        assert!((normal_cdf(-2.0) - 0.022750132).abs() < 1e-9);
        assert!((normal_cdf(-3.0) - 0.001349898).abs() < 1e-9);
        assert!((normal_cdf(1.0) - 0.841344746).abs() < 1e-9);
        assert!(close(normal_cdf(-8.0), 6.220960574271819e-16, 1e-12));
    }

    #[test]
    fn gauss_part_is_exp_of_minus_square() {
        for y in [0.0, 0.3, 0.46875, 1.7, 4.0, 6.5, 20.0] {
            let (_, g) = erfc_and_gauss(y);
            let want = (-y * y).exp();
            assert!(close(g, want, 1e-14), "exp(-{y}²) = {g}, want {want}");
        }
    }

    #[test]
    fn erfc_is_monotone_decreasing() {
        let xs: Vec<f64> = (-600..=600).map(|i| f64::from(i) * 0.01).collect();
        let v: Vec<f64> = xs.iter().map(|&x| erfc(x)).collect();
        assert!(v.windows(2).all(|w| w[0] >= w[1]));
    }
}
