//! The multi-agent step: every agent walks down its target node's distance field, one king move
//! per step, with conflicts between agents resolved deterministically.
//!
//! # Invariants (checked every step by the tests)
//! An agent never enters a wall cell, never cuts a corner (a diagonal needs both orthogonal cells
//! free of walls), never shares a cell, and two agents never swap cells or cross diagonally
//! through each other within one step.
//!
//! # One step
//! 1. **Yielders** (agents that lost an earlier head-on meeting, see 4) keep stepping out of the
//!    winner's way while the winner still wants their cell; then they drop the role.
//! 2. **Greedy passes.** In agent-id order, each agent that is not at its target takes the first
//!    free move that decreases its distance (all such moves decrease it by exactly one, so the
//!    preference is: straight before diagonal, then N E S W / NE SE SW NW). Occupancy updates
//!    immediately, so an agent may follow into a cell vacated in the same step; a blocked agent is
//!    retried in further passes until a pass moves nobody (a blocker that moves later in the order
//!    no longer costs a step). Immediate occupancy also makes swaps impossible; diagonal crossings
//!    are refused explicitly.
//! 3. **Conflicts**, for agents still blocked, in id order, by what blocks their preferred cell:
//!    * an agent that sits at its own target (parked): after `side_step_after` blocked steps it
//!      is nudged aside (step 4's evasion, relative to the blocked agent) and yields to it
//!      until it has passed;
//!    * an agent that wants this agent's cell (head-on, e.g. in a 1-cell corridor): one of them
//!      becomes the yielder at once — the one already yielding, else the higher id, else
//!      whichever of the two can move — and evades;
//!    * anything else (queues, jams): after `side_step_after` blocked steps the agent side-steps
//!      to a uniformly random free neighbour (seeded RNG), even if that increases its distance.
//! 4. **Evasion** of agent `y` for agent `w`: a random free neighbour that is off `w`'s shortest
//!    path (not closer to `w`'s target than `y`'s cell), else one along it (retreat). Because the
//!    role persists across steps, a yielder backs out of a corridor at full speed ahead of the
//!    winner and steps aside at the first widening, instead of ping-ponging. A yielder boxed in
//!    by agents behind it pushes them back along the same rule (a whole convoy backs off).
//! 5. A last round of greedy passes uses the cells vacated in step 3; agents that still could not
//!    move count one more blocked step.
//!
//! An *inactive* agent (its process is dead, [`Movement::set_active`]) takes no part: it never
//! moves, is never pushed or nudged, and is never reported as arrived; to the others it is an
//! obstacle like a wall.
//!
//! Arrival is reported once per target assignment, on the step the agent stands on the target's
//! cell (normally the step it enters it; if a target is set to the cell an agent already stands
//! on, the next step reports it). No allocation happens per step: all state is flat arrays over
//! agents and padded cells, sized at construction.

use rand::{Rng, RngExt};
use swarmrank_agent::map::NodeId;

use super::cell::Cell;
use super::distance_field::{DistanceFields, UNREACHABLE};
use super::error::GridError;
use super::raster::Grid;

/// Index of an agent, `0..n` in placement order.
pub type AgentId = usize;

const NONE: u32 = u32::MAX;

/// Tuning of conflict resolution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MoveConfig {
    /// Consecutive blocked steps after which an agent side-steps (or nudges a parked blocker).
    pub side_step_after: u16,
}

impl Default for MoveConfig {
    fn default() -> Self {
        MoveConfig { side_step_after: 3 }
    }
}

