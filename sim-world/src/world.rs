//! The world process's state: the grid world with its robots, the hidden field, the sensor
//! model, and the ledger of every measurement handed out. It owns ground truth; agents only
//! ever see the noisy measurements it produces. It also carries out the world's kinds of fault
//! action: a killed agent's robot stops (inactive: no movement, no measurement), a faulty sensor
//! distorts readings.
//!
//! A robot with a pose error ([`crate::pose_error`]) stops where it believes its target node is:
//! the reading is of the field at its true position (the node's minus the error) and is
//! attributed to the node, with the localiser's variance ([`World::pose_variance`]).
//!
//! Randomness: movement conflicts draw from `Stream::Movement`, the field from `Stream::Field`,
//! sensor noise from `Stream::SensorNoise`, pose errors from `Stream::PoseError`, which
//! readings of an outlier fault are off from `Stream::SensorOutliers` — one generator each, so e.g. changing σ leaves
//! the patrol (and so the visit sequence) of a seed unchanged. A sensor fault is applied after
//! the usual single noise draw, so it never shifts the noise of other agents' readings.

use rand::RngExt;
use serde::Serialize;
use swarmrank_agent::map::{MapBundle, NodeId, PatrolGraph};
use swarmrank_agent::rng::{SimRng, Stream, rng_for};

use crate::faults::{FaultAction, SensorFault};
use crate::field::{BetaField, BetaFieldParams, FieldError, GaussianSensor, SignalField};
use crate::grid::{GridConfig, GridError, GridWorld};
use crate::pose_error::{PoseErrorError, PoseErrorParams, PoseErrors};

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
    /// The robots' localisation error (default: none).
    pub pose: PoseErrorParams,
}

