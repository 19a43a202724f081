//! The agent host: what every loop that drives an [`Agent`] for a world must do around it,
//! written once. The agent process (protocol crate, `agent_process`), the in-process runner and
//! the rover drive this type; only how frames arrive differs.
//!
//! It owns three rules:
//! * **journal before acting**: a visit's measurement goes to the [`MeasurementLog`] before
//!   the agent sees it, so no reply (and no message a peer may have got) is based on a
//!   measurement the log lacks;
//! * **de-duplication**: a visit whose step is not after the last one handled (the world
//!   re-sending an arrival it got no answer for, or one the log already holds after a restart)
//!   is not recorded again; it is answered with the robot's current target;
//! * **start after restart**: a host restored from a log replays it into a fresh agent, and
//!   a re-sent visit it cannot answer from memory (the target chosen then is gone) starts the
//!   agent afresh from that node, recording nothing.

use super::Agent;
use crate::estimate::Reading;
use crate::journal::{Journal, JournalRecord};
use crate::map::NodeId;
use crate::wire::Envelope;
use serde::{Deserialize, Serialize};

/// What the robot found when it reached a node: the host's input from its world (the
/// protocol carries it in `ToAgent::Step` as is).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Visit {
    /// Step 0: the robot stands on its start node; `value` is `None` when it was displaced
    /// from the node's cell and measured nothing.
    Start {
        node: u32,
        value: Option<f64>,
        /// Per-axis variance (m²) of the robot's believed position (0: exact).
        pose_var: f64,
    },
    /// The robot (believes it) reached its target `node` and measured `value`.
    Arrive {
        node: u32,
        value: f64,
        /// Per-axis variance (m²) of the robot's believed position (0: exact).
        pose_var: f64,
    },
}

/// Where a host appends its robot's measurements (the on-disk [`Journal`] in a process, a
/// `Vec` in process memory, `()` for none).
pub trait MeasurementLog {
    fn append(&mut self, record: &JournalRecord) -> Result<(), String>;
}

impl MeasurementLog for () {
    fn append(&mut self, _: &JournalRecord) -> Result<(), String> {
        Ok(())
    }
}

impl MeasurementLog for Vec<JournalRecord> {
    fn append(&mut self, record: &JournalRecord) -> Result<(), String> {
        self.push(*record);
        Ok(())
    }
}

impl MeasurementLog for Journal {
    fn append(&mut self, record: &JournalRecord) -> Result<(), String> {
        Journal::append(self, record).map_err(|e| e.to_string())
    }
}

/// A visit the host refused to hand to the agent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum VisitError {
    #[error("visit of node {node} outside a graph of {nodes} nodes")]
    NodeOutsideGraph { node: u32, nodes: usize },
}

pub struct AgentHost {
    agent: Agent,
    /// Step of the last visit handled (or logged before a restart).
    last_visit_step: Option<u64>,
    /// The target the agent chose at that visit (`None` after a restart, until it starts).
    current_next: Option<u32>,
    duplicate_visits: u64,
    log_errors: u64,
    outbox: Vec<Envelope>,
}

/// What a settle frame's answer tells the world besides the messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SettleAnswer {
    /// Measurements of each robot the table holds, by robot id.
    pub rows: Vec<u64>,
    /// No news was sent (see [`Agent::settle_quiet`]).
    pub quiet: bool,
}

impl AgentHost {
    pub fn new(agent: Agent) -> AgentHost {
        AgentHost {
            agent,
            last_visit_step: None,
            current_next: None,
            duplicate_visits: 0,
            log_errors: 0,
            outbox: Vec::new(),
        }
    }

    /// A fresh `agent` that replays `recovered` (a log's records, in order); visits up to the
    /// last recovered step count as handled.
    pub fn restored(agent: Agent, recovered: &[JournalRecord]) -> AgentHost {
        let mut host = AgentHost::new(agent);
        host.replay(recovered);
        host
    }

    /// Replays a log's records into the agent (before it handles anything else).
    pub fn replay(&mut self, recovered: &[JournalRecord]) {
        for r in recovered {
            let reading = Reading {
                value: r.value,
                pose_var: r.pose_var,
            };
            self.agent.replay_reading(r.node as NodeId, reading);
            self.last_visit_step = self.last_visit_step.max(Some(r.step));
        }
    }

