//! The part of [`DistributedGbp`] that follows who is alive (docs/model.md §17):
//! the membership clock, the rebuild of a robot's patch when its view of the owners changes,
//! the factors a patch's backup keeps, what a robot must hold (the ledger's rule), and the
//! owners' beliefs it carries. A child of `peer`, so it sees the state's fields.
//!
//! **A view change** (a robot suspected, or heard again) reassigns the patches
//! ([`Ownership::reassign`]) and rebuilds this robot's [`LocalGraph`]: a node it keeps keeps
//! its factors and belief, an edge whose placement did not change keeps its messages; a node
//! it gains starts from its own factor and, if it was that patch's backup, the old owner's;
//! a node it loses leaves only the new owner's factor behind if this robot is the new backup.
//! The outbox starts afresh, so every robot resends all its factors and messages to whoever
//! owns them now — idempotent, because every receiver keeps the latest factor per robot.

use super::*;
use crate::estimate::distributed::carried::baseline_estimate;
use crate::estimate::distributed::outbox::moved;

/// `backup_cache` entry: not computed under the current view.
pub(super) const BACKUP_UNKNOWN: u32 = u32::MAX;
/// `backup_cache` entry: nobody else is alive.
const BACKUP_NONE: u32 = u32::MAX - 1;

impl DistributedGbp {
    /// Advances this robot's clock to `now` and judges who is alive; when its view of the
    /// owners changed, rebuilds its patch. Returns whether the view changed since the last call
    /// (then the caller re-derives what it keeps from [`DistributedGbp::must_hold`]).
    pub fn tick(&mut self, graph: &PatrolGraph, now: u64) -> bool {
        if self.membership.tick(now) {
            self.apply_view(graph);
        }
        std::mem::take(&mut self.view_changed)
    }

    /// Who this robot believes alive, by robot id.
    pub fn live(&self) -> &[bool] {
        self.membership.live()
    }

    /// The backup of `node`'s patch under this robot's view.
    pub(super) fn backup_of_node(&mut self, node: NodeId) -> Option<u16> {
        let p = usize::from(self.ownership.patch_of_node(node));
        if self.backup_cache[p] == BACKUP_UNKNOWN {
            self.backup_cache[p] = self
                .ownership
                .backup_of_node(node, self.membership.live())
                .map_or(BACKUP_NONE, u32::from);
        }
        match self.backup_cache[p] {
            BACKUP_NONE => None,
            b => Some(b as u16),
        }
    }

    /// Whether this robot must hold `robot`'s factor at `node` under its view: its own, every
    /// robot's at the nodes it owns, and the owner's own at the nodes whose patch it backs up
    /// ("the measurer, the owner and the backup").
    pub fn must_hold(&mut self, robot: u16, node: NodeId) -> bool {
        if robot == self.me || self.local.var_of[node] != u32::MAX {
            return true;
        }
        self.ownership.owner_of_node(node) == robot && self.backup_of_node(node) == Some(self.me)
    }

    fn apply_view(&mut self, graph: &PatrolGraph) {
        let mut ownership = self.ownership.clone();
        ownership.reassign(self.membership.live());
        let me = self.me;
        let Ok(mut local) = LocalGraph::new(graph, self.params, |i| ownership.owner_of_node(i), me)
        else {
            return; // The same parameters built the first patch: cannot fail.
        };
        let old = std::mem::replace(&mut self.local, LocalGraph::empty());
        self.ownership = ownership;
        self.backup_cache.fill(BACKUP_UNKNOWN);
        // Nodes gained or kept.
        for v in 0..local.vars.len() {
            let node = local.vars[v].node as usize;
            match old.var_of[node] {
                u32::MAX => {
                    let own = self.own[node];
                    if own.count > 0 {
                        local.set_row(v, own);
                    }
                    if let Some(row) = self.backup_rows[node].take() {
                        local.set_row(v, row);
                    }
                }
                ov => {
                    let o = &old.vars[ov as usize];
                    local.vars[v].rows = o.rows.clone();
                    local.vars[v].weights = o.weights.clone();
                    local.vars[v].belief = o.belief;
                }
            }
        }
        // Nodes lost: the new owner's own factor stays here if this robot backs it up.
        for o in &old.vars {
            let node = o.node as usize;
            if local.var_of[node] != u32::MAX {
                continue;
            }
            let owner = self.ownership.owner_of_node(node);
            if self.backup_of_node(node) == Some(me)
                && let Some(row) = o.rows.iter().find(|r| r.robot == owner)
            {
                self.backup_rows[node] = Some(*row);
            }
        }
        // Edges whose placement did not change keep their messages.
        for e in &mut local.edges {
            let oe = old.edge_of[e.edge as usize];
            if oe == u32::MAX {
                continue;
            }
            let o = &old.edges[oe as usize];
            if o.factor_here == e.factor_here && o.end_here == e.end_here {
                e.to_end = o.to_end;
                e.from_end = o.from_end;
                e.to_stamp = o.to_stamp;
                e.from_stamp = o.from_stamp;
            }
        }
        local.recompute_beliefs();
        self.local = local;
        self.reapply_model();
        // Backup rows of patches this robot no longer backs up, or of a previous owner.
        for node in 0..self.backup_rows.len() {
            if let Some(row) = self.backup_rows[node]
                && !(self.ownership.owner_of_node(node) == row.robot
                    && self.backup_of_node(node) == Some(me))
            {
                self.backup_rows[node] = None;
            }
        }
        self.outbox = Outbox::new(self.first_belief_slot() + self.local.vars.len());
        self.all_changed = true;
        self.all_baselines_changed = true;
        self.view_changed = true;
        self.calm = 0;
    }

