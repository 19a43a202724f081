//! Faults of the in-process swarm: which agents are alive, paused or dead, what a paused
//! agent has not read yet, and each robot's measurement journal (the in-process stand-in for
//! the agent's on-disk journal: it survives the agent's death, the agent's state does not).
//!
//! Semantics (the multi-process world follows the same ones):
//! * events at step t act at the beginning of step t, before deliveries and movement;
//! * kill: the state machine is dropped, its robot stops where it is, messages to it are lost;
//! * restart: a fresh state machine replays the journal, then starts from the node its robot
//!   was heading to and asks its peers for the rest (anti-entropy digest);
//! * pause: the process reads nothing and decides nothing; messages to it queue up and its
//!   robot, once at its target, waits there; resume hands it the queue and the held arrival.

use serde::Serialize;
use swarmrank_agent::map::NodeId;
use swarmrank_agent::wire::Envelope;
use swarmrank_sim_world::faults::FaultAction;
use swarmrank_sim_world::world::Measurement;

/// One robot's process, as the in-process runner models it.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    Alive,
    Dead,
    Paused {
        inbox: Vec<Envelope>,
        /// The arrival the robot made while paused (at most one: it then waits).
        held: Option<Measurement>,
    },
}

/// A fault as it happened, for run.json.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AppliedFault {
    pub step: u64,
    pub action: FaultAction,
    /// Index of the `[[faults]]` entry (or `--fault` flag) it came from.
    pub spec: usize,
}

/// One journal record: robot measured `value` at `node` at `step`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Logged {
    pub step: u64,
    pub node: NodeId,
    pub value: f64,
}

#[derive(Debug)]
pub struct FaultState {
    pub status: Vec<Status>,
    pub journals: Vec<Vec<Logged>>,
    pub applied: Vec<AppliedFault>,
}

impl FaultState {
    pub fn new(agents: usize) -> FaultState {
        FaultState {
            status: vec![Status::Alive; agents],
            journals: vec![Vec::new(); agents],
            applied: Vec::new(),
        }
    }

    pub fn is_dead(&self, agent: usize) -> bool {
        matches!(self.status[agent], Status::Dead)
    }

    pub fn is_alive(&self, agent: usize) -> bool {
        matches!(self.status[agent], Status::Alive)
    }

    /// Not dead: a paused process still exists (and its radio buffers what it hears).
    pub fn exists(&self) -> Vec<bool> {
        self.status
            .iter()
            .map(|s| !matches!(s, Status::Dead))
            .collect()
    }

    pub fn log(&mut self, m: &Measurement) {
        self.journals[m.agent].push(Logged {
            step: m.step,
            node: m.node,
            value: m.value,
        });
    }

    /// Queues a message for a paused agent; false if the agent is not paused.
    pub fn hold_message(&mut self, agent: usize, env: &Envelope) -> bool {
        match &mut self.status[agent] {
            Status::Paused { inbox, .. } => {
                inbox.push(env.clone());
                true
            }
            _ => false,
        }
    }

    /// Holds a paused agent's arrival; false if the agent is not paused.
    pub fn hold_arrival(&mut self, m: &Measurement) -> bool {
        match &mut self.status[m.agent] {
            Status::Paused { held, .. } => {
                *held = Some(*m);
                true
            }
            _ => false,
        }
    }
}
