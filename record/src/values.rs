//! Frames from the agents' estimates: per-node values, the collective and its ranking.

use swarmrank_agent::estimate::Estimate;

use crate::frame::{EstimatorFrame, NodeValues, RobotValues};

impl NodeValues {
    pub fn of(estimates: &[Estimate]) -> NodeValues {
        NodeValues {
            mean: estimates.iter().map(Estimate::mean).collect(),
            var: estimates
                .iter()
                .map(|e| match e {
                    Estimate::Known { var, .. } => Some(*var),
                    Estimate::Unknown => None,
                })
                .collect(),
        }
    }
}

/// Node ids by mean, highest first (ties: lower id first), and the unknown ones. A NaN mean
/// counts as unknown: it has no place in an order.
pub fn order_by_mean(means: &[Option<f64>]) -> (Vec<u32>, Vec<u32>) {
    let mut known: Vec<(u32, f64)> = Vec::new();
    let mut unknown = Vec::new();
    for (i, m) in means.iter().enumerate() {
        let id = u32::try_from(i).unwrap_or(u32::MAX);
        match m {
            Some(m) if !m.is_nan() => known.push((id, *m)),
            _ => unknown.push(id),
        }
    }
    // Ids are unique, so the order is total and an unstable sort gives the stable one's
    // result (cheaper: it runs for every estimator at every recorded step).
    known.sort_unstable_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    (known.into_iter().map(|(i, _)| i).collect(), unknown)
}

/// [`order_by_mean`], given the order it gave last time (`hint`, e.g. the previous step's
/// ranking): when `hint` holds exactly the known nodes, each once, it is put in order by
/// insertion, which costs one pass when it is still in order and little more when a few
/// nodes swapped places. Most steps leave a ranking as it was or nearly, and a recorded run
/// ranks every estimator at every step on the run's own thread. Any other hint (a node
/// became known, or a hint of another run) falls back to the sort.
///
/// The same result as [`order_by_mean`] for any `hint`: the order is total (ids are unique).
pub fn order_by_mean_hinted(means: &[Option<f64>], hint: &[u32]) -> (Vec<u32>, Vec<u32>) {
    let mut unknown = Vec::new();
    for (i, m) in means.iter().enumerate() {
        if !m.is_some_and(|m| !m.is_nan()) {
            unknown.push(u32::try_from(i).unwrap_or(u32::MAX));
        }
    }
    if hint.len() + unknown.len() != means.len() {
        return order_by_mean(means);
    }
    let mut seen = vec![false; means.len()];
    let mut known: Vec<(u32, f64)> = Vec::with_capacity(hint.len());
    for &id in hint {
        let i = id as usize;
        match (means.get(i), seen.get_mut(i)) {
            (Some(Some(m)), Some(seen)) if !m.is_nan() && !*seen => {
                *seen = true;
                known.push((id, *m));
            }
            _ => return order_by_mean(means),
        }
    }
    let before = |a: &(u32, f64), b: &(u32, f64)| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)).is_lt();
    for j in 1..known.len() {
        let mut k = j;
        while k > 0 && before(&known[k], &known[k - 1]) {
            known.swap(k, k - 1);
            k -= 1;
        }
    }
    (known.into_iter().map(|(i, _)| i).collect(), unknown)
}

/// One estimator's frame: `collective` (the run's collective estimate, computed by the
/// caller so the figures and the frame share one definition) and, when `robots` is given,
/// each live robot's own estimates.
pub fn estimator_frame(
    estimator: &str,
    collective: &[Estimate],
    robots: Option<&[(u32, &[Estimate])]>,
) -> EstimatorFrame {
    estimator_frame_after(estimator, collective, robots, &[])
}

/// [`estimator_frame`], ranked with the estimator's previous ranking as the hint of
/// [`order_by_mean_hinted`] (same result, cheaper when the ranking did not change).
pub fn estimator_frame_after(
    estimator: &str,
    collective: &[Estimate],
    robots: Option<&[(u32, &[Estimate])]>,
    previous_ranking: &[u32],
) -> EstimatorFrame {
    let collective = NodeValues::of(collective);
    let (ranking, unknown) = order_by_mean_hinted(&collective.mean, previous_ranking);
    EstimatorFrame {
        estimator: estimator.to_string(),
        collective,
        ranking,
        unknown,
        robots: robots
            .unwrap_or_default()
            .iter()
            .map(|(robot, e)| RobotValues {
                robot: *robot,
                values: NodeValues::of(e),
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_is_by_mean_then_id_with_unknowns_apart() {
        let means = [
            Some(0.5),
            None,
            Some(0.9),
            Some(0.5),
            Some(f64::NAN),
            Some(-1.0),
        ];
        let (known, unknown) = order_by_mean(&means);
        assert_eq!(known, vec![2, 0, 3, 5]);
        assert_eq!(unknown, vec![1, 4]);
    }

    /// A small deterministic generator (no RNG crate here): means with ties, NaNs and gaps.
    fn means_of(seed: u64, n: usize) -> Vec<Option<f64>> {
        let mut x = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (0..n)
            .map(|_| {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                match (x >> 60) % 8 {
                    0 => None,
                    1 => Some(f64::NAN),
                    2 => Some(0.5),
                    3 => Some(-0.0),
                    4 => Some(0.0),
                    _ => Some(((x >> 20) % 1000) as f64 / 997.0),
                }
            })
            .collect()
    }

    #[test]
    fn a_hint_never_changes_the_order() {
        for seed in 0..400 {
            let n = (seed % 13) as usize;
            let means = means_of(seed, n);
            let sorted = order_by_mean(&means);
            let stale = order_by_mean(&means_of(seed + 1, n)).0;
            let mut reversed = sorted.0.clone();
            reversed.reverse();
            let mut doubled = sorted.0.clone();
            if let (Some(&first), Some(&second)) = (doubled.first(), doubled.get(1)) {
                // Twice the first, without the second: the right length, not a permutation.
                doubled[1] = first;
                assert_ne!(first, second);
            }
            let all: Vec<u32> = (0..n as u32).collect();
            for hint in [
                &sorted.0,
                &stale,
                &reversed,
                &doubled,
                &all,
                &vec![],
                &vec![99],
            ] {
                assert_eq!(
                    order_by_mean_hinted(&means, hint),
                    sorted,
                    "{means:?} {hint:?}"
                );
            }
        }
    }

    #[test]
    fn frame_carries_the_collective_and_each_robot() {
        let a = [
            Estimate::Known {
                mean: 1.0,
                var: 0.5,
            },
            Estimate::Unknown,
        ];
        let b = [
            Estimate::Known {
                mean: 3.0,
                var: 0.25,
            },
            Estimate::Known {
                mean: 4.0,
                var: 1.0,
            },
        ];
        let robots: Vec<(u32, &[Estimate])> = vec![(0, &a), (2, &b)];
        let f = estimator_frame("gbp", &b, Some(&robots));
        assert_eq!(f.ranking, vec![1, 0]);
        assert!(f.unknown.is_empty());
        assert_eq!(f.robots.len(), 2);
        assert_eq!(f.robots[1].robot, 2);
        assert_eq!(f.robots[0].values.mean, vec![Some(1.0), None]);
        assert_eq!(f.robots[0].values.var, vec![Some(0.5), None]);
        assert!(estimator_frame("gbp", &a, None).robots.is_empty());
    }
}
