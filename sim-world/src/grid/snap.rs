//! Snapping patrol nodes onto free grid cells, and the check that the snapped cells are
//! mutually reachable under the movement rule.
//!
//! A node's own cell (the cell containing its metric position) is used when free, wherever in
//! the cell the node lies. Otherwise the
//! node moves to the free cell whose centre is nearest to its position (Euclidean; ties to the
//! lower row, then lower column), searched ring by ring outwards from its cell — a BFS through
//! all cells, walls included, since the node's own cell is a wall — up to `max_snap_m`.
//! Every move is reported so that a run's metadata can say how far the grid displaced the graph.
//!
//! Two nodes on one cell are an error (the cell size is too coarse; the world builder then
//! tries a finer one) — except for nodes whose positions coincide (closer than
//! [`COINCIDENT_M`]), which no cell size can separate: upstream `move_base_arena` lists vertices
//! 0 and 2 both at (−4, 4) m. There the higher id is displaced to the nearest free cell no other
//! node uses, and [`NodeSnap::displaced_by`] names the node it gave way to.

use swarmrank_agent::map::{NodeId, PatrolGraph};

use super::cell::Cell;
use super::distance_field::{UNREACHABLE, bfs};
use super::error::GridError;
use super::raster::Grid;

/// Where one node ended up on the grid.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeSnap {
    pub node: NodeId,
    /// The cell containing the node's metric position.
    pub original: Cell,
    /// The free cell the node uses.
    pub cell: Cell,
    /// Chebyshev distance between the two cells (0 = not moved).
    pub moved_cells: u32,
    /// Distance from the node's metric position to the centre of its cell, metres.
    pub offset_m: f64,
    /// The lower-id node at the same position that kept the cell (see the module docs).
    pub displaced_by: Option<NodeId>,
}

/// Nodes closer than this (metres) count as one position listed twice.
pub const COINCIDENT_M: f64 = 1e-3;

impl NodeSnap {
    pub fn moved(&self) -> bool {
        self.moved_cells > 0
    }
}

/// Snaps every node of `graph` onto a free cell of `grid`; errors if a node lies outside the
/// grid, has no free cell within `max_snap_m`, or shares its cell with another node.
pub fn snap_nodes(
    grid: &Grid,
    graph: &PatrolGraph,
    max_snap_m: f64,
) -> Result<Vec<NodeSnap>, GridError> {
    if graph.node_count() == 0 {
        return Err(GridError::NoNodes);
    }
    let mut snaps = Vec::with_capacity(graph.node_count());
    for n in graph.nodes() {
        let original = grid.cell_at_m(n.x, n.y).ok_or(GridError::NodeOutsideGrid {
            node: n.id,
            x: n.x,
            y: n.y,
        })?;
        let (cell, offset_m) = nearest_free(grid, original, n.x, n.y, max_snap_m, |_| true).ok_or(
            GridError::NoFreeCellNear {
                node: n.id,
                x: n.x,
                y: n.y,
                max_snap_m,
            },
        )?;
        snaps.push(NodeSnap {
            node: n.id,
            original,
            cell,
            moved_cells: original.chebyshev(cell),
            offset_m,
            displaced_by: None,
        });
    }
    // Two nodes on one cell would make them indistinguishable to the movement layer. Sorting by
    // (cell, id) puts each cell's owner (lowest id) first.
    let mut order: Vec<usize> = (0..snaps.len()).collect();
    order.sort_by_key(|&i| (snaps[i].cell, i));
    let mut displaced = Vec::new();
    let mut owner = order[0];
    for &i in &order[1..] {
        if snaps[i].cell != snaps[owner].cell {
            owner = i;
            continue;
        }
        let (a, b) = (graph.node(owner), graph.node(i));
        if (a.x - b.x).hypot(a.y - b.y) >= COINCIDENT_M {
            return Err(GridError::NodesShareCell {
                a: owner,
                b: i,
                cell: snaps[owner].cell,
            });
        }
        displaced.push((i, owner));
    }
    // Displaced nodes go last, in id order, so they never push a regular node off its cell.
    displaced.sort_unstable();
    for (i, owner) in displaced {
        let n = graph.node(i);
        let start = snaps[i].original;
        let (cell, offset_m) = nearest_free(grid, start, n.x, n.y, max_snap_m, |c| {
            snaps.iter().all(|s| s.cell != c)
        })
        .ok_or(GridError::NodesShareCell {
            a: owner,
            b: i,
            cell: snaps[i].cell,
        })?;
        let s = &mut snaps[i];
        s.cell = cell;
        s.moved_cells = start.chebyshev(cell);
        s.offset_m = offset_m;
        s.displaced_by = Some(owner);
    }
    Ok(snaps)
}