    pub fn agent(&self) -> &Agent {
        &self.agent
    }

    /// A peer's message, decoded.
    pub fn deliver(&mut self, step: u64, env: &Envelope) {
        self.agent.on_message(step, env);
    }

    /// A peer's message as it came off the wire.
    pub fn deliver_bytes(&mut self, step: u64, bytes: &[u8]) {
        self.agent.on_bytes(step, bytes);
    }

    /// Handles the visit of a world frame (after its batch): returns the robot's next target;
    /// the messages to broadcast are in [`AgentHost::outbox`] until the next call.
    pub fn visit(
        &mut self,
        step: u64,
        visit: Visit,
        log: &mut dyn MeasurementLog,
    ) -> Result<u32, VisitError> {
        self.outbox.clear();
        let (Visit::Start { node, .. } | Visit::Arrive { node, .. }) = visit;
        let nodes = self.agent.node_count();
        if node as usize >= nodes {
            return Err(VisitError::NodeOutsideGraph { node, nodes });
        }
        if self.last_visit_step.is_some_and(|last| step <= last) {
            self.duplicate_visits += 1;
            if let Some(next) = self.current_next {
                return Ok(next);
            }
            let next = self
                .agent
                .start(step, node as NodeId, None, &mut self.outbox) as u32;
            self.current_next = Some(next);
            return Ok(next);
        }
        let next = match visit {
            Visit::Start {
                node,
                value,
                pose_var,
            } => {
                let reading = value.map(|value| Reading { value, pose_var });
                if let Some(r) = reading {
                    self.log(log, step, node, r);
                }
                self.agent
                    .start_with(step, node as NodeId, reading, &mut self.outbox)
            }
            Visit::Arrive {
                node,
                value,
                pose_var,
            } => {
                let reading = Reading { value, pose_var };
                self.log(log, step, node, reading);
                self.agent
                    .on_reading(step, node as NodeId, reading, &mut self.outbox)
            }
        } as u32;
        self.last_visit_step = Some(step);
        self.current_next = Some(next);
        Ok(next)
    }

    /// A patrol frame without a visit (after its batch): in fusion mode `gbp` the GBP
    /// messages due, as every step; nothing in the replica. The messages are in
    /// [`AgentHost::outbox`].
    pub fn tick(&mut self, step: u64) {
        self.outbox.clear();
        self.agent.tick(step, &mut self.outbox);
    }

    /// A settle frame (after its batch): anti-entropy (and, in fusion mode `gbp`, the GBP
    /// messages due) only. Returns how many measurements of each robot the table holds (its
    /// row sums) and whether the agent had no news, for the world's completeness check; the
    /// messages are in [`AgentHost::outbox`].
    pub fn settle(&mut self, step: u64) -> SettleAnswer {
        self.outbox.clear();
        self.agent.settle(step, &mut self.outbox);
        SettleAnswer {
            rows: self.agent.row_sums(),
            quiet: self.agent.settle_quiet(),
        }
    }

    /// The messages of the last visit, in send order.
    pub fn outbox(&self) -> &[Envelope] {
        &self.outbox
    }

    /// Takes the messages of the last visit.
    pub fn take_outbox(&mut self) -> Vec<Envelope> {
        std::mem::take(&mut self.outbox)
    }

    /// Clears the messages of the last visit (a frame without a visit sends nothing).
    pub fn clear_outbox(&mut self) {
        self.outbox.clear();
    }

    /// Visits answered without being handled again.
    pub fn duplicate_visits(&self) -> u64 {
        self.duplicate_visits
    }

    /// Log appends that failed; the host goes on without that durability.
    pub fn log_errors(&self) -> u64 {
        self.log_errors
    }

    fn log(&mut self, log: &mut dyn MeasurementLog, step: u64, node: u32, reading: Reading) {
        let record = JournalRecord {
            step,
            node,
            value: reading.value,
            pose_var: reading.pose_var,
        };
        if let Err(e) = log.append(&record) {
            self.log_errors += 1;
            // A full or failing disk fails every append: say so, but not every step.
            if self.log_errors.is_power_of_two() {
                tracing::warn!(
                    agent = self.agent.id(),
                    errors = self.log_errors,
                    "measurement not journaled: {e}"
                );
            }
        }
    }
}
