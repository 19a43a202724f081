//! The patrol graph: where the robots go and, at the same time, the GBP factor graph.
//!
//! Nodes carry positions in metres (the ROS `map` frame); edges carry the corridor length in
//! metres (`cost_px · resolution`). Parallel edges are kept as listed (the `example` map has
//! two corridors between the same vertices), so `edges()` matches patrolling_sim's edge count.

use serde::{Deserialize, Serialize};

use super::map_meta::MapMeta;

/// Index of a patrol node, `0..n` in file order.
pub type NodeId = usize;
/// Index of an undirected edge in [`PatrolGraph::edges`].
pub type EdgeId = usize;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Node {
    pub id: NodeId,
    /// Position in metres, map frame (y up).
    pub x: f64,
    pub y: f64,
}

/// An undirected edge; `a < b` except for a self-loop, which the parser refuses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Edge {
    pub a: NodeId,
    pub b: NodeId,
    /// Corridor length as listed in the file, in pixels.
    pub cost_px: f64,
    /// Corridor length in metres.
    pub length_m: f64,
}

impl Edge {
    /// The end of the edge that is not `from`.
    pub fn other(&self, from: NodeId) -> NodeId {
        if self.a == from { self.b } else { self.a }
    }
}

/// Geometry of the map image the graph was drawn on (from the graph header and the yaml).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapFrame {
    pub image_width_px: u32,
    pub image_height_px: u32,
    /// Metres per pixel.
    pub resolution: f64,
    /// Offset added to pixel coordinates × resolution to get metres.
    pub offset_x: f64,
    pub offset_y: f64,
}

/// A neighbour as seen from one node: the node across the edge and the edge itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Neighbour {
    pub node: NodeId,
    pub edge: EdgeId,
}

#[derive(Debug, Clone, PartialEq)]
pub struct PatrolGraph {
    name: String,
    frame: MapFrame,
    nodes: Vec<Node>,
    edges: Vec<Edge>,
    /// CSR adjacency: neighbours of node i are `adj[adj_start[i]..adj_start[i + 1]]`, ordered by
    /// (neighbour id, edge id) so iteration order never depends on file layout quirks.
    adj_start: Vec<usize>,
    adj: Vec<Neighbour>,
}

impl PatrolGraph {
    /// Builds a graph from validated parts. `edges` must reference existing nodes; callers that
    /// read user input go through the parser, which reports bad references with a line number.
    ///
    /// # Panics
    /// If an edge references a node id `>= nodes.len()` (a programming error, not bad input).
    pub fn new(
        name: impl Into<String>,
        frame: MapFrame,
        nodes: Vec<Node>,
        edges: Vec<Edge>,
    ) -> Self {
        let n = nodes.len();
        let mut lists: Vec<Vec<Neighbour>> = vec![Vec::new(); n];
        for (id, e) in edges.iter().enumerate() {
            assert!(e.a < n && e.b < n, "edge {id} references a missing node");
            lists[e.a].push(Neighbour {
                node: e.b,
                edge: id,
            });
            lists[e.b].push(Neighbour {
                node: e.a,
                edge: id,
            });
        }
        let mut adj_start = Vec::with_capacity(n + 1);
        let mut adj = Vec::with_capacity(2 * edges.len());
        adj_start.push(0);
        for mut l in lists {
            l.sort_by_key(|nb| (nb.node, nb.edge));
            adj.extend(l);
            adj_start.push(adj.len());
        }
        PatrolGraph {
            name: name.into(),
            frame,
            nodes,
            edges,
            adj_start,
            adj,
        }
    }

    pub fn name(&self) -> &str {
        &self.name
    }
    pub fn frame(&self) -> &MapFrame {
        &self.frame
    }
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }
    pub fn edge_count(&self) -> usize {
        self.edges.len()
    }
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }
    pub fn node(&self, id: NodeId) -> &Node {
        &self.nodes[id]
    }
    pub fn edges(&self) -> &[Edge] {
        &self.edges
    }
    pub fn edge(&self, id: EdgeId) -> &Edge {
        &self.edges[id]
    }
    /// Neighbours of `id`, by ascending neighbour id (a parallel edge appears once per edge).
    pub fn neighbours(&self, id: NodeId) -> &[Neighbour] {
        &self.adj[self.adj_start[id]..self.adj_start[id + 1]]
    }
    pub fn degree(&self, id: NodeId) -> usize {
        self.adj_start[id + 1] - self.adj_start[id]
    }
    /// The shortest edge joining `a` and `b`, if they are adjacent.
    pub fn edge_between(&self, a: NodeId, b: NodeId) -> Option<&Edge> {
        self.neighbours(a)
            .iter()
            .filter(|nb| nb.node == b)
            .map(|nb| &self.edges[nb.edge])
            .min_by(|x, y| x.length_m.total_cmp(&y.length_m))
    }
    /// Sum of all edge lengths in metres.
    pub fn total_length_m(&self) -> f64 {
        self.edges.iter().map(|e| e.length_m).sum()
    }
    /// Connected components as a label per node, labels `0..k` in order of first node.
    pub fn components(&self) -> Vec<usize> {
        let n = self.nodes.len();
        let mut label = vec![usize::MAX; n];
        let mut next = 0;
        let mut stack = Vec::new();
        for s in 0..n {
            if label[s] != usize::MAX {
                continue;
            }
            label[s] = next;
            stack.push(s);
            while let Some(v) = stack.pop() {
                for nb in self.neighbours(v) {
                    if label[nb.node] == usize::MAX {
                        label[nb.node] = next;
                        stack.push(nb.node);
                    }
                }
            }
            next += 1;
        }
        label
    }
    pub fn is_connected(&self) -> bool {
        self.components().iter().all(|&c| c == 0)
    }
    /// Euclidean distance between two nodes in metres.
    pub fn distance_m(&self, a: NodeId, b: NodeId) -> f64 {
        let (p, q) = (&self.nodes[a], &self.nodes[b]);
        (p.x - q.x).hypot(p.y - q.y)
    }
    /// The image pixel of node `id` as (column, row counted from the TOP) for an image of
    /// `image_height` rows described by `meta`; see [`MapMeta::pixel_of`] for the formula
    /// (metres first, then `col = (x − origin_x)/res`, `row = H − 1 − (y − origin_y)/res`).
    /// Going through metres matters: `move_base_arena`'s graph offset differs from its image
    /// origin. The pixel may lie outside the image; [`super::OccupancyImage::get`] checks.
    pub fn pixel_of(&self, id: NodeId, meta: &MapMeta, image_height: u32) -> (i64, i64) {
        let n = &self.nodes[id];
        meta.pixel_of(n.x, n.y, image_height)
    }
    /// The node nearest to a point (ties to the lower id).
    pub fn nearest_node(&self, x: f64, y: f64) -> Option<NodeId> {
        self.nodes
            .iter()
            .map(|n| (n.id, (n.x - x).hypot(n.y - y)))
            .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
            .map(|(id, _)| id)
    }
}

#[cfg(test)]
pub(crate) mod test_graphs {
    pub use crate::map::fixtures::chain;

    #[test]
    fn chain_adjacency() {
        let g = chain(4);
        assert_eq!(g.degree(0), 1);
        assert_eq!(g.degree(1), 2);
        assert_eq!(
            g.neighbours(1).iter().map(|n| n.node).collect::<Vec<_>>(),
            vec![0, 2]
        );
        assert!(g.is_connected());
        assert_eq!(g.total_length_m(), 3.0);
        assert_eq!(g.nearest_node(2.2, 0.3), Some(2));
    }
}