/// Refuses node cells that are not all mutually reachable (the move relation is symmetric, so
/// one BFS from the first node decides it), naming the nodes the first node cannot reach.
pub fn check_reachable(grid: &Grid, cells: &[Cell]) -> Result<(), GridError> {
    let Some(&first) = cells.first() else {
        return Err(GridError::NoNodes);
    };
    let mut dist = vec![UNREACHABLE; grid.padded_len()];
    let mut queue = Vec::new();
    bfs(grid, first, &mut dist, &mut queue)?;
    let unreachable: Vec<NodeId> = cells
        .iter()
        .enumerate()
        .filter(|(_, c)| !grid.is_free(**c) || dist[grid.index(**c)] == UNREACHABLE)
        .map(|(i, _)| i)
        .collect();
    if unreachable.is_empty() {
        Ok(())
    } else {
        Err(GridError::Unreachable {
            from: 0,
            unreachable,
        })
    }
}

/// The free cell nearest to point `(x, y)` (whose cell is `start`) that `usable` accepts, within
/// `max_m` of the point.
fn nearest_free(
    grid: &Grid,
    start: Cell,
    x: f64,
    y: f64,
    max_m: f64,
    usable: impl Fn(Cell) -> bool,
) -> Option<(Cell, f64)> {
    let s = grid.cell_m();
    let dist_to = |c: Cell| {
        let [cx, cy] = grid.centre_m(c);
        (cx - x).hypot(cy - y)
    };
    if grid.is_free(start) && usable(start) {
        // The node's own cell always wins, even if the node sits on its corner.
        let d = dist_to(start);
        return (d <= max_m.max(s)).then_some((start, d));
    }
    // Best so far: (distance, ring, cell); ties go to the inner ring, then lower row, lower col.
    let mut best: Option<(f64, i64, Cell)> = None;
    // Ring r holds the cells at Chebyshev distance r; their centres are at least (r - 0.5) cells
    // from the point, so once that exceeds the best (or the limit) no later ring can win.
    let max_r = (max_m / s + 1.0).ceil() as i64;
    for r in 1..=max_r {
        let lower = (r as f64 - 0.5) * s;
        if lower > max_m || best.is_some_and(|(d, _, _)| lower > d) {
            break;
        }
        for dr in -r..=r {
            for dc in -r..=r {
                if dr.abs().max(dc.abs()) != r {
                    continue;
                }
                let (col, row) = (i64::from(start.col) + dc, i64::from(start.row) + dr);
                if col < 0 || row < 0 || col >= i64::from(grid.width()) {
                    continue;
                }
                let c = Cell::new(col as u32, row as u32);
                if !grid.is_free(c) || !usable(c) {
                    continue;
                }
                let d = dist_to(c);
                let better = match best {
                    None => true,
                    Some((bd, br, bc)) => {
                        d < bd || (d == bd && (r, c.row, c.col) < (br, bc.row, bc.col))
                    }
                };
                if d <= max_m && better {
                    best = Some((d, r, c));
                }
            }
        }
    }
    best.map(|(d, _, c)| (c, d))
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarmrank_agent::map::fixtures;

    fn graph(points: &[(f64, f64)]) -> PatrolGraph {
        fixtures::graph("t", points, &fixtures::chain_edges(points.len(), 1.0))
    }

    #[test]
    fn a_node_on_a_wall_moves_to_the_nearest_free_cell() {
        let grid = Grid::from_ascii(
            "
            .....
            .###.
            .....
            ",
            1.0,
            [0.0, 0.0],
        )
        .unwrap();
        // Node 0 sits in the wall near its top edge; node 1 is on a free cell.
        let g = graph(&[(2.5, 1.9), (0.5, 0.5)]);
        let snaps = snap_nodes(&grid, &g, 2.0).unwrap();
        assert_eq!(snaps[0].original, Cell::new(2, 1));
        assert_eq!(snaps[0].cell, Cell::new(2, 2));
        assert!(snaps[0].moved());
        assert!((snaps[0].offset_m - 0.6).abs() < 1e-12);
        assert!(!snaps[1].moved());
        assert_eq!(snaps[1].cell, Cell::new(0, 0));
    }

    #[test]
    fn snapping_is_limited_and_nodes_outside_are_refused() {
        let grid = Grid::from_ascii("#####\n#####\n....#", 1.0, [0.0, 0.0]).unwrap();
        let g = graph(&[(2.5, 2.5)]);
        assert!(matches!(
            snap_nodes(&grid, &g, 1.0),
            Err(GridError::NoFreeCellNear { node: 0, .. })
        ));
        assert_eq!(snap_nodes(&grid, &g, 2.5).unwrap()[0].cell, Cell::new(2, 0));
        let out = graph(&[(-0.5, 0.5)]);
        assert!(matches!(
            snap_nodes(&grid, &out, 5.0),
            Err(GridError::NodeOutsideGrid { node: 0, .. })
        ));
    }

    #[test]
    fn two_nodes_on_one_cell_are_an_error() {
        let grid = Grid::from_fn(3, 3, 1.0, [0.0, 0.0], |_| true).unwrap();
        let g = graph(&[(0.5, 0.5), (1.5, 1.5), (0.9, 0.1)]);
        assert_eq!(
            snap_nodes(&grid, &g, 1.0),
            Err(GridError::NodesShareCell {
                a: 0,
                b: 2,
                cell: Cell::new(0, 0)
            })
        );
    }

    #[test]
    fn coincident_nodes_are_separated_not_refused() {
        let grid = Grid::from_fn(3, 3, 1.0, [0.0, 0.0], |_| true).unwrap();
        let g = graph(&[(1.5, 1.5), (0.5, 0.5), (1.5, 1.5)]);
        let snaps = snap_nodes(&grid, &g, 1.5).unwrap();
        assert_eq!(snaps[0].cell, Cell::new(1, 1));
        assert_eq!(snaps[0].displaced_by, None);
        assert_eq!(snaps[2].displaced_by, Some(0));
        assert_eq!(snaps[2].moved_cells, 1);
        assert_ne!(snaps[2].cell, snaps[1].cell);
        assert!(
            (snaps[2].offset_m - 1.0).abs() < 1e-12,
            "a straight neighbour is nearest"
        );
    }

    #[test]
    fn disconnected_nodes_are_named() {
        let grid = Grid::from_ascii(
            "
            ..#..
            ..#..
            ..#..
            ",
            1.0,
            [0.0, 0.0],
        )
        .unwrap();
        let cells = [
            Cell::new(0, 0),
            Cell::new(4, 2),
            Cell::new(1, 2),
            Cell::new(3, 0),
        ];
        assert_eq!(
            check_reachable(&grid, &cells),
            Err(GridError::Unreachable {
                from: 0,
                unreachable: vec![1, 3]
            })
        );
        assert!(check_reachable(&grid, &cells[..1]).is_ok());
        assert!(check_reachable(&grid, &[cells[0], cells[2]]).is_ok());
    }
}
