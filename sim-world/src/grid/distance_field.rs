//! Per-node BFS distance fields: for every patrol node, the number of grid steps from every free
//! cell to the node's cell, under the movement rule (8-neighbour king moves, no corner cutting,
//! every move costs one step whether straight or diagonal).
//!
//! They are computed once when the world is built, so that a robot's next move costs a handful
//! of array reads (the movement layer descends the target's field) and a path length is a
//! single lookup. Memory is `nodes × cells × 2` bytes (cumberland at 0.5 m: 40 × 7.9 k cells ≈
//! 0.6 MB; broughton: 163 × 32 k ≈ 10 MB).

use swarmrank_agent::map::{EdgeId, NodeId, PatrolGraph};

use super::cell::Cell;
use super::error::GridError;
use super::raster::Grid;

/// Marker for a cell the node cannot be reached from (walls, padding, other components).
pub const UNREACHABLE: u16 = u16::MAX;

/// One BFS distance field per node, over the padded cell array of a [`Grid`].
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceFields {
    /// Padded cells per field.
    len: usize,
    /// `fields × len` distances, field `n` at `n * len ..`.
    dist: Vec<u16>,
    /// Padded index of each node's cell.
    node_index: Vec<usize>,
}

impl DistanceFields {
    /// Computes one field per entry of `node_cells` (each must be a free cell of `grid`).
    pub fn compute(grid: &Grid, node_cells: &[Cell]) -> Result<Self, GridError> {
        let len = grid.padded_len();
        let mut dist = vec![UNREACHABLE; len * node_cells.len()];
        let mut queue = Vec::with_capacity(grid.free_count());
        let mut node_index = Vec::with_capacity(node_cells.len());
        for (n, &cell) in node_cells.iter().enumerate() {
            let field = &mut dist[n * len..(n + 1) * len];
            bfs(grid, cell, field, &mut queue)?;
            node_index.push(grid.index(cell));
        }
        Ok(DistanceFields {
            len,
            dist,
            node_index,
        })
    }

    pub fn node_count(&self) -> usize {
        self.node_index.len()
    }

    /// Steps from `cell` to `node`'s cell, `None` if unreachable, blocked or outside the grid.
    pub fn steps(&self, grid: &Grid, node: NodeId, cell: Cell) -> Option<u32> {
        if node >= self.node_count() || !grid.contains(cell) {
            return None;
        }
        let d = self.field(node)[grid.index(cell)];
        (d != UNREACHABLE).then_some(u32::from(d))
    }

    /// Grid steps between the cells of two nodes (symmetric: the move relation is).
    pub fn path_len(&self, from: NodeId, to: NodeId) -> Option<u32> {
        let &i = self.node_index.get(from)?;
        if to >= self.node_count() {
            return None;
        }
        let d = self.field(to)[i];
        (d != UNREACHABLE).then_some(u32::from(d))
    }

    /// The grid cost of every edge of `graph` in steps, indexed by [`EdgeId`], for the patrol
    /// layer. This is the shortest grid path between the two end cells, which a robot heading
    /// for the far node takes; it can be shorter than the drawn corridor when the grid offers a
    /// more direct route (diagonal steps count one step, like straight ones). Unreachable pairs
    /// (impossible once the world validated reachability) come out as `f64::INFINITY`.
    pub fn edge_cost_steps(&self, graph: &PatrolGraph) -> Vec<f64> {
        graph
            .edges()
            .iter()
            .map(|e| self.path_len(e.a, e.b).map_or(f64::INFINITY, f64::from))
            .collect::<Vec<_>>()
    }

    /// Cost of one edge in steps (see [`DistanceFields::edge_cost_steps`]).
    pub fn edge_steps(&self, graph: &PatrolGraph, edge: EdgeId) -> Option<u32> {
        let e = graph.edges().get(edge)?;
        self.path_len(e.a, e.b)
    }

    /// The raw field of `node` over padded indices (movement hot loop).
    #[inline]
    pub(crate) fn field(&self, node: NodeId) -> &[u16] {
        &self.dist[node * self.len..(node + 1) * self.len]
    }

    /// Padded index of a node's cell.
    #[inline]
    pub(crate) fn node_index(&self, node: NodeId) -> usize {
        self.node_index[node]
    }
}

