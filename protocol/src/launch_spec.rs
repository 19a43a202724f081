//! What a process of a multi-process run is told at start-up.
//!
//! The coordinator resolves the run configuration once (map, σ, start nodes, every agent's
//! parameters, the grid's edge costs) and writes one [`LaunchSpec`] file, postcard-encoded so
//! every float arrives bit for bit; the world and each agent read it. Nothing is re-derived
//! from the TOML in a child, so a child cannot disagree with the coordinator about the setup.

use serde::{Deserialize, Serialize};

use swarmrank_agent::machine::AgentParams;

/// How simulated time advances.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ClockMode {
    /// The world advances when every contacted live agent has answered, or the per-step
    /// timeout passed. `pace_hz` (if any) caps the step rate, e.g. to watch a run.
    Lockstep {
        step_timeout_ms: u64,
        pace_hz: Option<f64>,
    },
    /// The world ticks at `hz`; agents run free and broadcast to each other directly.
    Realtime { hz: f64 },
    /// The world ticks at `hz` and relays the agents' messages through its channel model and
    /// fault plan (what `launch --realtime` runs with `[comms]` or faults): a step closes at
    /// its tick whether or not every arrived agent answered (an unanswered robot waits on its
    /// node until its reply comes), and messages cross at the world's clock. Agents see
    /// lockstep frames (no `gbp` bus).
    RealtimeRelayed { hz: f64 },
}

/// What the world process needs to rebuild the coordinator's world exactly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldSpec {
    pub cell_size_m: Option<f64>,
    pub seed: u64,
    pub sigma: f64,
    pub field_alpha: f64,
    pub field_beta: f64,
    pub field_centre: Option<[f64; 2]>,
    /// The robots' localisation error: per-axis std (m) and correlation time (steps).
    pub pose_sigma_m: f64,
    pub pose_tau_steps: f64,
    pub start_nodes: Vec<usize>,
    /// Ground truth as the coordinator computed it: the world refuses to run if its own differs.
    pub truth: Vec<f64>,
}

/// The whole run, as every child process sees it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LaunchSpec {
    pub run_id: u64,
    /// Embedded map name or path, as given in the configuration (children share the cwd).
    pub map: String,
    pub agents: usize,
    pub steps: u64,
    pub trace_every: u64,
    pub clock: ClockMode,
    /// Travel time of every patrol edge in steps, from the coordinator's grid world.
    pub edge_cost_steps: Vec<f64>,
    pub world: WorldSpec,
    /// One per agent, by id.
    pub agent_params: Vec<AgentParams>,
    /// Flow control: the world stays at most this many steps ahead of the coordinator's ack.
    pub report_window: u64,
    /// The run's CGG walk (its open cycle) when the patrol uses one (CGG, or SEBS/GBS with an
    /// automatic G2): the coordinator searched for it once, so the agents do not all search
    /// for the same walk again (`None`: an agent builds it if it needs it).
    pub cgg_cycle: Option<Vec<u32>>,
}

#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error("reading {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path} is not a launch spec: {detail}")]
    Decode { path: String, detail: String },
    #[error("encoding the launch spec: {0}")]
    Encode(String),
}

impl LaunchSpec {
    pub fn to_bytes(&self) -> Result<Vec<u8>, SpecError> {
        postcard::to_allocvec(self).map_err(|e| SpecError::Encode(e.to_string()))
    }

    pub fn from_bytes(bytes: &[u8], path: &str) -> Result<LaunchSpec, SpecError> {
        postcard::from_bytes(bytes).map_err(|e| SpecError::Decode {
            path: path.to_string(),
            detail: e.to_string(),
        })
    }

    pub fn read(path: &std::path::Path) -> Result<LaunchSpec, SpecError> {
        let shown = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| SpecError::Io {
            path: shown.clone(),
            source,
        })?;
        Self::from_bytes(&bytes, &shown)
    }

    pub fn realtime(&self) -> bool {
        matches!(self.clock, ClockMode::Realtime { .. })
    }
}
