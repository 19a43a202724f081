//! GBP's messages along one edge factor of the scalar model (docs/model.md §4–§5, the message
//! updates), written once for the whole-graph solver ([`super::gbp`]) and a robot's patch in
//! fusion mode `gbp` ([`super::distributed`]). Messages are `[η, Λ]` (information form).

/// The variable → factor message: the variable's belief `bel` without what the factor sent
/// it (`back`), the cavity; zero when the rest holds no precision (the variable knows
/// nothing apart from this factor).
#[inline(always)]
pub fn cavity(bel: [f64; 2], back: [f64; 2]) -> [f64; 2] {
    let lam = bel[1] - back[1];
    if lam > 0.0 {
        [bel[0] - back[0], lam]
    } else {
        [0.0, 0.0]
    }
}

/// The factor → variable message of an edge of precision `w` given the other end's
/// variable → factor message `from` (a 2×2 Schur complement); zero precision in, zero out.
#[inline(always)]
pub fn through_edge(w: f64, from: [f64; 2]) -> [f64; 2] {
    if from[1] > 0.0 {
        let k = w / (w + from[1]);
        [k * from[0], k * from[1]]
    } else {
        [0.0, 0.0]
    }
}

/// The message stored after damping: `(1 − α)·fresh + α·old`, on η and Λ alike.
#[inline(always)]
pub fn damped(fresh: [f64; 2], old: [f64; 2], alpha: f64) -> [f64; 2] {
    let beta = 1.0 - alpha;
    [
        beta * fresh[0] + alpha * old[0],
        beta * fresh[1] + alpha * old[1],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_edge_between_two_known_nodes() {
        // Belief (η, Λ) = (6, 3) of which the factor sent (2, 1): the rest is (4, 2).
        assert_eq!(cavity([6.0, 3.0], [2.0, 1.0]), [4.0, 2.0]);
        assert_eq!(cavity([6.0, 1.0], [2.0, 1.0]), [0.0, 0.0]);
        // w = 2 against Λ = 2: half the information passes.
        assert_eq!(through_edge(2.0, [4.0, 2.0]), [2.0, 1.0]);
        assert_eq!(through_edge(2.0, [4.0, 0.0]), [0.0, 0.0]);
        assert_eq!(damped([4.0, 8.0], [0.0, 0.0], 0.25), [3.0, 6.0]);
    }
}
