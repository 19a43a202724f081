//! Initial placement: agent `k` starts on its start node's cell, or — if an earlier agent took
//! that cell — on the nearest free unoccupied cell reachable from it (BFS under the movement
//! rule, neighbours in the fixed [`Dir::ALL`] order, so the result is deterministic).

use swarmrank_agent::map::NodeId;

use super::cell::{Cell, Dir};
use super::error::GridError;
use super::raster::Grid;

/// Cells for agents starting at `start_nodes` (agent `k` at `start_nodes[k]`), given each node's
/// cell in `node_cells`.
pub fn place_agents(
    grid: &Grid,
    node_cells: &[Cell],
    start_nodes: &[NodeId],
) -> Result<Vec<Cell>, GridError> {
    let mut taken = vec![false; grid.padded_len()];
    let mut seen = vec![0u32; grid.padded_len()];
    let mut queue: Vec<Cell> = Vec::new();
    let mut out = Vec::with_capacity(start_nodes.len());
    for (agent, &node) in start_nodes.iter().enumerate() {
        let &start = node_cells.get(node).ok_or(GridError::UnknownNode {
            node,
            count: node_cells.len(),
        })?;
        if !grid.is_free(start) {
            return Err(GridError::NoRoomForAgent { agent, node });
        }
        // `seen` holds the agent number + 1 of the search that visited a cell, so it is reset
        // implicitly between agents.
        let stamp = agent as u32 + 1;
        queue.clear();
        queue.push(start);
        seen[grid.index(start)] = stamp;
        let mut head = 0;
        let mut found = None;
        while head < queue.len() {
            let c = queue[head];
            head += 1;
            if !taken[grid.index(c)] {
                found = Some(c);
                break;
            }
            for d in Dir::ALL {
                if !grid.can_move(c, d) {
                    continue;
                }
                if let Some(n) = grid.neighbour(c, d) {
                    let i = grid.index(n);
                    if seen[i] != stamp {
                        seen[i] = stamp;
                        queue.push(n);
                    }
                }
            }
        }
        let cell = found.ok_or(GridError::NoRoomForAgent { agent, node })?;
        taken[grid.index(cell)] = true;
        out.push(cell);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shared_start_nodes_spread_to_the_nearest_cells() {
        let grid = Grid::from_ascii("....\n....\n.#..", 1.0, [0.0, 0.0]).unwrap();
        let nodes = [Cell::new(0, 0), Cell::new(3, 2)];
        let cells = place_agents(&grid, &nodes, &[0, 0, 0, 1]).unwrap();
        // (1,0) is a wall, so from (0,0) the BFS reaches only (0,1) (NE would cut the corner),
        // and from there N (0,2) comes first.
        assert_eq!(cells[0], Cell::new(0, 0));
        assert_eq!(cells[1], Cell::new(0, 1));
        assert_eq!(cells[2], Cell::new(0, 2));
        assert_eq!(cells[3], Cell::new(3, 2));
        let mut sorted = cells.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), 4, "distinct cells");
        assert!(cells.iter().all(|&c| grid.is_free(c)));
        // Deterministic.
        assert_eq!(place_agents(&grid, &nodes, &[0, 0, 0, 1]).unwrap(), cells);
    }

    #[test]
    fn too_many_agents_for_a_pocket_is_an_error() {
        let grid = Grid::from_ascii("..#..", 1.0, [0.0, 0.0]).unwrap();
        let nodes = [Cell::new(0, 0)];
        assert!(place_agents(&grid, &nodes, &[0, 0]).is_ok());
        assert_eq!(
            place_agents(&grid, &nodes, &[0, 0, 0]),
            Err(GridError::NoRoomForAgent { agent: 2, node: 0 })
        );
        assert!(matches!(
            place_agents(&grid, &nodes, &[1]),
            Err(GridError::UnknownNode { node: 1, .. })
        ));
    }
}
