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
//!
//! Robot `r`'s run is *patch* `r`. A patch has an owner only as a function of the live set
//! ([`Ownership::reassign`], by [`super::rendezvous`]): with everyone alive patch `r` is robot
//! `r`'s; when robots are believed dead their patches move to the next live robot of each
//! patch's own order, and back when they return.

use super::rendezvous;
use crate::map::{EdgeId, NodeId, PatrolGraph};

/// Owner of every node, from the map, the team size and the live set.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ownership {
    team: usize,
    owner: Vec<u16>,
    /// The patch of every node (its owner when everyone is alive).
    patch: Vec<u16>,
    /// The owner of every patch.
    patch_owner: Vec<u16>,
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
        Ownership {
            team,
            patch: owner.clone(),
            owner,
            patch_owner: (0..team).map(|p| p as u16).collect(),
        }
    }

    /// The partition of [`Ownership::new`] among the robots believed alive (`live[r]`, one
    /// per team member): every patch to its rendezvous owner. With nobody alive the nodes keep
    /// their home owners (there is nobody to give them to).
    pub fn reassign(&mut self, live: &[bool]) {
        let patch_owner: Vec<u16> = (0..self.team)
            .map(|p| rendezvous::owner(p as u16, live).unwrap_or(p as u16))
            .collect();
        for (o, &p) in self.owner.iter_mut().zip(&self.patch) {
            *o = patch_owner[usize::from(p)];
        }
        self.patch_owner = patch_owner;
    }

    /// The owner of patch `patch` (under the live set last given to [`Ownership::reassign`]).
    pub fn owner_of_patch(&self, patch: u16) -> u16 {
        self.patch_owner
            .get(usize::from(patch))
            .copied()
            .unwrap_or(patch)
    }

    /// The patch of `node` (its owner when everyone is alive).
    pub fn patch_of_node(&self, node: NodeId) -> u16 {
        self.patch[node]
    }

    /// The backup of `node`'s patch among `live` (see [`super::rendezvous::backup`]).
    pub fn backup_of_node(&self, node: NodeId, live: &[bool]) -> Option<u16> {
        rendezvous::backup(self.patch[node], live)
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
        (self.owner.capacity() + self.patch.capacity() + self.patch_owner.capacity())
            * std::mem::size_of::<u16>()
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

    #[test]
    fn a_dead_robots_patch_moves_whole_and_comes_back() {
        let graph = embedded::load("cumberland").unwrap().graph;
        let home = Ownership::new(&graph, 8);
        let mut own = home.clone();
        let mut live = vec![true; 8];
        live[3] = false;
        own.reassign(&live);
        let heir = rendezvous::owner(3, &live).unwrap();
        for i in 0..graph.node_count() {
            let want = match home.owner_of_node(i) {
                3 => heir,
                o => o,
            };
            assert_eq!(own.owner_of_node(i), want);
            assert_eq!(own.patch_of_node(i), home.owner_of_node(i));
        }
        assert_eq!(
            own.backup_of_node(home.nodes_of(3)[0], &[true; 8]),
            Some(heir)
        );
        own.reassign(&[true; 8]);
        assert_eq!(own, home);
    }
}
