//! The paper's synthetic severity field: `N` values drawn from Beta(α, β), sorted, and laid out
//! radially around a signal centre so that severity falls off with distance.
//!
//! Construction, in this fixed order of random draws from the `Field` stream:
//! 1. `N` independent Beta(α, β) draws (default α = β = 5, mean 0.5, sd ≈ 0.15);
//! 2. the centre, if it is random ([`Centre::UniformInBounds`]: two uniforms;
//!    [`Centre::RandomNode`]: one node index).
//!
//! Drawing the values first means a fixed-centre run and a random-centre run with the same seed
//! see the same multiset of severities, only placed differently.
//!
//! The values are sorted descending and nodes are sorted by Euclidean distance from the centre
//! (ties by ascending node id); the k-th closest node gets the k-th largest value. So a closer
//! node never has a lower value than a farther one.
//!
//! Off the nodes ([`BetaField::value_at`], where a robot with a pose error really stands) the
//! field is the radial profile through the nodes: linear in the distance from the centre
//! between consecutive nodes' distances, flat inside the nearest and beyond the farthest. It
//! equals every node's value at that node (but for nodes at exactly equal distance, which
//! share the first one's) and keeps "closer is never lower".

use rand::{Rng, RngExt};
use rand_distr::{Beta, Distribution};
use serde::{Deserialize, Serialize};
use swarmrank_agent::map::{NodeId, PatrolGraph};
use swarmrank_agent::rng::SimRng;

use super::error::FieldError;
use super::signal_field::{SignalField, Units};

/// Where the signal peaks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Centre {
    /// A fixed point, in metres in the map frame.
    At { x: f64, y: f64 },
    /// A point drawn uniformly over the axis-aligned bounding box of the node positions.
    ///
    /// The default: a free point (rather than a node) means the peak is not always exactly on a
    /// node, and the bounding box keeps it inside the patrolled area without needing the
    /// occupancy map (the signal is notional, so it may sit inside a wall).
    #[default]
    UniformInBounds,
    /// The position of a node drawn uniformly: the peak is always on a patrol node.
    RandomNode,
}

/// Parameters of a [`BetaField`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BetaFieldParams {
    pub alpha: f64,
    pub beta: f64,
    pub centre: Centre,
}

impl Default for BetaFieldParams {
    /// The paper's field: Beta(5, 5), centre drawn from the seed.
    fn default() -> Self {
        BetaFieldParams {
            alpha: 5.0,
            beta: 5.0,
            centre: Centre::UniformInBounds,
        }
    }
}

/// `n` independent Beta(α, β) draws, in draw order (unsorted).
///
/// Shared by [`BetaField`] and the calibration's Monte Carlo so both sample exactly the same
/// distribution.
pub fn draw_severities<R: Rng + ?Sized>(
    n: usize,
    alpha: f64,
    beta: f64,
    rng: &mut R,
) -> Result<Vec<f64>, FieldError> {
    let bad = || FieldError::BadShape { alpha, beta };
    if !(alpha.is_finite() && beta.is_finite() && alpha > 0.0 && beta > 0.0) {
        return Err(bad());
    }
    let dist = Beta::new(alpha, beta).map_err(|_| bad())?;
    Ok((0..n).map(|_| dist.sample(rng)).collect())
}

/// The synthetic severity field of the paper.
#[derive(Debug, Clone, PartialEq)]
pub struct BetaField {
    params: BetaFieldParams,
    centre: (f64, f64),
    /// Severity per node id.
    values: Vec<f64>,
    /// `(distance from the centre, severity)` of every node, by ascending distance.
    profile: Vec<(f64, f64)>,
}

impl BetaField {
    /// Draws a field for `graph` (see the module header for the draw order).
    pub fn new(
        graph: &PatrolGraph,
        params: &BetaFieldParams,
        rng: &mut SimRng,
    ) -> Result<Self, FieldError> {
        let n = graph.node_count();
        if n == 0 {
            return Err(FieldError::EmptyGraph);
        }
        let mut sorted = draw_severities(n, params.alpha, params.beta, rng)?;
        sorted.sort_by(|a, b| b.total_cmp(a));

        let centre = match params.centre {
            Centre::At { x, y } => {
                if !(x.is_finite() && y.is_finite()) {
                    return Err(FieldError::BadCentre { x, y });
                }
                (x, y)
            }
            Centre::UniformInBounds => {
                let nodes = graph.nodes();
                let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
                for p in nodes {
                    x0 = x0.min(p.x);
                    x1 = x1.max(p.x);
                    y0 = y0.min(p.y);
                    y1 = y1.max(p.y);
                }
                // `lo + width * u` rather than `random_range`, which refuses an empty range
                // (a graph whose nodes share an x or y coordinate).
                let ux: f64 = rng.random();
                let uy: f64 = rng.random();
                (x0 + (x1 - x0) * ux, y0 + (y1 - y0) * uy)
            }
            Centre::RandomNode => {
                let node = graph.node(rng.random_range(0..n));
                (node.x, node.y)
            }
        };

        let mut by_distance: Vec<(f64, NodeId)> = graph
            .nodes()
            .iter()
            .map(|p| ((p.x - centre.0).hypot(p.y - centre.1), p.id))
            .collect();
        by_distance.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));

        let mut values = vec![0.0; n];
        let mut profile = Vec::with_capacity(n);
        for (&(d, id), &v) in by_distance.iter().zip(&sorted) {
            values[id] = v;
            profile.push((d, v));
        }
        Ok(BetaField {
            params: *params,
            centre,
            values,
            profile,
        })
    }

    /// The centre actually used (drawn or given), metres.
    pub fn centre(&self) -> (f64, f64) {
        self.centre
    }

    pub fn params(&self) -> &BetaFieldParams {
        &self.params
    }

    /// Severity per node id.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// Severity at a point of the map (metres): the radial profile (see the module header).
    pub fn value_at(&self, x: f64, y: f64) -> f64 {
        let d = (x - self.centre.0).hypot(y - self.centre.1);
        let p = &self.profile;
        // First node at least as far as `d` (the profile is sorted by distance).
        let k = p.partition_point(|&(dk, _)| dk < d);
        if k == 0 {
            return p[0].1;
        }
        if k == p.len() {
            return p[p.len() - 1].1;
        }
        let ((d0, v0), (d1, v1)) = (p[k - 1], p[k]);
        if d1 <= d0 || d == d1 {
            return v1;
        }
        v0 + (v1 - v0) * (d - d0) / (d1 - d0)
    }
}