    /// A measurement factor of `row.robot` at `node`, sent by it (`relayed_by` `None`) or
    /// carried towards the owner by robot `relayed_by` (the measurer itself, or a custodian):
    /// a carried one goes into custody when this robot neither owns nor backs it up.
    pub(super) fn on_factor(
        &mut self,
        node: NodeId,
        row: UnaryRow,
        relayed_by: Option<u16>,
    ) -> Fate {
        if node >= self.own.len()
            || row.count == 0
            || row.prec <= 0.0
            || check_unary(node, row.prec, row.sum).is_err()
        {
            return Fate::Refused;
        }
        if row.robot == self.me {
            return Fate::NotMine;
        }
        let v = self.local.var_of[node];
        if v != u32::MAX {
            let held = self.local.row(v as usize, row.robot).map_or(0, |r| r.count);
            if row.count <= held {
                return Fate::Stale;
            }
            self.local.set_row(v as usize, row);
            self.reweight(v as usize);
            return Fate::Accepted;
        }
        if self.ownership.owner_of_node(node) == row.robot
            && self.backup_of_node(node) == Some(self.me)
        {
            if self.backup_rows[node].is_some_and(|r| r.count >= row.count) {
                return Fate::Stale;
            }
            self.backup_rows[node] = Some(row);
            return Fate::Accepted;
        }
        match relayed_by {
            Some(by) if self.custody.offer(node as u16, row, by == row.robot) => Fate::Carried,
            Some(_) => Fate::Stale,
            None => Fate::NotMine,
        }
    }

    /// An owner's belief, from the owner or carried.
    pub(super) fn on_belief(&mut self, node: NodeId, b: CarriedBelief) -> Fate {
        let finite_pair = |x: Option<[f64; 2]>| x.is_none_or(|[m, v]| m.is_finite() && v >= 0.0);
        let valid = node < self.own.len()
            && usize::from(b.owner) < self.ownership.team()
            && b.eta.is_finite()
            && b.lam.is_finite()
            && b.lam >= 0.0
            && finite_pair(b.simple)
            && finite_pair(b.weighted);
        if !valid {
            return Fate::Refused;
        }
        if self.local.var_of[node] != u32::MAX {
            return Fate::NotMine;
        }
        let view_owner = self.ownership.owner_of_node(node);
        self.carried.heard_sent(node, &b);
        if !self.carried.offer(node, b, view_owner) {
            return Fate::Stale;
        }
        let n = self.own.len();
        if self.heard_changed.len() < n {
            self.heard_changed.push(node as u32);
        } else {
            self.all_changed = true;
        }
        if self.baseline_changed.len() < n {
            self.baseline_changed.push(node as u32);
        } else {
            self.all_baselines_changed = true;
        }
        self.calm = 0;
        Fate::Carried
    }

    /// This robot's belief of owned `node` as it publishes it: a new version when the value
    /// moved since its last publication (by more than the send tolerance), with its baselines
    /// there.
    pub(super) fn own_belief(&self, node: NodeId) -> CarriedBelief {
        let v = &self.local.vars[self.local.var_of[node] as usize];
        // The version moves with the value (beyond the send tolerance: a fixed point that
        // flickers in its last bits must not look new at every refresh).
        let version = match self.carried.get(node) {
            Some(b) if b.owner == self.me && !moved(v.belief, [b.eta, b.lam]) => b.version,
            _ => Stamp {
                step: self.membership.now(),
                seq: self.round,
            },
        };
        let rows = || v.rows.iter().map(|r| (r.count, r.prec, r.sum));
        CarriedBelief {
            owner: self.me,
            version,
            eta: v.belief[0],
            lam: v.belief[1],
            simple: baseline(means::simple_mean_rows(rows())),
            weighted: baseline(means::visit_weighted_mean_rows(rows())),
        }
    }

    /// Keeps this robot's own published beliefs in its carried store (digests and forwards
    /// treat them as any other).
    pub(super) fn note_published(&mut self, item: &GbpItem) {
        if let Some((node, b)) = CarriedBelief::from_item(item)
            && b.owner == self.me
        {
            self.carried.publish(usize::from(node), b);
        }
    }

    /// The carried state's share of an announcement: relayed heartbeats and belief digests.
    pub(super) fn carry_items(&mut self, items: &mut Vec<GbpItem>) {
        for (robot, step) in self.membership.relay(HEARTBEATS_PER_ANNOUNCEMENT) {
            items.push(GbpItem::Heartbeat { robot, step });
        }
        let ownership = &self.ownership;
        let digests = self
            .carried
            .take_digests(DIGESTS_PER_ANNOUNCEMENT, |p| ownership.owner_of_patch(p));
        for d in digests {
            items.push(GbpItem::Digest {
                patch: d.patch,
                owner: d.owner,
                held: d.held,
                step: d.newest.step,
                seq: d.newest.seq,
                sum: d.sum,
            });
        }
    }

    /// The owner's baselines at `node` as carried (`None` where this robot owns the node, or
    /// carries no baseline there: then it computes them from what it holds).
    pub fn carried_baselines(&self, node: NodeId) -> Option<(Estimate, Estimate)> {
        if self.local.var_of.get(node).is_none_or(|&v| v != u32::MAX) {
            return None;
        }
        let b = self.carried.get(node)?;
        b.simple?;
        Some((baseline_estimate(b.simple), baseline_estimate(b.weighted)))
    }

    /// Calls `f` with every node whose carried baselines may have changed since the last
    /// call (every node, after a view change or when too many changed to list).
    pub fn take_baseline_changes(&mut self, mut f: impl FnMut(NodeId)) {
        if std::mem::take(&mut self.all_baselines_changed) {
            (0..self.own.len()).for_each(&mut f);
        } else {
            self.baseline_changed.iter().for_each(|&i| f(i as usize));
        }
        self.baseline_changed.clear();
    }
}
