//! Shortest closed covering walks: the metric closure of a patrol graph and a TSP tour on it.
//!
//! A closed walk that visits every node of a graph induces a tour of the nodes (in order of
//! first visit) on the *metric closure* (complete graph of shortest-path distances) that is no
//! longer than the walk; conversely a tour expands, edge by edge, into a closed walk of exactly
//! its length. So the shortest covering closed walk is an optimal TSP tour of the metric closure,
//! expanded back into graph edges.
//!
//! [`covering_walk`] first strips the trees hanging off the graph's 2-core: every edge of such a
//! tree is a bridge, which any covering closed walk crosses at least twice, and a depth-first
//! excursion crosses each exactly twice, so those parts are optimal by construction. Only the
//! 2-core goes to the TSP: Floyd–Warshall closure with next-hop reconstruction, nearest-neighbour
//! tours from every node, 2-opt and Or-opt local search, then an iterated local search with
//! double-bridge kicks. Every kick comes from a generator with a fixed seed, so the result is a
//! pure function of the input.

use rand::{RngExt, SeedableRng};

use crate::rng::SimRng;

/// Improvements smaller than this (in the weight unit) are ignored, so float noise cannot make
/// the local search cycle.
const EPS: f64 = 1e-9;
/// Most nearest-neighbour starting tours tried (each then locally optimised).
const MAX_STARTS: usize = 12;
/// Seed of the kick generator. Fixed: every robot must compute the same walk.
const KICK_SEED: u64 = 0x05EE_DC66;

/// All-pairs shortest paths of an undirected weighted graph with `n` nodes.
#[derive(Debug, Clone)]
pub(crate) struct MetricClosure {
    n: usize,
    dist: Vec<f64>,
    /// `next[i * n + j]`: first hop from `i` on a shortest path to `j` (`usize::MAX` if none).
    next: Vec<usize>,
}

impl MetricClosure {
    /// `edges` yields `(a, b, weight)`; parallel edges keep the lightest.
    pub(crate) fn new(n: usize, edges: impl IntoIterator<Item = (usize, usize, f64)>) -> Self {
        let mut dist = vec![f64::INFINITY; n * n];
        let mut next = vec![usize::MAX; n * n];
        for i in 0..n {
            dist[i * n + i] = 0.0;
            next[i * n + i] = i;
        }
        for (a, b, w) in edges {
            if a == b {
                continue;
            }
            if w < dist[a * n + b] {
                dist[a * n + b] = w;
                dist[b * n + a] = w;
                next[a * n + b] = b;
                next[b * n + a] = a;
            }
        }
        for k in 0..n {
            for i in 0..n {
                let dik = dist[i * n + k];
                if !dik.is_finite() {
                    continue;
                }
                for j in 0..n {
                    let cand = dik + dist[k * n + j];
                    if cand < dist[i * n + j] {
                        dist[i * n + j] = cand;
                        next[i * n + j] = next[i * n + k];
                    }
                }
            }
        }
        MetricClosure { n, dist, next }
    }

    pub(crate) fn dist(&self, i: usize, j: usize) -> f64 {
        self.dist[i * self.n + j]
    }

    /// Nodes of a shortest path from `i` to `j`, both ends included (`[i]` if `i == j`), or
    /// `None` if `j` is unreachable.
    pub(crate) fn path(&self, i: usize, j: usize) -> Option<Vec<usize>> {
        if !self.dist(i, j).is_finite() {
            return None;
        }
        let mut out = vec![i];
        let mut at = i;
        while at != j {
            at = self.next[at * self.n + j];
            out.push(at);
        }
        Some(out)
    }
}

/// Length of the closed tour `t` (last node back to the first).
pub(crate) fn tour_cost(d: &MetricClosure, t: &[usize]) -> f64 {
    if t.len() < 2 {
        return 0.0;
    }
    let closing = d.dist(t[t.len() - 1], t[0]);
    t.windows(2).map(|w| d.dist(w[0], w[1])).sum::<f64>() + closing
}

