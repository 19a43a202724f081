//! Hand-made patrol graphs for tests and benchmarks, in one place (the crates' tests build
//! their small worlds from these instead of each copying a graph builder). Not a map
//! format: nothing here is read from a file.

use super::patrol_graph::{Edge, MapFrame, Node, PatrolGraph};

/// A frame of one 1 m pixel at the origin: graphs without an occupancy image.
pub fn unit_frame() -> MapFrame {
    MapFrame {
        image_width_px: 1,
        image_height_px: 1,
        resolution: 1.0,
        offset_x: 0.0,
        offset_y: 0.0,
    }
}

/// `n` points 1 m apart along x, from the origin.
pub fn on_a_line(n: usize) -> Vec<(f64, f64)> {
    (0..n).map(|i| (i as f64, 0.0)).collect()
}

/// A graph named `name` on `points` (metres, node `i` at `points[i]`) with edges
/// `(a, b, length_m)` (stored with `a < b`, cost = length), in the [`unit_frame`].
pub fn graph(name: &str, points: &[(f64, f64)], edges: &[(usize, usize, f64)]) -> PatrolGraph {
    let nodes = points
        .iter()
        .enumerate()
        .map(|(id, &(x, y))| Node { id, x, y })
        .collect();
    let edges = edges
        .iter()
        .map(|&(a, b, d)| Edge {
            a: a.min(b),
            b: a.max(b),
            cost_px: d,
            length_m: d,
        })
        .collect();
    PatrolGraph::new(name, unit_frame(), nodes, edges)
}

/// [`graph`] with each edge as long as the straight line between its ends.
pub fn geometric(name: &str, points: &[(f64, f64)], edges: &[(usize, usize)]) -> PatrolGraph {
    let lengths: Vec<(usize, usize, f64)> = edges
        .iter()
        .map(|&(a, b)| {
            let (p, q) = (points[a], points[b]);
            (a, b, (p.0 - q.0).hypot(p.1 - q.1))
        })
        .collect();
    graph(name, points, &lengths)
}

/// Edges `(i − 1, i, length_m)` chaining `n` nodes in order.
pub fn chain_edges(n: usize, length_m: f64) -> Vec<(usize, usize, f64)> {
    (1..n).map(|i| (i - 1, i, length_m)).collect()
}

/// A `w` × `h` grid of nodes 1 m apart (node `i` at column `i % w`, row `i / w`), each
/// joined to its right and upper neighbour by a 1 m edge, named `grid`.
pub fn grid(w: usize, h: usize) -> PatrolGraph {
    let points: Vec<(f64, f64)> = (0..w * h)
        .map(|i| ((i % w) as f64, (i / w) as f64))
        .collect();
    let mut edges = Vec::new();
    for i in 0..w * h {
        let (x, y) = (i % w, i / w);
        for (nx, ny) in [(x + 1, y), (x, y + 1)] {
            if nx < w && ny < h {
                edges.push((i, ny * w + nx, 1.0));
            }
        }
    }
    graph("grid", &points, &edges)
}

/// A chain 0 - 1 - ... - (n-1), 1 m apart along x.
pub fn chain(n: usize) -> PatrolGraph {
    graph("chain", &on_a_line(n), &chain_edges(n, 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_chain_and_a_geometric_triangle() {
        let g = chain(4);
        assert_eq!((g.node_count(), g.edge_count()), (4, 3));
        assert_eq!(g.degree(1), 2);
        let t = geometric(
            "t",
            &[(0.0, 0.0), (3.0, 0.0), (3.0, 4.0)],
            &[(2, 0), (0, 1)],
        );
        assert_eq!(
            (t.edges()[0].a, t.edges()[0].b, t.edges()[0].length_m),
            (0, 2, 5.0)
        );
    }
}