/// State of every agent on the grid.
#[derive(Debug, Clone)]
pub struct Movement {
    config: MoveConfig,
    /// Step counter; `moved_at[i] == now` marks agents that moved in the current step.
    now: u64,
    /// Padded cell index of each agent.
    cell: Vec<u32>,
    target: Vec<u32>,
    blocked: Vec<u16>,
    /// Arrival already reported for the current target.
    reported: Vec<bool>,
    /// The agent this one currently yields to, or `NONE`.
    yield_to: Vec<u32>,
    /// Cell at the start of the current step (valid where `moved_at == now`).
    from: Vec<u32>,
    moved_at: Vec<u64>,
    /// Padded cells → occupying agent or `NONE`.
    occ: Vec<u32>,
    /// Scratch: agents still to move in this step.
    pending: Vec<u32>,
    /// Scratch: agents on the current push chain (see `push`).
    in_chain: Vec<bool>,
    /// False for agents that take no part in movement (see the module header).
    active: Vec<bool>,
    arrivals: Vec<AgentId>,
}

enum Attempt {
    Moved,
    AtTarget,
    Blocked,
}

impl Movement {
    /// Agents on `cells` (free, distinct) heading for `targets` (node ids of `fields`).
    pub fn new(
        grid: &Grid,
        fields: &DistanceFields,
        cells: &[Cell],
        targets: &[NodeId],
        config: MoveConfig,
    ) -> Result<Self, GridError> {
        let n = cells.len();
        if n != targets.len() {
            return Err(GridError::AgentCountMismatch {
                cells: n,
                targets: targets.len(),
            });
        }
        let mut occ = vec![NONE; grid.padded_len()];
        let mut cell = Vec::with_capacity(n);
        for (i, &c) in cells.iter().enumerate() {
            if !grid.is_free(c) || occ[grid.index(c)] != NONE {
                return Err(GridError::NoRoomForAgent {
                    agent: i,
                    node: targets.get(i).copied().unwrap_or(0),
                });
            }
            occ[grid.index(c)] = i as u32;
            cell.push(grid.index(c) as u32);
        }
        for &t in targets {
            if t >= fields.node_count() {
                return Err(GridError::UnknownNode {
                    node: t,
                    count: fields.node_count(),
                });
            }
        }
        Ok(Movement {
            config,
            now: 0,
            cell,
            target: targets.iter().map(|&t| t as u32).collect(),
            blocked: vec![0; n],
            reported: vec![false; n],
            yield_to: vec![NONE; n],
            from: vec![NONE; n],
            moved_at: vec![0; n],
            occ,
            pending: Vec::with_capacity(n),
            in_chain: vec![false; n],
            active: vec![true; n],
            arrivals: Vec::with_capacity(n),
        })
    }

    pub fn agent_count(&self) -> usize {
        self.cell.len()
    }

    /// Gives `agent` a new target node; its arrival will be reported anew.
    pub fn set_target(
        &mut self,
        fields: &DistanceFields,
        agent: AgentId,
        node: NodeId,
    ) -> Result<(), GridError> {
        if agent >= self.agent_count() {
            return Err(GridError::UnknownAgent {
                agent,
                count: self.agent_count(),
            });
        }
        if node >= fields.node_count() {
            return Err(GridError::UnknownNode {
                node,
                count: fields.node_count(),
            });
        }
        self.target[agent] = node as u32;
        self.reported[agent] = false;
        self.blocked[agent] = 0;
        Ok(())
    }

    pub fn target(&self, agent: AgentId) -> NodeId {
        self.target[agent] as usize
    }

    /// Takes `agent` out of movement (`false`: it stays in its cell as an obstacle) or back in.
    /// Yield roles involving it are dropped; its target and arrival state are kept.
    pub fn set_active(&mut self, agent: AgentId, active: bool) -> Result<(), GridError> {
        if agent >= self.agent_count() {
            return Err(GridError::UnknownAgent {
                agent,
                count: self.agent_count(),
            });
        }
        self.active[agent] = active;
        self.blocked[agent] = 0;
        self.yield_to[agent] = NONE;
        for y in &mut self.yield_to {
            if *y == agent as u32 {
                *y = NONE;
            }
        }
        Ok(())
    }

    pub fn is_active(&self, agent: AgentId) -> bool {
        self.active[agent]
    }

    pub fn cell_of(&self, grid: &Grid, agent: AgentId) -> Cell {
        grid.cell_of_index(self.cell[agent] as usize)
    }