/// A near-optimal tour of all `d.n` nodes, starting with node 0. Deterministic.
pub(crate) fn best_tour(d: &MetricClosure) -> Vec<usize> {
    let n = d.n;
    if n <= 3 {
        return (0..n).collect();
    }
    let mut best: Vec<usize> = Vec::new();
    let mut best_cost = f64::INFINITY;
    // Nearest-neighbour starts spread over the node ids (all of them on small cores).
    let starts = n.min(MAX_STARTS);
    for s in (0..starts).map(|k| k * n / starts) {
        let mut t = nearest_neighbour(d, s);
        local_search(d, &mut t);
        let c = tour_cost(d, &t);
        if c < best_cost - EPS {
            best_cost = c;
            best = t;
        }
    }
    // Iterated local search: kick the incumbent with a double bridge, re-optimise, keep if
    // shorter. The budget shrinks with n so large maps stay fast (one kick costs O(n^2)).
    let kicks = (3_000 / n).clamp(20, 150);
    let mut rng = SimRng::seed_from_u64(KICK_SEED);
    for _ in 0..kicks {
        let mut t = double_bridge(&best, &mut rng);
        local_search(d, &mut t);
        let c = tour_cost(d, &t);
        if c < best_cost - EPS {
            best_cost = c;
            best = t;
        }
    }
    let zero = best.iter().position(|&v| v == 0).unwrap_or(0);
    best.rotate_left(zero);
    best
}

/// Greedy tour from `start`: always go to the nearest unvisited node (ties to the lower id).
fn nearest_neighbour(d: &MetricClosure, start: usize) -> Vec<usize> {
    let n = d.n;
    let mut seen = vec![false; n];
    let mut t = Vec::with_capacity(n);
    let mut at = start;
    seen[at] = true;
    t.push(at);
    for _ in 1..n {
        let mut pick = usize::MAX;
        let mut pick_d = f64::INFINITY;
        for (v, &s) in seen.iter().enumerate() {
            if !s && (pick == usize::MAX || d.dist(at, v) < pick_d) {
                pick = v;
                pick_d = d.dist(at, v);
            }
        }
        seen[pick] = true;
        t.push(pick);
        at = pick;
    }
    t
}

/// 2-opt and Or-opt moves until neither improves the tour.
fn local_search(d: &MetricClosure, t: &mut Vec<usize>) {
    loop {
        let a = two_opt_pass(d, t);
        let b = or_opt_pass(d, t);
        if !a && !b {
            break;
        }
    }
}

/// One sweep of first-improvement 2-opt; true if the tour changed.
fn two_opt_pass(d: &MetricClosure, t: &mut [usize]) -> bool {
    let n = t.len();
    let mut improved = false;
    for i in 0..n - 1 {
        for j in i + 2..n {
            if i == 0 && j == n - 1 {
                continue; // the two edges share node t[0]
            }
            let (a, b) = (t[i], t[i + 1]);
            let (c, e) = (t[j], t[(j + 1) % n]);
            let delta = d.dist(a, c) + d.dist(b, e) - d.dist(a, b) - d.dist(c, e);
            if delta < -EPS {
                t[i + 1..=j].reverse();
                improved = true;
            }
        }
    }
    improved
}

/// One sweep of Or-opt: move a segment of 1 to 3 consecutive nodes, possibly reversed, to
/// another place in the tour; true if the tour changed.
fn or_opt_pass(d: &MetricClosure, t: &mut Vec<usize>) -> bool {
    let n = t.len();
    let mut improved = false;
    for len in 1..=3usize {
        if len + 2 > n {
            break;
        }
        let mut i = 0;
        while i < n {
            if let Some(next) = try_move_segment(d, t, i, len) {
                *t = next;
                improved = true;
            }
            i += 1;
        }
    }
    improved
}

/// Best improving relocation of the segment `t[i..i+len]` (cyclic indices), if any. The rest
/// of the tour is `rest(p) = t[(i + len + p) % n]` for `p in 0..n - len`; the segment may go
/// between `rest(p)` and `rest(p + 1)`, forwards or reversed.
fn try_move_segment(d: &MetricClosure, t: &[usize], i: usize, len: usize) -> Option<Vec<usize>> {
    let n = t.len();
    let at = |k: usize| t[k % n];
    let rest = |p: usize| t[(i + len + p) % n];
    let (prev, first, last, after) = (at(i + n - 1), at(i), at(i + len - 1), at(i + len));
    let removal_gain = d.dist(prev, first) + d.dist(last, after) - d.dist(prev, after);
    let mut best: Option<(f64, usize, bool)> = None;
    for p in 0..n - len - 1 {
        let (x, y) = (rest(p), rest(p + 1));
        let xy = d.dist(x, y);
        let fwd = d.dist(x, first) + d.dist(last, y) - xy - removal_gain;
        let rev = d.dist(x, last) + d.dist(first, y) - xy - removal_gain;
        for (delta, reversed) in [(fwd, false), (rev, true)] {
            if delta < -EPS && best.is_none_or(|(b, _, _)| delta < b) {
                best = Some((delta, p, reversed));
            }
        }
    }
    let (_, p, reversed) = best?;
    let mut seg: Vec<usize> = (0..len).map(|k| at(i + k)).collect();
    if reversed {
        seg.reverse();
    }
    let mut out = Vec::with_capacity(n);
    out.extend((0..=p).map(rest));
    out.extend(seg);
    out.extend((p + 1..n - len).map(rest));
    Some(out)
}