/// Breadth-first search from `source` over legal moves, writing steps into `out` (a padded
/// per-cell array, pre-filled with [`UNREACHABLE`]). `queue` is scratch space.
pub(crate) fn bfs(
    grid: &Grid,
    source: Cell,
    out: &mut [u16],
    queue: &mut Vec<u32>,
) -> Result<(), GridError> {
    queue.clear();
    if !grid.is_free(source) {
        return Ok(());
    }
    let s = grid.index(source);
    out[s] = 0;
    queue.push(s as u32);
    let mut head = 0;
    while head < queue.len() {
        let i = queue[head] as usize;
        head += 1;
        let next = out[i] + 1;
        if next == UNREACHABLE {
            return Err(GridError::DistanceOverflow {
                max: u32::from(UNREACHABLE) - 1,
            });
        }
        let moves = grid.moves_at(i);
        for d in 0..8 {
            if moves & (1 << d) != 0 {
                let j = grid.step_index(i, d);
                if out[j] == UNREACHABLE {
                    out[j] = next;
                    queue.push(j as u32);
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::cell::Dir;

    /// Bellman-Ford style relaxation straight from the move rule, independent of the BFS.
    fn brute_force(grid: &Grid, source: Cell) -> Vec<Vec<Option<u32>>> {
        let (w, h) = (grid.width(), grid.height());
        let mut d = vec![vec![None; w as usize]; h as usize];
        d[source.row as usize][source.col as usize] = Some(0);
        loop {
            let mut changed = false;
            for row in 0..h {
                for col in 0..w {
                    let c = Cell::new(col, row);
                    if !grid.is_free(c) {
                        continue;
                    }
                    for dir in Dir::ALL {
                        let Some(n) = grid.neighbour(c, dir) else {
                            continue;
                        };
                        let corner_ok = dir.components().is_none_or(|(a, b)| {
                            grid.neighbour(c, a).is_some_and(|x| grid.is_free(x))
                                && grid.neighbour(c, b).is_some_and(|x| grid.is_free(x))
                        });
                        if !grid.is_free(n) || !corner_ok {
                            continue;
                        }
                        if let Some(dn) = d[n.row as usize][n.col as usize] {
                            let cand = dn + 1;
                            let cur = &mut d[row as usize][col as usize];
                            if cur.is_none_or(|v| cand < v) {
                                *cur = Some(cand);
                                changed = true;
                            }
                        }
                    }
                }
            }
            if !changed {
                return d;
            }
        }
    }

    #[test]
    fn bfs_matches_brute_force_on_a_small_maze() {
        let grid = Grid::from_ascii(
            "
            ..#.....
            .##.##.#
            ....#...
            #.#.#.#.
            ..#...#.
            .#..#...
            ",
            1.0,
            [0.0, 0.0],
        )
        .unwrap();
        let nodes = [
            Cell::new(0, 0),
            Cell::new(7, 0),
            Cell::new(3, 5),
            Cell::new(7, 5),
        ];
        let f = DistanceFields::compute(&grid, &nodes).unwrap();
        for (n, &src) in nodes.iter().enumerate() {
            let bf = brute_force(&grid, src);
            for row in 0..grid.height() {
                for col in 0..grid.width() {
                    let c = Cell::new(col, row);
                    assert_eq!(
                        f.steps(&grid, n, c),
                        bf[row as usize][col as usize],
                        "node {n} cell {c}"
                    );
                }
            }
        }
        assert_eq!(f.path_len(0, 0), Some(0));
        assert_eq!(f.path_len(0, 1), f.path_len(1, 0));
    }

    #[test]
    fn diagonal_steps_cost_one_and_walls_cost_detours() {
        let open = Grid::from_fn(6, 6, 1.0, [0.0, 0.0], |_| true).unwrap();
        let f = DistanceFields::compute(&open, &[Cell::new(0, 0)]).unwrap();
        assert_eq!(f.steps(&open, 0, Cell::new(5, 5)), Some(5));
        assert_eq!(f.steps(&open, 0, Cell::new(5, 2)), Some(5));
        // A pinch point that only a corner cut could pass is impassable.
        let pinch = Grid::from_ascii(".#\n#.", 1.0, [0.0, 0.0]).unwrap();
        let f = DistanceFields::compute(&pinch, &[Cell::new(0, 0)]).unwrap();
        assert_eq!(f.steps(&pinch, 0, Cell::new(1, 1)), None);
        assert_eq!(f.steps(&pinch, 0, Cell::new(0, 1)), None, "wall");
        assert_eq!(f.steps(&pinch, 3, Cell::new(0, 0)), None, "no such node");
    }

    #[test]
    fn unreachable_pairs_are_none() {
        let g = Grid::from_ascii("..#..", 1.0, [0.0, 0.0]).unwrap();
        let f = DistanceFields::compute(&g, &[Cell::new(0, 0), Cell::new(4, 0)]).unwrap();
        assert_eq!(f.path_len(0, 1), None);
        assert_eq!(f.path_len(1, 1), Some(0));
    }
}