    /// Consecutive steps `agent` wanted to move and could not.
    pub fn blocked_steps(&self, agent: AgentId) -> u16 {
        self.blocked[agent]
    }

    /// Advances every agent by one step; returns the agents (ascending) that arrived.
    pub fn step<R: Rng + ?Sized>(
        &mut self,
        grid: &Grid,
        fields: &DistanceFields,
        rng: &mut R,
    ) -> &[AgentId] {
        self.now += 1;
        self.arrivals.clear();
        let n = self.agent_count();

        // 1. Yielders step aside while their winner still wants their cell.
        for y in 0..n {
            let w = self.yield_to[y];
            if w == NONE {
                continue;
            }
            let w = w as usize;
            if self.active[y]
                && self.active[w]
                && self.moved_at[w] != self.now
                && self.first_want(grid, fields, w) == self.cell[y]
            {
                if !self.push(grid, fields, y, w, rng) {
                    // Stuck (dead end, or boxed in): the winner backs off instead.
                    self.yield_to[y] = NONE;
                    self.yield_to[w] = y as u32;
                }
            } else {
                self.yield_to[y] = NONE;
            }
        }

        // 2. Greedy passes.
        self.pending.clear();
        for i in 0..n {
            if self.moved_at[i] != self.now && self.active[i] {
                self.pending.push(i as u32);
            }
        }
        self.greedy_passes(grid, fields);

        // 3. Conflicts of the agents still blocked, in id order.
        let k = self.config.side_step_after;
        for p in 0..self.pending.len() {
            let i = self.pending[p] as usize;
            if self.moved_at[i] == self.now {
                continue;
            }
            let want = self.first_want(grid, fields, i);
            if want == NONE {
                continue; // at target (or unreachable target): nothing to resolve
            }
            let b = self.occ[want as usize];
            let patient = self.blocked[i].saturating_add(1) >= k;
            if b != NONE && self.moved_at[b as usize] != self.now && self.active[b as usize] {
                let b = b as usize;
                if self.first_want(grid, fields, b) == NONE {
                    // The nudged agent keeps yielding (step 1) until `i` is past: otherwise it
                    // would turn straight back and meet `i` head-on in a corridor.
                    if patient && self.push(grid, fields, b, i, rng) {
                        self.yield_to[b] = i as u32;
                    }
                } else if self.first_want(grid, fields, b) == self.cell[i] {
                    let (y, w) = if self.yield_to[i] == b as u32 {
                        (i, b)
                    } else if self.yield_to[b] == i as u32 {
                        (b, i)
                    } else {
                        // Fixed rule: the higher id yields. (Letting the agent nearer its
                        // target yield measured worse in crowds: a queuer at a busy node is
                        // usually boxed in and cannot make way.)
                        (i.max(b), i.min(b))
                    };
                    if self.push(grid, fields, y, w, rng) {
                        self.yield_to[y] = w as u32;
                        self.yield_to[w] = NONE;
                    } else if self.push(grid, fields, w, y, rng) {
                        self.yield_to[w] = y as u32;
                        self.yield_to[y] = NONE;
                    }
                } else if patient {
                    self.random_step(grid, i, rng);
                }
            } else if patient {
                self.random_step(grid, i, rng);
            }
        }

        // 5. Use vacated cells; count blocked steps.
        self.greedy_passes(grid, fields);
        for i in 0..n {
            if self.moved_at[i] == self.now || !self.active[i] {
                self.blocked[i] = 0;
            } else if self.first_want(grid, fields, i) != NONE {
                self.blocked[i] = self.blocked[i].saturating_add(1);
            } else {
                self.blocked[i] = 0;
            }
        }

        for i in 0..n {
            let t = self.target[i] as usize;
            if self.active[i] && !self.reported[i] && self.cell[i] as usize == fields.node_index(t)
            {
                self.reported[i] = true;
                self.arrivals.push(i);
            }
        }
        &self.arrivals
    }

