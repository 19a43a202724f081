//! [`GridWorld`]: the grid, the patrol nodes snapped onto it, their distance fields and the
//! agents moving on it — the API a world loop drives (`place_agents`, `set_target`, `step`).
//!
//! # Cell size
//! [`GridConfig::DEFAULT_CELL_M`] is 0.5 m: one robot (0.3–0.5 m across) per cell, and coarse
//! enough that a corridor is several cells wide. When a map does not work at the requested size
//! — two nodes share a cell, a node has no free cell nearby, or the nodes are not mutually
//! reachable (a doorway narrower than the cell closes) — the builder retries the finer sizes in
//! [`GridConfig::fallback_cell_m`] in order and keeps the first that works;
//! [`GridWorld::cell_m`] says which one was used, to be recorded in the run's metadata.
//!
//! Measured on the nine shipped maps (`tests/grid.rs`): 0.5 m serves eight of them with every
//! node on its own free cell (no node snapped) and every edge's grid path at most 1.43 × its
//! drawn length; move_base_arena falls back to 0.4 m (27 × 27 cells), because the doorway of the
//! room holding vertex 9 is about 0.5 m wide, and upstream lists its vertices 0 and 2 at the
//! same point (vertex 2 is moved to the neighbouring cell, see [`super::snap`]).

use rand::Rng;
use swarmrank_agent::map::{MapMeta, NodeId, OccupancyImage, PatrolGraph};

use super::cell::Cell;
use super::distance_field::DistanceFields;
use super::error::GridError;
use super::movement::{AgentId, MoveConfig, Movement};
use super::placement::place_agents;
use super::raster::{CellRule, Grid};
use super::snap::{NodeSnap, check_reachable, snap_nodes};

/// How to build a [`GridWorld`] from a map.
#[derive(Debug, Clone, PartialEq)]
pub struct GridConfig {
    /// Requested cell size in metres.
    pub cell_m: f64,
    /// Finer sizes tried in order when the requested one fails on geometry.
    pub fallback_cell_m: Vec<f64>,
    /// Down-sampling rule for occupancy images.
    pub rule: CellRule,
    /// How far a node may be moved to reach a free cell, metres.
    pub max_snap_m: f64,
    /// Free margin around the nodes for maps without an image, metres.
    pub open_margin_m: f64,
    pub movement: MoveConfig,
}

impl GridConfig {
    pub const DEFAULT_CELL_M: f64 = 0.5;
}

impl Default for GridConfig {
    fn default() -> Self {
        GridConfig {
            cell_m: Self::DEFAULT_CELL_M,
            fallback_cell_m: vec![0.4, 0.3, 0.25],
            rule: CellRule::DEFAULT,
            max_snap_m: 1.0,
            open_margin_m: 2.0,
            movement: MoveConfig::default(),
        }
    }
}

/// The grid world's geometry and the agents on it.
///
/// Accessors taking a node or agent id (`node_cell`, `cell_of`, `target`, ...) panic on an id
/// out of range, like slice indexing: ids come from the world and its graph. `set_target`
/// validates, since its ids come from patrol decisions.
#[derive(Debug, Clone)]
pub struct GridWorld {
    grid: Grid,
    snaps: Vec<NodeSnap>,
    node_cells: Vec<Cell>,
    fields: DistanceFields,
    movement: Movement,
    move_config: MoveConfig,
}

impl GridWorld {
    /// Snaps `graph`'s nodes onto `grid`, checks they are mutually reachable and computes the
    /// distance fields. No agents yet: call [`GridWorld::place_agents`].
    pub fn new(
        grid: Grid,
        graph: &PatrolGraph,
        max_snap_m: f64,
        move_config: MoveConfig,
    ) -> Result<Self, GridError> {
        let snaps = snap_nodes(&grid, graph, max_snap_m)?;
        let node_cells: Vec<Cell> = snaps.iter().map(|s| s.cell).collect();
        check_reachable(&grid, &node_cells)?;
        let fields = DistanceFields::compute(&grid, &node_cells)?;
        let movement = Movement::new(&grid, &fields, &[], &[], move_config)?;
        Ok(GridWorld {
            grid,
            snaps,
            node_cells,
            fields,
            movement,
            move_config,
        })
    }

