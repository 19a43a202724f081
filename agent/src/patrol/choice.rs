//! Choosing among neighbours: argmax with exact ties broken uniformly by the caller's RNG.

use rand::RngExt;

use crate::map::NodeId;
use crate::rng::SimRng;

/// The node with the largest score; exact ties are broken uniformly at random (one draw, only
/// when there is a tie, like patrolling_sim). `None` for no candidates.
pub(crate) fn argmax_random_ties(
    candidates: impl IntoIterator<Item = (NodeId, f64)>,
    rng: &mut SimRng,
) -> Option<NodeId> {
    let mut best = f64::NEG_INFINITY;
    let mut hits: Vec<NodeId> = Vec::new();
    for (node, score) in candidates {
        if hits.is_empty() || score > best {
            best = score;
            hits.clear();
            hits.push(node);
        } else if score == best {
            hits.push(node);
        }
    }
    match hits.len() {
        0 => None,
        1 => Some(hits[0]),
        k => Some(hits[rng.random_range(0..k)]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Stream, rng_for};

    #[test]
    fn unique_max_needs_no_draw() {
        let mut a = rng_for(1, Stream::Patrol { agent: 0 });
        let mut b = a.clone();
        assert_eq!(
            argmax_random_ties([(3, 1.0), (5, 2.0), (7, 0.5)], &mut a),
            Some(5)
        );
        // No draw was consumed.
        assert_eq!(a.random::<u64>(), b.random::<u64>());
    }

    #[test]
    fn ties_cover_all_tied_candidates() {
        let mut rng = rng_for(2, Stream::Patrol { agent: 0 });
        let mut seen = [false; 3];
        for _ in 0..200 {
            let v = argmax_random_ties([(0, 1.0), (1, 0.0), (2, 1.0)], &mut rng).unwrap();
            assert_ne!(v, 1);
            seen[v] = true;
        }
        assert!(seen[0] && seen[2]);
        assert_eq!(argmax_random_ties(std::iter::empty(), &mut rng), None);
    }
}
