//! The world process's state: the grid world with its robots, the hidden field, the sensor
//! model, and the ledger of every measurement handed out. It owns ground truth; agents only
//! ever see the noisy measurements it produces.
//!
//! Randomness: movement conflicts draw from `Stream::Movement`, the field from `Stream::Field`,
//! sensor noise from `Stream::SensorNoise` — one generator each, so e.g. changing σ leaves
//! the patrol (and so the visit sequence) of a seed unchanged.

use serde::Serialize;
use swarmrank_agent::map::{MapBundle, NodeId, PatrolGraph};
use swarmrank_agent::rng::{SimRng, Stream, rng_for};

use crate::field::{BetaField, BetaFieldParams, FieldError, GaussianSensor, SignalField};
use crate::grid::{GridConfig, GridError, GridWorld};

/// One measurement: robot `agent` reached `node` at `step` and read `value`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Measurement {
    pub step: u64,
    pub agent: usize,
    pub node: NodeId,
    pub value: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct WorldParams {
    /// Grid cell size in metres (`None`: [`GridConfig::DEFAULT_CELL_M`] with its fallbacks).
    pub cell_size_m: Option<f64>,
    pub agents: usize,
    pub seed: u64,
    /// Sensor noise σ.
    pub sigma: f64,
    pub field: BetaFieldParams,
}

#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    #[error("grid world: {0}")]
    Grid(#[from] GridError),
    #[error("signal field: {0}")]
    Field(#[from] FieldError),
    #[error("{given} start nodes for {agents} agents")]
    StartCount { given: usize, agents: usize },
}

pub struct World {
    grid: GridWorld,
    field: BetaField,
    truth: Vec<f64>,
    sensor: GaussianSensor,
    noise_rng: SimRng,
    move_rng: SimRng,
    start_nodes: Vec<NodeId>,
    step: u64,
    arrivals: Vec<Measurement>,
    ledger: Vec<Measurement>,
}

impl World {
    /// Builds the grid and draws the field. Robots are placed by [`World::place_agents`]
    /// once the caller has chosen start nodes (which may depend on the grid's edge costs).
    pub fn new(bundle: &MapBundle, params: WorldParams) -> Result<World, WorldError> {
        let mut cfg = GridConfig::default();
        if let Some(c) = params.cell_size_m {
            cfg.cell_m = c;
            cfg.fallback_cell_m.retain(|&f| f < c);
        }
        let image = bundle.image.as_ref().map(|img| (img, &bundle.meta));
        let grid = GridWorld::build(&bundle.graph, image, &cfg)?;
        let field = BetaField::new(
            &bundle.graph,
            &params.field,
            &mut rng_for(params.seed, Stream::Field),
        )?;
        let truth = field.ground_truth();
        Ok(World {
            grid,
            field,
            truth,
            sensor: GaussianSensor::new(params.sigma)?,
            noise_rng: rng_for(params.seed, Stream::SensorNoise),
            move_rng: rng_for(params.seed, Stream::Movement),
            start_nodes: Vec::new(),
            step: 0,
            arrivals: Vec::new(),
            ledger: Vec::new(),
        })
    }

    /// Travel time of every patrol edge in steps (grid path length between its node cells).
    pub fn edge_cost_steps(&self, graph: &PatrolGraph) -> Vec<f64> {
        self.grid.edge_cost_steps(graph)
    }

    pub fn place_agents(&mut self, start_nodes: &[NodeId]) -> Result<(), WorldError> {
        self.grid.place_agents(start_nodes)?;
        self.start_nodes = start_nodes.to_vec();
        Ok(())
    }

    /// Measurements of the robots that stand exactly on their start node's cell (a robot
    /// displaced because its start cell was taken measures nothing until its first arrival).
    pub fn start_measurements(&mut self) -> Vec<Measurement> {
        let mut out = Vec::new();
        for agent in 0..self.start_nodes.len() {
            let node = self.start_nodes[agent];
            if self.grid.cell_of(agent) == self.grid.node_cell(node) {
                let m = self.measure(agent, node);
                out.push(m);
            }
        }
        out
    }

    fn measure(&mut self, agent: usize, node: NodeId) -> Measurement {
        let value = self.sensor.measure(self.truth[node], &mut self.noise_rng);
        let m = Measurement {
            step: self.step,
            agent,
            node,
            value,
        };
        self.ledger.push(m);
        m
    }

    pub fn set_target(&mut self, agent: usize, node: NodeId) -> Result<(), WorldError> {
        Ok(self.grid.set_target(agent, node)?)
    }

    /// Moves every robot one cell; returns the measurements of the robots that reached their
    /// target node this step, by ascending agent id.
    pub fn step(&mut self) -> &[Measurement] {
        self.step += 1;
        let arrived: Vec<usize> = self.grid.step(&mut self.move_rng).to_vec();
        self.arrivals.clear();
        for agent in arrived {
            let node = self.grid.target(agent);
            let m = self.measure(agent, node);
            self.arrivals.push(m);
        }
        &self.arrivals
    }

    pub fn now(&self) -> u64 {
        self.step
    }
    pub fn truth(&self) -> &[f64] {
        &self.truth
    }
    pub fn field(&self) -> &BetaField {
        &self.field
    }
    pub fn grid(&self) -> &GridWorld {
        &self.grid
    }
    pub fn position_m(&self, agent: usize) -> [f64; 2] {
        self.grid.position_m(agent)
    }
    pub fn target(&self, agent: usize) -> NodeId {
        self.grid.target(agent)
    }
    /// Every measurement handed out, in order.
    pub fn ledger(&self) -> &[Measurement] {
        &self.ledger
    }
}