/// The classic 4-opt kick: cut the tour into A B C D and reconnect as A C B D.
fn double_bridge(t: &[usize], rng: &mut SimRng) -> Vec<usize> {
    let n = t.len();
    if n < 8 {
        let mut out = t.to_vec();
        let i = rng.random_range(1..n);
        let j = rng.random_range(1..n);
        out.swap(i, j);
        return out;
    }
    let mut cuts = [0usize; 3];
    loop {
        for c in cuts.iter_mut() {
            *c = rng.random_range(1..n);
        }
        cuts.sort_unstable();
        if cuts[0] < cuts[1] && cuts[1] < cuts[2] {
            break;
        }
    }
    let [p, q, r] = cuts;
    let mut out = Vec::with_capacity(n);
    out.extend_from_slice(&t[..p]);
    out.extend_from_slice(&t[q..r]);
    out.extend_from_slice(&t[p..q]);
    out.extend_from_slice(&t[r..]);
    out
}

/// A short closed walk visiting every node of the connected multigraph with `n` nodes and
/// `edges` `(a, b, weight)`, as the open cycle of consecutive adjacent nodes (the walk returns
/// from the last node to the first). Starts at node 0. `[0]` for a single node.
pub(crate) fn covering_walk(n: usize, edges: &[(usize, usize, f64)]) -> Vec<usize> {
    if n <= 1 {
        return vec![0; n.min(1)];
    }
    let in_core = two_core(n, edges);
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); n];
    for &(a, b, _) in edges {
        if a != b {
            adj[a].push(b);
            adj[b].push(a);
        }
    }
    for l in &mut adj {
        l.sort_unstable();
        l.dedup();
    }
    let core: Vec<usize> = (0..n).filter(|&v| in_core[v]).collect();
    // The 2-core's own tour, expanded to core edges (or just node 0 for a tree).
    let mut core_walk: Vec<usize> = Vec::new();
    if core.is_empty() {
        core_walk.push(0);
    } else {
        let mut local = vec![usize::MAX; n];
        for (k, &v) in core.iter().enumerate() {
            local[v] = k;
        }
        let d = MetricClosure::new(
            core.len(),
            edges
                .iter()
                .filter(|&&(a, b, _)| in_core[a] && in_core[b])
                .map(|&(a, b, w)| (local[a], local[b], w)),
        );
        let tour = best_tour(&d);
        for (k, &from) in tour.iter().enumerate() {
            let to = tour[(k + 1) % tour.len()];
            if let Some(p) = d.path(from, to) {
                core_walk.extend(p[..p.len() - 1].iter().map(|&c| core[c]));
            }
        }
        if core_walk.is_empty() {
            core_walk.push(core[0]);
        }
    }
    // Splice the hanging trees in, depth first, at each attachment node's first occurrence.
    let mut done = vec![false; n];
    let mut walk = Vec::with_capacity(2 * n);
    for &v in &core_walk {
        walk.push(v);
        if !done[v] {
            done[v] = true;
            for &c in &adj[v] {
                if !in_core[c] && !done[c] {
                    excursion(&adj, &in_core, &mut done, v, c, &mut walk);
                }
            }
        }
    }
    // A tree's walk ends back at its root, which the cycle already starts with.
    if walk.len() > 1 && walk.first() == walk.last() {
        walk.pop();
    }
    let zero = walk.iter().position(|&v| v == 0).unwrap_or(0);
    walk.rotate_left(zero);
    walk
}

/// Depth-first walk from `parent` down into the hanging tree at `child` and back to `parent`
/// (the trailing `parent` is pushed; the leading one is already in `out`).
fn excursion(
    adj: &[Vec<usize>],
    in_core: &[bool],
    done: &mut [bool],
    parent: usize,
    child: usize,
    out: &mut Vec<usize>,
) {
    // Iterative, so deep chains cannot overflow the stack: (node, its parent, next adj index).
    let mut stack = vec![(child, parent, 0usize)];
    done[child] = true;
    out.push(child);
    while let Some(top) = stack.last_mut() {
        let (v, up, k) = *top;
        if let Some(&c) = adj[v].get(k) {
            top.2 += 1;
            if c != up && !in_core[c] && !done[c] {
                done[c] = true;
                out.push(c);
                stack.push((c, v, 0));
            }
        } else {
            stack.pop();
            out.push(up);
        }
    }
}

