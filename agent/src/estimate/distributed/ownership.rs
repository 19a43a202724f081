//! Who holds what: a deterministic spatial partition of the patrol graph's nodes among the
//! team, and the placement of every edge factor.
//!
//! Nodes are listed in breadth-first order (component by component, each from its lowest
//! node id, neighbours in [`PatrolGraph::neighbours`] order) and cut into `team` contiguous
//! runs of near-equal length: robot `r` owns positions `p` with `⌊p · team / n⌋ = r`. A
//! breadth-first run is a connected patch of the building, so few edges cross between owners
//! (the radio traffic per GBP round is proportional to those crossings). Every robot computes
//! the same partition from the map and the team size alone: nothing about ownership is ever
//! sent. With more robots than nodes some robots own nothing (they still measure and rank).
//!
//! The edge factor between `a` and `b` lives on the owner of its `a` end (the lower node id),
//! so an edge with both ends on one robot is entirely local.

use crate::map::{EdgeId, NodeId, PatrolGraph};

/// Owner of every node, from the map and the team size.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ownership {
    team: usize,
    owner: Vec<u16>,
}

impl Ownership {
    /// The partition of `graph` among `team` robots (`1 ≤ team ≤ 65536`, checked by the
    /// caller's parameters).
    pub fn new(graph: &PatrolGraph, team: usize) -> Ownership {
        let n = graph.node_count();
        let team = team.max(1);
        let order = bfs_order(graph);
        let mut owner = vec![0u16; n];
        for (p, &node) in order.iter().enumerate() {
            // p < n, so p · team / n < team ≤ 65536.
            owner[node] = ((p * team) / n.max(1)) as u16;
        }
        Ownership { team, owner }
    }

    pub fn team(&self) -> usize {
        self.team
    }

    pub fn owner_of_node(&self, node: NodeId) -> u16 {
        self.owner[node]
    }

    /// The robot that holds edge factor `edge` (the owner of its `a` end).
    pub fn owner_of_edge(&self, graph: &PatrolGraph, edge: EdgeId) -> u16 {
        self.owner[graph.edge(edge).a]
    }

    pub fn heap_bytes(&self) -> usize {
        self.owner.capacity() * std::mem::size_of::<u16>()
    }

    /// The nodes `robot` owns, ascending.
    pub fn nodes_of(&self, robot: u16) -> Vec<NodeId> {
        (0..self.owner.len())
            .filter(|&i| self.owner[i] == robot)
            .collect()
    }
}

/// Every node once, breadth-first per component.
fn bfs_order(graph: &PatrolGraph) -> Vec<NodeId> {
    let n = graph.node_count();
    let mut seen = vec![false; n];
    let mut order = Vec::with_capacity(n);
    for s in 0..n {
        if seen[s] {
            continue;
        }
        seen[s] = true;
        let mut head = order.len();
        order.push(s);
        while head < order.len() {
            let v = order[head];
            head += 1;
            for nb in graph.neighbours(v) {
                if !seen[nb.node] {
                    seen[nb.node] = true;
                    order.push(nb.node);
                }
            }
        }
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::embedded;

    #[test]
    fn every_node_has_one_owner_and_runs_are_balanced() {
        let graph = embedded::load("cumberland").unwrap().graph;
        for team in [1, 3, 8, 40, 100] {
            let own = Ownership::new(&graph, team);
            let mut sizes = vec![0usize; team];
            for i in 0..graph.node_count() {
                sizes[usize::from(own.owner_of_node(i))] += 1;
            }
            assert_eq!(sizes.iter().sum::<usize>(), graph.node_count());
            let n = graph.node_count();
            let (lo, hi) = (n / team, n.div_ceil(team));
            assert!(
                sizes.iter().all(|&s| s == lo || s == hi),
                "{team}: {sizes:?}"
            );
            let listed: usize = (0..team).map(|r| own.nodes_of(r as u16).len()).sum();
            assert_eq!(listed, n);
        }
    }

    #[test]
    fn chain_is_cut_into_contiguous_runs() {
        let graph = crate::map::patrol_graph::test_graphs::chain(6);
        let own = Ownership::new(&graph, 3);
        let owners: Vec<u16> = (0..6).map(|i| own.owner_of_node(i)).collect();
        assert_eq!(owners, vec![0, 0, 1, 1, 2, 2]);
        // Edge 1–2 crosses: it lives on the owner of node 1.
        let e = (0..graph.edge_count())
            .find(|&e| graph.edge(e).a == 1 && graph.edge(e).b == 2)
            .unwrap();
        assert_eq!(own.owner_of_edge(&graph, e), 0);
    }
}