#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    #[error("grid world: {0}")]
    Grid(#[from] GridError),
    #[error("signal field: {0}")]
    Field(#[from] FieldError),
    #[error("{given} start nodes for {agents} agents")]
    StartCount { given: usize, agents: usize },
    #[error("agent {agent} is outside a team of {agents}")]
    UnknownAgent { agent: usize, agents: usize },
    #[error("pose error: {0}")]
    Pose(#[from] PoseErrorError),
}

#[derive(Clone)]
pub struct World {
    grid: GridWorld,
    field: BetaField,
    truth: Vec<f64>,
    /// Node positions (metres), where a robot believes it stands when it reads.
    node_xy: Vec<(f64, f64)>,
    pose: PoseErrors,
    sensor: GaussianSensor,
    noise_rng: SimRng,
    /// Outlier draws of `SensorFault::Outliers` (only readings under that fault draw).
    outlier_rng: SimRng,
    move_rng: SimRng,
    start_nodes: Vec<NodeId>,
    step: u64,
    arrivals: Vec<Measurement>,
    ledger: Vec<Measurement>,
    /// Per ledger entry: whether a sensor fault distorted it.
    ledger_faulty: Vec<bool>,
    /// Per agent: the fault its sensor has now.
    sensor_faults: Vec<Option<SensorFault>>,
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
        let node_xy = bundle.graph.nodes().iter().map(|n| (n.x, n.y)).collect();
        Ok(World {
            grid,
            field,
            truth,
            node_xy,
            pose: PoseErrors::new(params.pose, params.seed, params.agents)?,
            sensor: GaussianSensor::new(params.sigma)?,
            noise_rng: rng_for(params.seed, Stream::SensorNoise),
            outlier_rng: rng_for(params.seed, Stream::SensorOutliers),
            move_rng: rng_for(params.seed, Stream::Movement),
            start_nodes: Vec::new(),
            step: 0,
            arrivals: Vec::new(),
            ledger: Vec::new(),
            ledger_faulty: Vec::new(),
            sensor_faults: Vec::new(),
        })
    }

    /// Travel time of every patrol edge in steps (grid path length between its node cells).
    pub fn edge_cost_steps(&self, graph: &PatrolGraph) -> Vec<f64> {
        self.grid.edge_cost_steps(graph)
    }

    pub fn place_agents(&mut self, start_nodes: &[NodeId]) -> Result<(), WorldError> {
        self.grid.place_agents(start_nodes)?;
        self.start_nodes = start_nodes.to_vec();
        self.sensor_faults = vec![None; start_nodes.len()];
        Ok(())
    }

    /// Measurements of the robots that stand exactly on their start node's cell (a robot
    /// displaced because its start cell was taken measures nothing until its first arrival).
    pub fn start_measurements(&mut self) -> Vec<Measurement> {
        let mut out = Vec::new();
        for agent in 0..self.start_nodes.len() {
            let node = self.start_nodes[agent];
            if self.grid.is_active(agent) && self.grid.cell_of(agent) == self.grid.node_cell(node) {
                let m = self.measure(agent, node);
                out.push(m);
            }
        }
        out
    }

    fn measure(&mut self, agent: usize, node: NodeId) -> Measurement {
        // One draw per reading whatever the fault, so other agents' noise stays put.
        let noise = self.sensor.noise(&mut self.noise_rng);
        let truth = self.true_value_read(agent, node);
        let fault = self.sensor_faults.get(agent).copied().flatten();
        let (value, distorted) = match fault {
            None => (truth + noise, false),
            Some(SensorFault::Outliers { rate, sigmas }) => {
                let hit: f64 = self.outlier_rng.random();
                let up: bool = self.outlier_rng.random();
                if hit < rate {
                    let size = sigmas * self.sensor.sigma();
                    (truth + noise + if up { size } else { -size }, true)
                } else {
                    (truth + noise, false)
                }
            }
            Some(f) => (f.distort(truth, noise), true),
        };
        let m = Measurement {
            step: self.step,
            agent,
            node,
            value,
        };
        self.ledger.push(m);
        self.ledger_faulty.push(distorted);
        m
    }

    /// The field where robot `agent` really stands when it believes it is at `node`: the
    /// node's value itself without a pose error (bit for bit what it always was).
    fn true_value_read(&self, agent: usize, node: NodeId) -> f64 {
        let [ex, ey] = self.pose.error(agent);
        if ex == 0.0 && ey == 0.0 {
            return self.truth[node];
        }
        let (x, y) = self.node_xy[node];
        self.field.value_at(x - ex, y - ey)
    }

    /// The per-axis pose variance (m²) robots report with every reading.
    pub fn pose_variance(&self) -> f64 {
        self.pose.params().variance()
    }

    /// Robot `agent`'s current pose error (believed minus true position), metres.
    pub fn pose_error(&self, agent: usize) -> [f64; 2] {
        self.pose.error(agent)
    }

    fn check_agent(&self, agent: usize) -> Result<(), WorldError> {
        let agents = self.sensor_faults.len();
        if agent >= agents {
            return Err(WorldError::UnknownAgent { agent, agents });
        }
        Ok(())
    }

    /// An inactive robot (its process is dead) neither moves nor measures: it stays in its
    /// cell as an obstacle. Reactivated, it drives on to its target (or a new one).
    pub fn set_active(&mut self, agent: usize, active: bool) -> Result<(), WorldError> {
        self.check_agent(agent)?;
        Ok(self.grid.set_active(agent, active)?)
    }

    pub fn is_active(&self, agent: usize) -> bool {
        self.grid.is_active(agent)
    }

    /// The fault of `agent`'s sensor from now on (`None`: healthy).
    pub fn set_sensor_fault(
        &mut self,
        agent: usize,
        fault: Option<SensorFault>,
    ) -> Result<(), WorldError> {
        self.check_agent(agent)?;
        self.sensor_faults[agent] = fault;
        Ok(())
    }

    pub fn sensor_fault(&self, agent: usize) -> Option<SensorFault> {
        self.sensor_faults.get(agent).copied().flatten()
    }

    /// Carries out the world's kinds of fault action: `Kill`/`Restart` deactivate/reactivate
    /// the robot, `SensorFault`/`SensorClear` set its sensor. Returns false for every other
    /// kind: channel kinds, and `Pause`/`Resume`, which leave the robot alone (a paused
    /// process's robot drives on to its current target and waits there).
    pub fn apply(&mut self, action: &FaultAction) -> Result<bool, WorldError> {
        match *action {
            FaultAction::Kill { agent } => self.set_active(agent, false)?,
            FaultAction::Restart { agent } => self.set_active(agent, true)?,
            FaultAction::SensorFault { agent, fault } => {
                self.set_sensor_fault(agent, Some(fault))?
            }
            FaultAction::SensorClear { agent } => self.set_sensor_fault(agent, None)?,
            _ => return Ok(false),
        }
        Ok(true)
    }

    pub fn set_target(&mut self, agent: usize, node: NodeId) -> Result<(), WorldError> {
        Ok(self.grid.set_target(agent, node)?)
    }

    /// Moves every robot one cell; returns the measurements of the robots that reached their
    /// target node this step, by ascending agent id.
    pub fn step(&mut self) -> &[Measurement] {
        self.step += 1;
        self.pose.step();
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
    /// Parallel to [`World::ledger`]: whether a sensor fault distorted that measurement.
    pub fn ledger_faulty(&self) -> &[bool] {
        &self.ledger_faulty
    }
    /// Measurements handed out per (agent, node), robot-major: index `agent * nodes + node`.
    /// Entries outside `agents × nodes` are not counted.
    pub fn ledger_counts(&self, agents: usize, nodes: usize) -> Vec<u32> {
        let mut counts = vec![0u32; agents * nodes];
        for m in &self.ledger {
            if m.agent < agents && m.node < nodes {
                counts[m.agent * nodes + m.node] += 1;
            }
        }
        counts
    }
}
