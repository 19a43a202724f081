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

/// One estimator's frame: `collective` (the run's collective estimate, computed by the
/// caller so the figures and the frame share one definition) and, when `robots` is given,
/// each live robot's own estimates.
pub fn estimator_frame(
    estimator: &str,
    collective: &[Estimate],
    robots: Option<&[(u32, &[Estimate])]>,
) -> EstimatorFrame {
    let collective = NodeValues::of(collective);
    let (ranking, unknown) = order_by_mean(&collective.mean);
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
