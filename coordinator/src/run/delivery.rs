//! How the in-process driver hands a step's batch to its robots: in fusion mode `gbp`, each
//! robot only the envelopes that concern it ([`audience`]); in mode `replica` every envelope
//! to every robot.
//!
//! The world core decides what reaches whom (the channel's seeded loss and range draws are
//! made there, unchanged); this only skips, per receiver, the envelopes whose every item is
//! addressed to other robots, which that receiver would take as "not mine" without changing
//! anything. On the ideal channel one batch is shared by the whole team, so the envelopes'
//! audiences are worked out once per step and each robot walks its own list: a robot-step
//! costs what concerns the robot, not the team's whole traffic. The world process delivers
//! everything (each agent is its own process), and `run` = `launch --lockstep` still holds
//! byte for byte.

use std::sync::Arc;

use swarmrank_agent::estimate::distributed::{Audience, Ownership, audience};
use swarmrank_agent::map::PatrolGraph;
use swarmrank_agent::wire::Envelope;
use swarmrank_sim_world::world_core::Batch;

/// The per-receiver envelope lists of the last shared batch.
struct SharedLists {
    step: u64,
    batch: *const Envelope,
    len: usize,
    /// Per receiver: indices into the batch, in batch order.
    lists: Vec<Vec<u32>>,
}

pub struct Delivery {
    /// `None` in mode `replica` (everything concerns everyone).
    ownership: Option<Ownership>,
    team: usize,
    shared: Option<SharedLists>,
}

impl Delivery {
    /// The delivery of a team of `team` on `graph` (the run's map), in mode `gbp` or not.
    pub fn new(graph: &PatrolGraph, team: usize, gbp: bool) -> Delivery {
        Delivery {
            ownership: gbp.then(|| Ownership::new(graph, team)),
            team,
            shared: None,
        }
    }

    /// Calls `deliver` with every envelope of `batch` (given at `step`) that concerns robot
    /// `receiver`, in batch order.
    pub fn each(
        &mut self,
        graph: &PatrolGraph,
        step: u64,
        receiver: usize,
        batch: &Batch,
        mut deliver: impl FnMut(&Envelope),
    ) {
        let Some(own) = &self.ownership else {
            batch.as_slice().iter().for_each(deliver);
            return;
        };
        match batch {
            Batch::Own(envs) => {
                for env in envs {
                    if concerns(&audience(own, graph, env), receiver) {
                        deliver(env);
                    }
                }
            }
            Batch::Shared(all) => {
                let stale = self.shared.as_ref().is_none_or(|s| {
                    s.step != step || s.batch != all.as_ptr() || s.len != all.len()
                });
                if stale {
                    self.shared = Some(lists(own, graph, self.team, step, all));
                }
                if let Some(s) = &self.shared
                    && let Some(list) = s.lists.get(receiver)
                {
                    for &k in list {
                        deliver(&all[k as usize]);
                    }
                }
            }
        }
    }
}

fn concerns(a: &Audience, receiver: usize) -> bool {
    match a {
        Audience::Everyone => true,
        Audience::Robots(r) => r.binary_search(&(receiver as u16)).is_ok(),
    }
}

/// Every receiver's list of the envelopes of `all` that concern it.
fn lists(
    own: &Ownership,
    graph: &PatrolGraph,
    team: usize,
    step: u64,
    all: &Arc<[Envelope]>,
) -> SharedLists {
    let mut lists: Vec<Vec<u32>> = vec![Vec::new(); team];
    for (k, env) in all.iter().enumerate() {
        match audience(own, graph, env) {
            Audience::Everyone => lists.iter_mut().for_each(|l| l.push(k as u32)),
            Audience::Robots(robots) => {
                for r in robots {
                    if let Some(l) = lists.get_mut(usize::from(r)) {
                        l.push(k as u32);
                    }
                }
            }
        }
    }
    SharedLists {
        step,
        batch: all.as_ptr(),
        len: all.len(),
        lists,
    }
}
