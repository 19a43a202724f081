//! A node order that keeps a sparse symmetric system narrow: reverse Cuthill–McKee (RCM).
//!
//! The model's systems `κ L + diag P` have the patrol graph's sparsity. Numbered in RCM order,
//! every edge joins nodes at most `bandwidth` positions apart, so a banded factorisation
//! ([`super::banded`]) costs O(m b²) instead of the dense O(m³): on broughton (163 nodes) b is
//! a handful, on a 100 × 100 grid about 100. The order is a pure function of the edge list
//! (ties broken by node index), so every robot numbers the same graph the same way.

use std::collections::VecDeque;

/// An order of `m` nodes and the bandwidth it gives.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BandOrder {
    /// `order[p]`: the node at position `p`.
    pub order: Vec<usize>,
    /// `position[i]`: where node `i` sits.
    pub position: Vec<usize>,
    /// max |position\[a\] − position\[b\]| over the edges (0 without edges).
    pub bandwidth: usize,
}

/// Neighbour lists (self-loops and repeated edges dropped), each sorted by (degree, index).
fn adjacency(m: usize, edges: &[(usize, usize)]) -> Vec<Vec<usize>> {
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); m];
    for &(a, b) in edges {
        if a != b && a < m && b < m {
            adj[a].push(b);
            adj[b].push(a);
        }
    }
    for list in &mut adj {
        list.sort_unstable();
        list.dedup();
    }
    let degree: Vec<usize> = adj.iter().map(Vec::len).collect();
    for list in &mut adj {
        list.sort_by_key(|&j| (degree[j], j));
    }
    adj
}

/// Breadth-first search from `start` over the nodes not `taken`: the number of levels and
/// the last level.
fn bfs(adj: &[Vec<usize>], start: usize, taken: &[bool]) -> (usize, Vec<usize>) {
    let mut seen = taken.to_vec();
    seen[start] = true;
    let mut level = vec![start];
    let mut depth = 1;
    loop {
        let mut next = Vec::new();
        for &i in &level {
            for &j in &adj[i] {
                if !seen[j] {
                    seen[j] = true;
                    next.push(j);
                }
            }
        }
        if next.is_empty() {
            return (depth, level);
        }
        depth += 1;
        level = next;
    }
}

/// A pseudo-peripheral start (George–Liu): from a low-degree node, move to a lowest-degree
/// node of the farthest level while that makes the tree deeper.
fn peripheral(adj: &[Vec<usize>], seed: usize, taken: &[bool]) -> usize {
    let probe = |s: usize| {
        let (depth, last) = bfs(adj, s, taken);
        let pick = last.iter().copied().min_by_key(|&j| (adj[j].len(), j));
        (depth, pick)
    };
    let mut best = seed;
    let (mut best_depth, mut pick) = probe(seed);
    // Each move strictly deepens the tree, so this ends within the component's diameter.
    while let Some(p) = pick {
        let (depth, next_pick) = probe(p);
        if depth <= best_depth {
            break;
        }
        (best, best_depth, pick) = (p, depth, next_pick);
    }
    best
}

/// The RCM order of `m` nodes joined by `edges` (pairs of node indices below `m`).
pub fn rcm(m: usize, edges: &[(usize, usize)]) -> BandOrder {
    let adj = adjacency(m, edges);
    let mut taken = vec![false; m];
    let mut order = Vec::with_capacity(m);
    // Components in the order of their lowest-degree, lowest-index node.
    let mut seeds: Vec<usize> = (0..m).collect();
    seeds.sort_by_key(|&i| (adj[i].len(), i));
    for seed in seeds {
        if taken[seed] {
            continue;
        }
        let start = peripheral(&adj, seed, &taken);
        let mut queue = VecDeque::from([start]);
        taken[start] = true;
        while let Some(i) = queue.pop_front() {
            order.push(i);
            for &j in &adj[i] {
                if !taken[j] {
                    taken[j] = true;
                    queue.push_back(j);
                }
            }
        }
    }
    order.reverse();
    let mut position = vec![0; m];
    for (p, &i) in order.iter().enumerate() {
        position[i] = p;
    }
    let bandwidth = edges
        .iter()
        .filter(|&&(a, b)| a < m && b < m)
        .map(|&(a, b)| position[a].abs_diff(position[b]))
        .max()
        .unwrap_or(0);
    BandOrder {
        order,
        position,
        bandwidth,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn is_permutation(o: &BandOrder, m: usize) {
        let mut seen = vec![false; m];
        for &i in &o.order {
            assert!(!seen[i]);
            seen[i] = true;
        }
        assert!(seen.iter().all(|&s| s));
        for (p, &i) in o.order.iter().enumerate() {
            assert_eq!(o.position[i], p);
        }
    }

    #[test]
    fn a_shuffled_path_gets_bandwidth_one() {
        // The path 0-5-2-4-1-3 numbered badly.
        let edges = [(0, 5), (5, 2), (2, 4), (4, 1), (1, 3)];
        let o = rcm(6, &edges);
        is_permutation(&o, 6);
        assert_eq!(o.bandwidth, 1);
    }

    #[test]
    fn a_grid_gets_its_short_side_as_bandwidth() {
        // 4 × 20 grid, numbered column-major so the natural bandwidth is 20.
        let (w, h) = (20, 4);
        let id = |x: usize, y: usize| y + h * x;
        let mut edges = Vec::new();
        for x in 0..w {
            for y in 0..h {
                if x + 1 < w {
                    edges.push((id(x, y), id(x + 1, y)));
                }
                if y + 1 < h {
                    edges.push((id(x, y), id(x, y + 1)));
                }
            }
        }
        let o = rcm(w * h, &edges);
        is_permutation(&o, w * h);
        assert!(o.bandwidth <= h + 1, "bandwidth {}", o.bandwidth);
    }

    #[test]
    fn isolated_nodes_and_several_components_are_all_ordered() {
        let edges = [(0, 1), (1, 2), (4, 5), (3, 3)];
        let o = rcm(7, &edges);
        is_permutation(&o, 7);
        assert_eq!(o.bandwidth, 1);
        assert_eq!(rcm(0, &[]).order, Vec::<usize>::new());
    }
}