/// Membership in the 2-core: what remains after repeatedly deleting nodes of degree <= 1
/// (parallel edges count separately, so two nodes joined twice form a core).
fn two_core(n: usize, edges: &[(usize, usize, f64)]) -> Vec<bool> {
    let mut deg = vec![0usize; n];
    let mut inc: Vec<Vec<usize>> = vec![Vec::new(); n];
    for &(a, b, _) in edges {
        if a != b {
            deg[a] += 1;
            deg[b] += 1;
            inc[a].push(b);
            inc[b].push(a);
        }
    }
    let mut alive = vec![true; n];
    let mut queue: Vec<usize> = (0..n).filter(|&v| deg[v] <= 1).collect();
    while let Some(v) = queue.pop() {
        if !alive[v] {
            continue;
        }
        alive[v] = false;
        for &u in &inc[v] {
            if alive[u] {
                deg[u] -= 1;
                if deg[u] == 1 {
                    queue.push(u);
                }
            }
        }
    }
    alive
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exact optimum by Held–Karp dynamic programming (small n only).
    fn held_karp(d: &MetricClosure) -> f64 {
        let n = d.n;
        let full = 1usize << (n - 1);
        // dp2[mask * (n-1) + j]: shortest path from node n-1 through exactly the nodes of `mask`
        // (a subset of 0..n-1), ending at j.
        let mut dp2 = vec![f64::INFINITY; full * (n - 1)];
        for j in 0..n - 1 {
            dp2[(1 << j) * (n - 1) + j] = d.dist(n - 1, j);
        }
        for mask in 1..full {
            for j in 0..n - 1 {
                let cur = dp2[mask * (n - 1) + j];
                if !cur.is_finite() || mask & (1 << j) == 0 {
                    continue;
                }
                for k in 0..n - 1 {
                    if mask & (1 << k) != 0 {
                        continue;
                    }
                    let m2 = mask | (1 << k);
                    let c = cur + d.dist(j, k);
                    if c < dp2[m2 * (n - 1) + k] {
                        dp2[m2 * (n - 1) + k] = c;
                    }
                }
            }
        }
        (0..n - 1)
            .map(|j| dp2[(full - 1) * (n - 1) + j] + d.dist(j, n - 1))
            .fold(f64::INFINITY, f64::min)
    }

    fn random_instance(seed: u64, n: usize) -> MetricClosure {
        let mut rng = SimRng::seed_from_u64(seed);
        let pts: Vec<(f64, f64)> = (0..n)
            .map(|_| (rng.random_range(0.0..10.0), rng.random_range(0.0..10.0)))
            .collect();
        let mut edges = Vec::new();
        for v in 1..n {
            let u = rng.random_range(0..v);
            edges.push((u, v));
        }
        for _ in 0..n / 2 {
            let (a, b) = (rng.random_range(0..n), rng.random_range(0..n));
            edges.push((a, b));
        }
        let w = |a: usize, b: usize| (pts[a].0 - pts[b].0).hypot(pts[a].1 - pts[b].1) + 0.1;
        MetricClosure::new(n, edges.into_iter().map(|(a, b)| (a, b, w(a, b))))
    }

    #[test]
    fn closure_paths_are_shortest_on_a_square_with_diagonal() {
        // 0-1-2-3-0 square of side 1, plus a long diagonal 0-2 of weight 5.
        let d = MetricClosure::new(
            4,
            [
                (0, 1, 1.0),
                (1, 2, 1.0),
                (2, 3, 1.0),
                (3, 0, 1.0),
                (0, 2, 5.0),
            ],
        );
        assert_eq!(d.dist(0, 2), 2.0);
        let p = d.path(0, 2).unwrap();
        assert_eq!(p.len(), 3);
        assert_eq!((p[0], p[2]), (0, 2));
        assert_eq!(d.path(3, 3).unwrap(), vec![3]);
    }

    #[test]
    fn unreachable_nodes_have_no_path() {
        let d = MetricClosure::new(3, [(0, 1, 1.0)]);
        assert!(d.path(0, 2).is_none());
    }

    #[test]
    fn heuristic_matches_held_karp_on_small_graphs() {
        for seed in 0..12 {
            let n = 5 + (seed as usize % 5);
            let d = random_instance(seed, n);
            let t = best_tour(&d);
            let mut sorted = t.clone();
            sorted.sort_unstable();
            assert_eq!(sorted, (0..n).collect::<Vec<_>>(), "tour is a permutation");
            assert_eq!(t[0], 0);
            let opt = held_karp(&d);
            let got = tour_cost(&d, &t);
            assert!(
                (got - opt).abs() < 1e-6,
                "seed {seed}: heuristic {got} vs optimum {opt}"
            );
        }
    }

    #[test]
    fn best_tour_is_deterministic() {
        let d = random_instance(99, 30);
        assert_eq!(best_tour(&d), best_tour(&d));
    }
}