impl SignalField for BetaField {
    fn true_value(&self, node: NodeId) -> f64 {
        self.values[node]
    }
    fn node_count(&self) -> usize {
        self.values.len()
    }
    fn units(&self) -> Units {
        Units::Severity
    }
    fn ground_truth(&self) -> Vec<f64> {
        self.values.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarmrank_agent::map::fixtures;
    use swarmrank_agent::rng::{Stream, rng_for};

    fn line(n: usize) -> PatrolGraph {
        fixtures::graph("line", &fixtures::on_a_line(n), &[])
    }

    #[test]
    fn off_node_values_follow_the_radial_profile() {
        let g = line(6);
        let params = BetaFieldParams {
            centre: Centre::At { x: -0.5, y: 0.0 },
            ..BetaFieldParams::default()
        };
        let f = BetaField::new(&g, &params, &mut rng_for(4, Stream::Field)).unwrap();
        for node in g.nodes() {
            assert_eq!(f.value_at(node.x, node.y), f.values()[node.id]);
        }
        // Halfway between nodes 1 and 2 (distances 1.5 and 2.5): the mean of their values.
        let mid = f.value_at(1.5, 0.0);
        assert!((mid - 0.5 * (f.values()[1] + f.values()[2])).abs() < 1e-12);
        // Inside the nearest node and beyond the farthest the profile is flat.
        assert_eq!(f.value_at(-0.5, 0.0), f.values()[0]);
        assert_eq!(f.value_at(100.0, 0.0), f.values()[5]);
        // Closer is never lower, also off the nodes.
        let mut last = f64::INFINITY;
        for k in 0..60 {
            let v = f.value_at(-0.5 + 0.1 * k as f64, 0.0);
            assert!(v <= last);
            last = v;
        }
    }

    #[test]
    fn fixed_centre_orders_values_along_the_line() {
        let g = line(6);
        let params = BetaFieldParams {
            centre: Centre::At { x: -1.0, y: 0.0 },
            ..Default::default()
        };
        let f = BetaField::new(&g, &params, &mut rng_for(1, Stream::Field)).unwrap();
        assert!(f.values().windows(2).all(|w| w[0] >= w[1]));
        assert_eq!(f.centre(), (-1.0, 0.0));
    }

    #[test]
    fn equidistant_nodes_tie_break_by_id() {
        // Centre at x = 2: nodes 1 and 3 are both 1 m away; node 1 must get the larger value.
        let g = line(5);
        let params = BetaFieldParams {
            centre: Centre::At { x: 2.0, y: 0.0 },
            ..Default::default()
        };
        let f = BetaField::new(&g, &params, &mut rng_for(3, Stream::Field)).unwrap();
        let v = f.values();
        assert!(v[2] >= v[1] && v[1] >= v[3] && v[3] >= v[0] && v[0] >= v[4]);
    }

    #[test]
    fn fixed_and_random_centre_share_values() {
        let g = line(8);
        let fixed = BetaFieldParams {
            centre: Centre::At { x: 0.0, y: 0.0 },
            ..Default::default()
        };
        let a = BetaField::new(&g, &fixed, &mut rng_for(9, Stream::Field)).unwrap();
        let b = BetaField::new(
            &g,
            &BetaFieldParams::default(),
            &mut rng_for(9, Stream::Field),
        )
        .unwrap();
        let sorted = |f: &BetaField| {
            let mut v = f.values().to_vec();
            v.sort_by(f64::total_cmp);
            v
        };
        assert_eq!(sorted(&a), sorted(&b));
    }

    #[test]
    fn bad_parameters_are_refused() {
        let g = line(3);
        let mut rng = rng_for(0, Stream::Field);
        let bad_shape = BetaFieldParams {
            alpha: 0.0,
            ..Default::default()
        };
        assert!(matches!(
            BetaField::new(&g, &bad_shape, &mut rng),
            Err(FieldError::BadShape { .. })
        ));
        let bad_centre = BetaFieldParams {
            centre: Centre::At {
                x: f64::NAN,
                y: 0.0,
            },
            ..Default::default()
        };
        assert!(matches!(
            BetaField::new(&g, &bad_centre, &mut rng),
            Err(FieldError::BadCentre { .. })
        ));
        assert_eq!(
            BetaField::new(&line(0), &BetaFieldParams::default(), &mut rng),
            Err(FieldError::EmptyGraph)
        );
    }
}
