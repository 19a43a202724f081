//! The coordinator's part of a fault plan: carrying out the process faults the world asks for,
//! and the end-of-run accounts (which faults happened, the ledger check).
//!
//! The world is the clock: at the start of step T it sends [`ToCoordinator::Control`] and
//! waits. Here:
//! * kill: SIGKILL, reap, and the agent is left out of the metrics from step T on (the caller
//!   cleans up its dead iceoryx2 node at once);
//! * restart: the same command line again (same spec, prefix and `--state-dir`, so the agent
//!   replays its journal); it counts again from step T on;
//! * pause / resume: SIGSTOP / SIGCONT.
//!
//! [`ToCoordinator::Control`]: swarmrank_protocol::frames::ToCoordinator::Control

use std::path::Path;

use serde::Serialize;
use swarmrank_protocol::frames::{AppliedFault as WorldApplied, ControlRequest, WorldSummary};
use swarmrank_sim_world::faults::{FaultAction, FaultPlan};

use super::children::{Children, Role, libc_sig};
use super::collector::Collector;
use crate::run::AppliedFault;
use crate::run::ledger::{Holders, LedgerReport};
use swarmrank_sim_world::world_core::{EventOutcome, SettleReport, applied_faults};

/// Journal durability of launched agents: a SIGKILL is a process crash, which loses nothing
/// under `never` (the OS keeps the written pages); a machine crash is not simulated.
pub const FSYNC_POLICY: &str = "never";

/// One process fault the world asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AgentCommand {
    pub step: u64,
    pub agent: u16,
    pub request: ControlRequest,
}

/// A process fault as the coordinator carried it out (run.json, per agent).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ProcessFault {
    pub step: u64,
    pub request: ControlRequest,
    pub ok: bool,
}

/// Whether agents must journal: some agent may be restarted.
pub fn needs_journal(plan: &FaultPlan) -> bool {
    plan.events()
        .iter()
        .any(|e| matches!(e.action, FaultAction::Restart { .. }))
}

/// Carries out `cmd` on the agent's process; true when done.
pub fn carry_out(
    cmd: &AgentCommand,
    kids: &mut Children,
    agent_bin: &Path,
    agent_args: &dyn Fn(usize) -> Vec<String>,
    collector: &mut Collector,
) -> bool {
    let role = Role::Agent(cmd.agent);
    let a = usize::from(cmd.agent);
    match cmd.request {
        ControlRequest::Kill => {
            let ok = kids.kill_now(role);
            collector.mark_dead_from(a, cmd.step);
            ok
        }
        ControlRequest::Restart => {
            if kids.running_role(role) {
                return false;
            }
            match kids.spawn(role, agent_bin, &agent_args(a)) {
                Ok(_) => {
                    collector.revive(a, cmd.step);
                    true
                }
                Err(e) => {
                    eprintln!("swarmrank launch: restarting agent {a}: {e:#}");
                    false
                }
            }
        }
        ControlRequest::Pause => kids.signal_role(role, libc_sig::STOP),
        ControlRequest::Resume => kids.signal_role(role, libc_sig::CONT),
    }
}

/// The world's executed events as the run report lists them (`swarmrank run`'s form).
pub fn applied(plan: &FaultPlan, done: &[WorldApplied]) -> Vec<AppliedFault> {
    let outcomes: Vec<EventOutcome> = done
        .iter()
        .map(|f| EventOutcome {
            step: f.step,
            event: f.event as usize,
            ok: f.ok,
        })
        .collect();
    applied_faults(plan, &outcomes)
}

/// The ledger check over the agents alive at the end, if the world sent its ledger and every
/// one of them its table.
pub fn ledger(
    done: &WorldSummary,
    tables: &[Option<Vec<u32>>],
    alive_at_end: &[bool],
    holders: &Holders,
) -> Option<LedgerReport> {
    if done.ledger.is_empty() {
        return None;
    }
    let mut checked = Vec::new();
    for (a, alive) in alive_at_end.iter().enumerate() {
        if !alive {
            continue;
        }
        checked.push((a, tables.get(a)?.clone()?));
    }
    let settle = (done.settle_steps > 0).then_some(SettleReport {
        steps: done.settle_steps,
        pending_at_stop: done.measurements_pending_at_stop,
        unchecked_at_stop: done.pending_unchecked_agents.clone(),
        complete: false,
    });
    Some(LedgerReport::check_held(&done.ledger, &checked, holders).with_settle(settle))
}