    /// Builds from an occupancy image when there is one, else an open rectangle.
    pub fn build(
        graph: &PatrolGraph,
        image: Option<(&OccupancyImage, &MapMeta)>,
        config: &GridConfig,
    ) -> Result<Self, GridError> {
        let mut tried = Vec::new();
        let mut last = None;
        let sizes = std::iter::once(config.cell_m).chain(config.fallback_cell_m.iter().copied());
        for cell_m in sizes {
            let grid = match image {
                Some((img, meta)) => Grid::rasterise(img, meta, cell_m, &config.rule),
                None => Grid::open_rectangle(graph, cell_m, config.open_margin_m),
            };
            tried.push(cell_m);
            match grid.and_then(|g| GridWorld::new(g, graph, config.max_snap_m, config.movement)) {
                Ok(world) => return Ok(world),
                Err(
                    e @ (GridError::NodesShareCell { .. }
                    | GridError::NoFreeCellNear { .. }
                    | GridError::Unreachable { .. }
                    | GridError::CellLargerThanMap { .. }),
                ) => {
                    tracing::debug!(cell_m, error = %e, "grid cell size does not fit the map");
                    last = Some(e);
                }
                Err(e) => return Err(e),
            }
        }
        Err(GridError::NoWorkingCellSize {
            tried,
            last: Box::new(last.unwrap_or(GridError::NoNodes)),
        })
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }
    /// The cell size actually used, metres.
    pub fn cell_m(&self) -> f64 {
        self.grid.cell_m()
    }
    pub fn fields(&self) -> &DistanceFields {
        &self.fields
    }
    /// How every node was snapped (by node id).
    pub fn snaps(&self) -> &[NodeSnap] {
        &self.snaps
    }
    pub fn node_count(&self) -> usize {
        self.node_cells.len()
    }
    /// The cell a node stands on.
    pub fn node_cell(&self, node: NodeId) -> Cell {
        self.node_cells[node]
    }
    /// Grid steps between two nodes' cells (`None` only for unknown node ids).
    pub fn path_len(&self, from: NodeId, to: NodeId) -> Option<u32> {
        self.fields.path_len(from, to)
    }
    /// Every edge's cost in grid steps, indexed by edge id (see
    /// [`DistanceFields::edge_cost_steps`]). `graph` must be the graph the world was built from.
    pub fn edge_cost_steps(&self, graph: &PatrolGraph) -> Vec<f64> {
        self.fields.edge_cost_steps(graph)
    }

    /// Replaces all agents: agent `k` starts at `start_nodes[k]` (or the nearest free cell if
    /// taken) with that node as its target, so the first step reports the agents that stand on
    /// their start node as arrived. Returns the start cells.
    pub fn place_agents(&mut self, start_nodes: &[NodeId]) -> Result<Vec<Cell>, GridError> {
        let cells = place_agents(&self.grid, &self.node_cells, start_nodes)?;
        self.movement = Movement::new(
            &self.grid,
            &self.fields,
            &cells,
            start_nodes,
            self.move_config,
        )?;
        Ok(cells)
    }

    pub fn agent_count(&self) -> usize {
        self.movement.agent_count()
    }
    pub fn set_target(&mut self, agent: AgentId, node: NodeId) -> Result<(), GridError> {
        self.movement.set_target(&self.fields, agent, node)
    }
    pub fn target(&self, agent: AgentId) -> NodeId {
        self.movement.target(agent)
    }
    /// Takes a robot out of movement (it stays in its cell as an obstacle, never arrives) or
    /// back in; see [`Movement::set_active`].
    pub fn set_active(&mut self, agent: AgentId, active: bool) -> Result<(), GridError> {
        self.movement.set_active(agent, active)
    }
    pub fn is_active(&self, agent: AgentId) -> bool {
        self.movement.is_active(agent)
    }
    pub fn cell_of(&self, agent: AgentId) -> Cell {
        self.movement.cell_of(&self.grid, agent)
    }
    /// Centre of the agent's cell, map-frame metres (y up).
    pub fn position_m(&self, agent: AgentId) -> [f64; 2] {
        self.grid.centre_m(self.cell_of(agent))
    }
    /// Steps `agent` still needs to its target's cell on an empty grid.
    pub fn remaining_steps(&self, agent: AgentId) -> Option<u32> {
        self.fields
            .steps(&self.grid, self.target(agent), self.cell_of(agent))
    }
    /// Consecutive steps the agent has been blocked.
    pub fn blocked_steps(&self, agent: AgentId) -> u16 {
        self.movement.blocked_steps(agent)
    }

    /// One movement step for all agents; returns the agents that arrived at their target.
    pub fn step<R: Rng + ?Sized>(&mut self, rng: &mut R) -> &[AgentId] {
        self.movement.step(&self.grid, &self.fields, rng)
    }
}