    /// Passes over `pending` until one moves nobody; moved and parked agents leave the list.
    fn greedy_passes(&mut self, grid: &Grid, fields: &DistanceFields) {
        loop {
            let mut progress = false;
            let mut p = 0;
            while p < self.pending.len() {
                let i = self.pending[p] as usize;
                let attempt = if self.moved_at[i] == self.now {
                    Attempt::Moved
                } else {
                    self.try_greedy(grid, fields, i)
                };
                match attempt {
                    Attempt::Moved => {
                        progress = true;
                        self.pending.remove(p);
                    }
                    Attempt::AtTarget => {
                        self.pending.remove(p);
                    }
                    Attempt::Blocked => p += 1,
                }
            }
            if !progress {
                return;
            }
        }
    }

    /// The first legal move of `i` that decreases its distance, ignoring other agents; `NONE` at
    /// the target (or if the target cannot be reached from here).
    #[inline]
    fn first_want(&self, grid: &Grid, fields: &DistanceFields, i: usize) -> u32 {
        let field = fields.field(self.target[i] as usize);
        let c = self.cell[i] as usize;
        let d0 = field[c];
        if d0 == 0 || d0 == UNREACHABLE {
            return NONE;
        }
        let moves = grid.moves_at(c);
        for d in 0..8 {
            if moves & (1 << d) != 0 {
                let t = grid.step_index(c, d);
                if field[t] < d0 {
                    return t as u32;
                }
            }
        }
        NONE
    }

    #[inline]
    fn try_greedy(&mut self, grid: &Grid, fields: &DistanceFields, i: usize) -> Attempt {
        let field = fields.field(self.target[i] as usize);
        let c = self.cell[i] as usize;
        let d0 = field[c];
        if d0 == 0 || d0 == UNREACHABLE {
            return Attempt::AtTarget;
        }
        let moves = grid.moves_at(c);
        for d in 0..8 {
            if moves & (1 << d) == 0 {
                continue;
            }
            let t = grid.step_index(c, d);
            if field[t] < d0 && self.occ[t] == NONE && !self.crosses(grid, c, d) {
                self.do_move(i, t);
                return Attempt::Moved;
            }
        }
        Attempt::Blocked
    }

    /// Whether a diagonal move `dir` from `c` would cross an agent that moved this step along
    /// the other diagonal of the same 2 × 2 block.
    #[inline]
    fn crosses(&self, grid: &Grid, c: usize, dir: usize) -> bool {
        if dir < 4 {
            return false;
        }
        // Components of the diagonals NE, SE, SW, NW (see `Dir::components`).
        const PARTS: [(usize, usize); 4] = [(1, 0), (1, 2), (3, 2), (3, 0)];
        let (a, b) = PARTS[dir - 4];
        let (ca, cb) = (grid.step_index(c, a), grid.step_index(c, b));
        let moved_between = |at: usize, came_from: usize| {
            let j = self.occ[at];
            j != NONE
                && self.moved_at[j as usize] == self.now
                && self.from[j as usize] == came_from as u32
        };
        moved_between(ca, cb) || moved_between(cb, ca)
    }

    #[inline]
    fn do_move(&mut self, i: usize, to: usize) {
        debug_assert!(self.moved_at[i] != self.now, "agent {i} moves twice");
        debug_assert_eq!(self.occ[to], NONE);
        let c = self.cell[i] as usize;
        self.occ[c] = NONE;
        self.occ[to] = i as u32;
        self.from[i] = c as u32;
        self.cell[i] = to as u32;
        self.moved_at[i] = self.now;
    }

    /// Free, legal, non-crossing neighbours of agent `i`'s cell, as direction indices.
    fn open_moves(&self, grid: &Grid, i: usize) -> ([u8; 8], usize) {
        let c = self.cell[i] as usize;
        let moves = grid.moves_at(c);
        let mut out = [0u8; 8];
        let mut k = 0;
        for d in 0..8 {
            if moves & (1 << d) != 0
                && self.occ[grid.step_index(c, d)] == NONE
                && !self.crosses(grid, c, d)
            {
                out[k] = d as u8;
                k += 1;
            }
        }
        (out, k)
    }

