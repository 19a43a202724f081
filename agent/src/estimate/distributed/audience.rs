//! Which robots a message can change anything for, in fusion mode `gbp`: what lets a driver
//! that holds every robot (the in-process run) hand each one only what concerns it, instead
//! of every robot handling every broadcast (O(robots²) per round).
//!
//! A GBP item is addressed by the ownership rule ([`super::ownership`]): a measurement factor
//! and a factor → variable message to the owner of their node, a variable → factor message
//! to the holder of its edge factor. Any other robot takes such an item as "not mine" and
//! changes nothing (no state, no estimate, no counter the run reports). A message concerns
//! everyone when it is not a GBP message (a visit, or the other mode's statistics: counted
//! as refused), says hello (every peer re-queues what it owes the sender), carries a belief
//! (every robot ranks that node) or an item this module cannot vouch for (one a receiver
//! would refuse and count, or a kind it does not know): such messages go to every robot as
//! before, so what each robot ends up holding is exactly what full delivery gives.

use super::ownership::Ownership;
use crate::estimate::model::check_unary;
use crate::map::PatrolGraph;
use crate::wire::{Envelope, GbpItem, Payload};

/// Who a message is for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Audience {
    /// Every robot.
    Everyone,
    /// Only these robots, ascending, without repeats (possibly none).
    Robots(Vec<u16>),
}

/// The robots `env` concerns under `ownership` on `graph`.
pub fn audience(ownership: &Ownership, graph: &PatrolGraph, env: &Envelope) -> Audience {
    let Payload::Gbp { hello, items } = &env.payload else {
        return Audience::Everyone;
    };
    let sender = env.header.sender;
    if *hello || usize::from(sender) >= ownership.team() {
        return Audience::Everyone;
    }
    let mut robots = Vec::new();
    for item in items {
        match addressee(ownership, graph, sender, item) {
            Some(r) => robots.push(r),
            None => return Audience::Everyone,
        }
    }
    robots.sort_unstable();
    robots.dedup();
    Audience::Robots(robots)
}

/// The one robot a well-formed item is for; `None` when it concerns everyone (a belief) or
/// might be refused (then every receiver must see it, to count it).
fn addressee(
    ownership: &Ownership,
    graph: &PatrolGraph,
    sender: u16,
    item: &GbpItem,
) -> Option<u16> {
    let n = graph.node_count();
    match *item {
        GbpItem::Unary {
            node,
            count,
            prec,
            sum,
        } => {
            let node = usize::from(node);
            let fine = node < n && count > 0 && prec > 0.0 && check_unary(node, prec, sum).is_ok();
            fine.then(|| ownership.owner_of_node(node))
        }
        GbpItem::ToFactor {
            edge,
            node,
            eta,
            lam,
        } => edge_addressee(ownership, graph, sender, edge, node, [eta, lam], false),
        GbpItem::ToVariable {
            edge,
            node,
            eta,
            lam,
        } => edge_addressee(ownership, graph, sender, edge, node, [eta, lam], true),
        GbpItem::Belief { .. } => None,
    }
}

/// The receiver of a well-formed edge message: the owner of `node` for a factor → variable
/// message, the holder of the factor for a variable → factor one.
fn edge_addressee(
    ownership: &Ownership,
    graph: &PatrolGraph,
    sender: u16,
    edge: u32,
    node: u16,
    m: [f64; 2],
    to_variable: bool,
) -> Option<u16> {
    let (edge, node) = (edge as usize, usize::from(node));
    if edge >= graph.edge_count() || !m[0].is_finite() || !(m[1].is_finite() && m[1] >= 0.0) {
        return None;
    }
    let g = graph.edge(edge);
    if node != g.a && node != g.b {
        return None;
    }
    let (computes, receives) = if to_variable {
        (
            ownership.owner_of_edge(graph, edge),
            ownership.owner_of_node(node),
        )
    } else {
        (
            ownership.owner_of_node(node),
            ownership.owner_of_edge(graph, edge),
        )
    };
    (computes == sender).then_some(receives)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::patrol_graph::test_graphs::chain;
    use crate::wire::{Header, PROTOCOL_VERSION};

    fn env(sender: u16, hello: bool, items: Vec<GbpItem>) -> Envelope {
        Envelope {
            header: Header {
                version: PROTOCOL_VERSION,
                run_id: 1,
                sender,
                seq: 0,
                step: 1,
            },
            payload: Payload::Gbp { hello, items },
        }
    }

    #[test]
    fn items_go_to_their_owner_and_beliefs_hellos_and_doubtful_items_to_everyone() {
        // Chain 0–1–2–3–4–5 among 3 robots: robot r owns 2r and 2r + 1.
        let graph = chain(6);
        let own = Ownership::new(&graph, 3);
        let edge = |a: usize, b: usize| {
            (0..graph.edge_count())
                .find(|&e| graph.edge(e).a == a && graph.edge(e).b == b)
                .unwrap() as u32
        };
        let unary = |node: u16| GbpItem::Unary {
            node,
            count: 1,
            prec: 1.0,
            sum: 0.5,
        };
        let e = env(0, false, vec![unary(5), unary(2), unary(3)]);
        assert_eq!(audience(&own, &graph, &e), Audience::Robots(vec![1, 2]));
        // Edge 1–2 is held by robot 0 (owner of 1); its message to node 2 goes to robot 1,
        // and robot 1's message from node 2 to the factor goes to robot 0.
        let to_var = GbpItem::ToVariable {
            edge: edge(1, 2),
            node: 2,
            eta: 0.1,
            lam: 1.0,
        };
        assert_eq!(
            audience(&own, &graph, &env(0, false, vec![to_var])),
            Audience::Robots(vec![1])
        );
        let to_factor = GbpItem::ToFactor {
            edge: edge(1, 2),
            node: 2,
            eta: 0.1,
            lam: 1.0,
        };
        assert_eq!(
            audience(&own, &graph, &env(1, false, vec![to_factor])),
            Audience::Robots(vec![0])
        );
        // Sent by a robot that does not compute it: refused by all, so seen by all.
        assert_eq!(
            audience(&own, &graph, &env(2, false, vec![to_factor])),
            Audience::Everyone
        );
        let belief = GbpItem::Belief {
            node: 0,
            eta: 0.0,
            lam: 1.0,
        };
        assert_eq!(
            audience(&own, &graph, &env(0, false, vec![unary(2), belief])),
            Audience::Everyone
        );
        assert_eq!(
            audience(&own, &graph, &env(0, true, vec![])),
            Audience::Everyone
        );
        let bad = GbpItem::Unary {
            node: 9,
            count: 1,
            prec: 1.0,
            sum: 0.0,
        };
        assert_eq!(
            audience(&own, &graph, &env(0, false, vec![bad])),
            Audience::Everyone
        );
        assert_eq!(
            audience(&own, &graph, &env(0, false, vec![])),
            Audience::Robots(vec![])
        );
    }
}
