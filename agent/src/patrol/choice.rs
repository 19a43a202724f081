//! Choosing among neighbours: argmax with exact ties broken uniformly by the caller's RNG.

use rand::RngExt;

use crate::map::NodeId;
use crate::rng::SimRng;

/// The node with the largest score; exact ties are broken uniformly at random (one draw, only
/// when there is a tie, like patrolling_sim). `None` for no candidates. Two passes over the
/// (cloned) iterator, so a decision allocates nothing.
pub(crate) fn argmax_random_ties<I>(candidates: I, rng: &mut SimRng) -> Option<NodeId>
where
    I: IntoIterator<Item = (NodeId, f64)>,
    I::IntoIter: Clone,
{
    let it = candidates.into_iter();
    let mut best = f64::NEG_INFINITY;
    let mut hits = 0usize;
    let mut first = None;
    for (node, score) in it.clone() {
        if first.is_none() || score > best {
            best = score;
            hits = 1;
            first = Some(node);
        } else if score == best {
            hits += 1;
        }
    }
    if hits <= 1 {
        return first;
    }
    let k = rng.random_range(0..hits);
    it.filter(|&(_, score)| score == best)
        .nth(k)
        .map(|(node, _)| node)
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