    /// Moves agent `i` to a uniformly random open neighbour; false if there is none.
    fn random_step<R: Rng + ?Sized>(&mut self, grid: &Grid, i: usize, rng: &mut R) -> bool {
        if self.moved_at[i] == self.now {
            return false;
        }
        let (dirs, k) = self.open_moves(grid, i);
        if k == 0 {
            return false;
        }
        let d = dirs[rng.random_range(0..k)] as usize;
        let to = grid.step_index(self.cell[i] as usize, d);
        self.do_move(i, to);
        true
    }

    /// [`Movement::evade`], and if `y` is boxed in by other agents (a queue behind it in a
    /// corridor), first pushes one of them out of the way, recursively and relative to `w`'s
    /// path as well, so a whole convoy backs off by one cell in one step. The chain never includes
    /// `w` or an agent twice, and a budget of 16 pushes bounds the work in crowds.
    fn push<R: Rng + ?Sized>(
        &mut self,
        grid: &Grid,
        fields: &DistanceFields,
        y: usize,
        w: usize,
        rng: &mut R,
    ) -> bool {
        let mut budget = 16u32;
        self.push_chain(grid, fields, y, w, rng, &mut budget)
    }

    fn push_chain<R: Rng + ?Sized>(
        &mut self,
        grid: &Grid,
        fields: &DistanceFields,
        y: usize,
        w: usize,
        rng: &mut R,
        budget: &mut u32,
    ) -> bool {
        if !self.active[y] {
            return false;
        }
        if self.evade(grid, fields, y, w, rng) {
            return true;
        }
        if self.moved_at[y] == self.now || *budget == 0 {
            return false;
        }
        *budget -= 1;
        self.in_chain[y] = true;
        let c = self.cell[y] as usize;
        let field = fields.field(self.target[w] as usize);
        let here = field[c];
        let moves = grid.moves_at(c);
        let mut done = false;
        // Off `w`'s path first, then along it; fixed direction order within each.
        'outer: for off_path in [true, false] {
            for d in 0..8 {
                if moves & (1 << d) == 0 {
                    continue;
                }
                let n = grid.step_index(c, d);
                if (field[n] >= here) != off_path {
                    continue;
                }
                let f = self.occ[n];
                if f == NONE || f as usize == w {
                    continue;
                }
                let f = f as usize;
                if self.in_chain[f] || self.moved_at[f] == self.now {
                    continue;
                }
                if self.push_chain(grid, fields, f, w, rng, budget)
                    && self.occ[n] == NONE
                    && !self.crosses(grid, c, d)
                {
                    self.do_move(y, n);
                    done = true;
                    break 'outer;
                }
                if *budget == 0 {
                    break 'outer;
                }
            }
        }
        self.in_chain[y] = false;
        done
    }

    /// Moves `y` out of `w`'s way: a random open neighbour off `w`'s shortest path, else one
    /// along it. False if `y` cannot move (or already moved this step).
    fn evade<R: Rng + ?Sized>(
        &mut self,
        grid: &Grid,
        fields: &DistanceFields,
        y: usize,
        w: usize,
        rng: &mut R,
    ) -> bool {
        if self.moved_at[y] == self.now || !self.active[y] {
            return false;
        }
        let (dirs, k) = self.open_moves(grid, y);
        if k == 0 {
            return false;
        }
        let field = fields.field(self.target[w] as usize);
        let c = self.cell[y] as usize;
        let here = field[c];
        let mut off = [0u8; 8];
        let mut n_off = 0;
        for &d in &dirs[..k] {
            if field[grid.step_index(c, d as usize)] >= here {
                off[n_off] = d;
                n_off += 1;
            }
        }
        let d = if n_off > 0 {
            off[rng.random_range(0..n_off)]
        } else {
            dirs[rng.random_range(0..k)]
        } as usize;
        self.do_move(y, grid.step_index(c, d));
        true
    }
}
