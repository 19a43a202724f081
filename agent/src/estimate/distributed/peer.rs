//! One robot's distributed-GBP state: its own measurement factors, its patch of the factor
//! graph (`LocalGraph`), the owners' beliefs it carries ([`Carried`]), who it believes
//! alive ([`Membership`]) and so who owns what, the factors it keeps as a patch's backup, and
//! what it owes its peers (`Outbox`). Sans I/O: items and steps in, items out.

#[path = "patch_model.rs"]
mod patch_model;
#[path = "takeover.rs"]
mod takeover;

use takeover::BACKUP_UNKNOWN;

use super::carried::{
    Carried, CarriedBelief, DIGESTS_PER_ANNOUNCEMENT, FORWARDS_PER_ANNOUNCEMENT, PatchDigest,
    baseline,
};
use super::custody::{CUSTODY_PER_ANNOUNCEMENT, Custody, IN_CONTACT_STEPS};
use super::epoch::{Learner, PARTS, RecordFate};
use super::local::{LocalGraph, UnaryRow};
use super::membership::{HEARTBEATS_PER_ANNOUNCEMENT, Membership};
use super::outbox::{Outbox, SendRule, moved_by};
use super::ownership::Ownership;
use super::reweight::{Reweighting, reweight_all};
use super::{DistributedError, Stamp};
use crate::estimate::gbp::{ConvergenceReport, Schedule, StopReason};
use crate::estimate::means;
use crate::estimate::model::{GbpParams, check_unary};
use crate::estimate::model_fit::{Calibration, FitSettings};
use crate::estimate::value::Estimate;
use crate::map::{NodeId, PatrolGraph};
use crate::wire::GbpItem;

/// What became of the items of one message.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct ItemTally {
    /// Factors and edge messages that replaced what this robot held (its patch must iterate).
    pub accepted: u64,
    /// Carried state taken (newer owner beliefs, heartbeats, digests): no factor changed.
    pub carried: u64,
    /// Items no newer than what it held (duplicates, reordered stale copies).
    pub stale: u64,
    /// Items addressed to other robots (every message is a broadcast), or computed under
    /// another view of who owns what.
    pub not_mine: u64,
    /// Items that cannot be right: ids out of range, a sender that does not hold what it
    /// speaks for, non-finite or negative precision.
    pub refused: u64,
}

impl ItemTally {
    pub fn add(&mut self, o: ItemTally) {
        self.accepted += o.accepted;
        self.carried += o.carried;
        self.stale += o.stale;
        self.not_mine += o.not_mine;
        self.refused += o.refused;
    }
}

#[derive(Debug, Clone)]
pub struct DistributedGbp {
    me: u16,
    params: GbpParams,
    ownership: Ownership,
    /// This robot's own measurement factor at every node (count 0: none).
    own: Vec<UnaryRow>,
    local: LocalGraph,
    /// The newest owner belief of every node (this robot's own publications at its nodes).
    carried: Carried,
    membership: Membership,
    /// Other robots' factors carried towards their owners.
    custody: Custody,
    /// Per node, the owner's own factor there, held because this robot backs up its patch.
    backup_rows: Vec<Option<UnaryRow>>,
    /// Per patch, its backup under the current view (`BACKUP_UNKNOWN`: not computed yet,
    /// `BACKUP_NONE`: nobody else alive).
    backup_cache: Vec<u32>,
    /// Publications so far (the second half of this robot's belief versions).
    round: u64,
    /// Nodes whose carried belief changed since the last [`DistributedGbp::take_baseline_changes`].
    baseline_changed: Vec<u32>,
    all_baselines_changed: bool,
    /// Announcements since this robot's carried state last changed (a carried belief taken
    /// or forwarded): it is quiet only after a whole round of digests found nothing.
    calm: u64,
    /// The view of who owns what changed since the last [`DistributedGbp::tick`] reported it.
    view_changed: bool,
    /// Nodes whose heard belief changed since the last [`DistributedGbp::refresh_estimates`].
    heard_changed: Vec<u32>,
    /// Every estimate must be recomputed at the next refresh (at the start, or when more
    /// heard beliefs changed than there are nodes).
    all_changed: bool,
    outbox: Outbox,
    /// `true` until the first message after (re)start has been taken.
    hello: bool,
    iterations: u64,
    /// The last [`DistributedGbp::take_items`] sent no hello and nothing that had changed
    /// (refresh only): this robot had no news (the settle phase's "quiet").
    quiet: bool,
    /// The learned model's epochs (`smoothness_kappa = auto`; `None` for a fixed model).
    learn: Option<Box<Learner>>,
    /// The robust kernel on the rows at owned nodes (`None`: plain factors).
    robust: Option<Reweighting>,
}

impl DistributedGbp {
    /// Robot `me` of a team of `team` on `graph`. A learned κ and noise scale are learned by
    /// epochs ([`super::epoch`]); a robust kernel is applied by each node's owner
    /// (`super::reweight`).
    pub fn new(
        graph: &PatrolGraph,
        me: u16,
        team: usize,
        params: GbpParams,
        fit: FitSettings,
    ) -> Result<DistributedGbp, DistributedError> {
        // The agent has no pose error of its own to judge; its configuration checked that.
        if let Some(u) = crate::estimate::settings::gbp_unsupported(&fit, false) {
            return Err(DistributedError::UnsupportedFit(u.describe()));
        }
        if !fit.robust.is_valid() {
            return Err(DistributedError::UnsupportedFit(
                "a robust kernel whose threshold is not a finite number > 0",
            ));
        }
        let robust = (!fit.robust.is_none()).then(|| Reweighting::new(fit.robust));
        if usize::from(me) >= team || team > usize::from(u16::MAX) + 1 {
            return Err(DistributedError::BadId { id: me, team });
        }
        let n = graph.node_count();
        if n > usize::from(u16::MAX) {
            return Err(DistributedError::TooManyNodes(n));
        }
        let learn = match fit.calibration {
            Calibration::Auto => Some(Box::new(Learner::new(graph, params, me, team)?)),
            Calibration::Fixed => None,
        };
        let ownership = Ownership::new(graph, team);
        let mut local = LocalGraph::new(graph, params, |i| ownership.owner_of_node(i), me)?;
        local.weighted = robust.is_some();
        let slots = n + 2 * local.edges.len() + local.vars.len();
        let empty = UnaryRow {
            robot: me,
            count: 0,
            prec: 0.0,
            sum: 0.0,
        };
        let carried = Carried::new(n, team, |i| ownership.patch_of_node(i));
        Ok(DistributedGbp {
            me,
            params,
            ownership,
            own: vec![empty; n],
            local,
            carried,
            membership: Membership::new(team, me),
            custody: Custody::default(),
            backup_rows: vec![None; n],
            backup_cache: vec![BACKUP_UNKNOWN; team],
            round: 0,
            baseline_changed: Vec::new(),
            all_baselines_changed: true,
            view_changed: false,
            calm: 0,
            heard_changed: Vec::new(),
            all_changed: true,
            outbox: Outbox::new(slots),
            hello: true,
            iterations: 0,
            quiet: false,
            learn,
            robust,
        })
    }

    pub fn ownership(&self) -> &Ownership {
        &self.ownership
    }
    pub fn nodes(&self) -> usize {
        self.own.len()
    }
    /// GBP iterations of this robot's patch so far.
    pub fn iterations(&self) -> u64 {
        self.iterations
    }
    /// This robot's own factor at `node` as `(count, P, S)`.
    pub fn own_unary(&self, node: NodeId) -> (u32, f64, f64) {
        let r = self.own[node];
        (r.count, r.prec, r.sum)
    }
    /// The measurement factors this robot holds at `node` (all robots' when it owns the
    /// node, else its own only) as `(robot, count, P, S)`.
    pub fn rows_at(&self, node: NodeId) -> Vec<(u16, u32, f64, f64)> {
        match self.local.var_of[node] {
            u32::MAX => {
                let r = self.own[node];
                (r.count > 0)
                    .then_some((r.robot, r.count, r.prec, r.sum))
                    .into_iter()
                    .collect()
            }
            v => self.local.vars[v as usize]
                .rows
                .iter()
                .map(|r| (r.robot, r.count, r.prec, r.sum))
                .collect(),
        }
    }

    /// Adds one of this robot's own measurements (precision `precision`) at `node`.
    pub fn record_own(
        &mut self,
        node: NodeId,
        value: f64,
        precision: f64,
    ) -> Result<(), DistributedError> {
        if node >= self.own.len() {
            return Err(DistributedError::NodeOutOfRange {
                node,
                nodes: self.own.len(),
            });
        }
        if !(value.is_finite() && precision.is_finite() && precision > 0.0) {
            return Err(DistributedError::BadReading { value, precision });
        }
        let r = &mut self.own[node];
        r.count = r.count.saturating_add(1);
        r.prec += precision;
        r.sum += precision * value;
        let row = *r;
        if let Some(l) = &mut self.learn {
            l.record_own(node, value, precision);
        }
        let v = self.local.var_of[node];
        if v != u32::MAX {
            self.local.set_row(v as usize, row);
            self.reweight(v as usize);
        }
        Ok(())
    }

    /// Runs the local part of `schedule` on this robot's patch with the messages it holds.
    pub fn update(&mut self, schedule: Schedule) -> ConvergenceReport {
        if let Some(rw) = &mut self.robust {
            let held = self.local.vars.iter().flat_map(|v| &v.rows);
            if rw.due(held.map(|r| u64::from(r.count)).sum()) {
                let scales = self.learn.as_ref().map_or(&[][..], |l| l.scales());
                reweight_all(&mut self.local, rw.kernel, scales);
            }
        }
        self.local.recompute_beliefs();
        let (max, tol) = match schedule {
            Schedule::PerMeasurement(k) => (k, None),
            Schedule::UntilConverged { tol, max_iters } => (max_iters, Some(tol)),
        };
        let mut residual = f64::INFINITY;
        for it in 1..=max {
            residual = self.local.iterate();
            self.iterations += 1;
            if tol.is_some_and(|t| residual < t) {
                return ConvergenceReport {
                    iterations: it,
                    residual,
                    stopped_by: StopReason::Tolerance,
                };
            }
        }
        ConvergenceReport {
            iterations: max,
            residual,
            stopped_by: match tol {
                Some(_) => StopReason::IterationCap,
                None => StopReason::Budget,
            },
        }
    }

    /// This robot's estimate of `node`: its own belief where it owns the node, the newest
    /// owner belief it carries elsewhere (heard directly or carried to it), Unknown where it
    /// has none.
    pub fn estimate(&self, node: NodeId) -> Estimate {
        match self.local.var_of[node] {
            u32::MAX => self
                .carried
                .get(node)
                .map_or(Estimate::Unknown, CarriedBelief::estimate),
            v => {
                let b = self.local.vars[v as usize].belief;
                Estimate::from_information(b[0], b[1])
            }
        }
    }

    /// Every node's estimate into `out` (one per node).
    pub fn estimates_into(&self, out: &mut [Estimate]) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.estimate(i);
        }
    }

    /// Brings `out` — what this call (or [`DistributedGbp::estimates_into`]) last wrote there
    /// — up to date with the same values [`DistributedGbp::estimates_into`] writes, touching
    /// only what can have moved since: the owned nodes and the nodes whose heard belief
    /// changed. Writing every node after every message was most of a large team's time
    /// (O(nodes) per message, at 128 robots half the stepping).
    pub fn refresh_estimates(&mut self, out: &mut [Estimate]) {
        if std::mem::take(&mut self.all_changed) {
            self.estimates_into(out);
        } else {
            for v in &self.local.vars {
                let node = v.node as usize;
                if let Some(o) = out.get_mut(node) {
                    *o = self.estimate(node);
                }
            }
            for &node in &self.heard_changed {
                if let Some(o) = out.get_mut(node as usize) {
                    *o = self.estimate(node as usize);
                }
            }
        }
        self.heard_changed.clear();
    }

    /// Carried factors dropped because this robot's custody store was full.
    pub fn custody_dropped(&self) -> u64 {
        self.custody.dropped
    }

    /// Whether the last [`DistributedGbp::take_items`] had no news: no hello, and no item had
    /// moved since it was last sent (only the refresh went out).
    pub fn quiet(&self) -> bool {
        self.quiet
    }

    /// Approximate bytes of fusion state this robot holds (heap capacities plus the struct).
    pub fn state_bytes(&self) -> usize {
        use std::mem::size_of;
        size_of::<Self>()
            + self.own.capacity() * size_of::<UnaryRow>()
            + self.carried.heap_bytes()
            + self.membership.heap_bytes()
            + self.custody.heap_bytes()
            + self.backup_rows.capacity() * size_of::<Option<UnaryRow>>()
            + self.backup_cache.capacity() * size_of::<u32>()
            + (self.heard_changed.capacity() + self.baseline_changed.capacity()) * size_of::<u32>()
            + self.local.heap_bytes()
            + self.outbox.heap_bytes()
            + self.ownership.heap_bytes()
            + self.learn.as_ref().map_or(0, |l| l.heap_bytes())
    }

    /// Takes the items to send now: at most `max_due` of those that changed since last sent
    /// (or that a peer's hello asked for again), then `refresh` more resent round-robin, then
    /// the carried state's share (heartbeats, belief digests, owed beliefs; a few of each,
    /// whatever the team size). The first call after construction also returns `hello = true`.
    pub fn take_items(&mut self, max_due: usize, refresh: usize) -> (bool, Vec<GbpItem>) {
        let hello = std::mem::replace(&mut self.hello, false);
        self.round += 1;
        let mut items = self.take_own_items(hello, max_due, refresh, SendRule::ANNOUNCEMENT);
        for item in &items {
            self.note_published(item);
        }
        let forwards = self.carried.take_forwards(FORWARDS_PER_ANNOUNCEMENT);
        self.calm = if forwards.is_empty() {
            self.calm + 1
        } else {
            0
        };
        let cycle = self.ownership.team().div_ceil(DIGESTS_PER_ANNOUNCEMENT) as u64;
        self.quiet = self.quiet && self.calm > cycle;
        items.extend(forwards);
        let (membership, ownership) = (&self.membership, &self.ownership);
        let in_contact = |node: u16| {
            let owner = ownership.owner_of_node(usize::from(node));
            membership.heard_directly(owner, IN_CONTACT_STEPS)
        };
        items.extend(self.custody.take(CUSTODY_PER_ANNOUNCEMENT, in_contact));
        self.carry_items(&mut items);
        (hello, items)
    }

    /// At most `max_due` of this robot's own items that moved since last sent by more than
    /// the tolerances of [`SendRule::ROUND`] (edge messages and its measurement factors
    /// finer than its beliefs), the learning records it has not sent yet (and one refreshed
    /// while a run of epochs is under way), then `refresh` more round-robin, nothing else: an
    /// exchange round between announcements. Leaves the hello, the refresh cursor and the settle phase's `quiet`
    /// to [`DistributedGbp::take_items`].
    pub fn take_due_items(&mut self, max_due: usize, refresh: usize) -> Vec<GbpItem> {
        let quiet = self.quiet;
        // A new publication round: a belief that moved gets a version no earlier one had
        // (versions are (step, round); several rounds share a step).
        self.round += 1;
        let items = self.take_own_items(false, max_due, refresh, SendRule::ROUND);
        self.quiet = quiet;
        for item in &items {
            self.note_published(item);
        }
        items
    }

    /// The own items of one message (see [`SendRule`]).
    fn take_own_items(
        &mut self,
        hello: bool,
        max_due: usize,
        refresh: usize,
        rule: SendRule,
    ) -> Vec<GbpItem> {
        let beliefs_from = self.first_belief_slot();
        let slots = self.outbox.slots();
        let mut items = Vec::new();
        if slots == 0 && self.learn.is_none() {
            self.quiet = !hello;
            return items;
        }
        let start = self.outbox.scan;
        for i in 0..slots {
            let k = (start + i) % slots;
            if items.len() == max_due {
                self.outbox.scan = k;
                break;
            }
            let tol = if k < beliefs_from {
                rule.tol
            } else {
                rule.belief_tol
            };
            if let Some((item, key)) = self.item(k)
                && moved_by(key, self.outbox.last[k], tol)
            {
                items.push(item);
                self.outbox.last[k] = key;
            }
        }
        self.quiet = !hello && items.is_empty();
        if let Some(l) = &mut self.learn {
            l.poll(self.quiet, &self.local, &self.own, self.membership.live());
            let switched = l.advance(self.membership.live());
            // Room for one refreshed record (its parts) after the due ones.
            let room = max_due.saturating_sub(items.len());
            // A round refreshes a record only while a run of epochs is under way (see
            // [`SendRule::ROUND`]).
            let learning = !l.model().settled || l.pending();
            let refresh_record = (rule.refresh_records || learning) && room >= PARTS;
            let (due, records) = l.take(room.saturating_sub(PARTS), usize::from(refresh_record));
            self.quiet &= due == 0 && !l.pending() && !switched;
            items.extend(records);
            if switched {
                self.apply_model();
            }
        }
        let mut sent = 0;
        for _ in 0..slots {
            if sent == refresh {
                break;
            }
            let k = self.outbox.refresh % slots;
            self.outbox.refresh = (k + 1) % slots;
            if let Some((item, key)) = self.item(k) {
                items.push(item);
                self.outbox.last[k] = key;
                sent += 1;
            }
        }
        items
    }

    /// Slots are this robot's measurement factors (one per node), then its edge messages
    /// (two per local edge), then its owner beliefs; the first belief's slot.
    pub(super) fn first_belief_slot(&self) -> usize {
        self.own.len() + 2 * self.local.edges.len()
    }

    /// The item of slot `k` and its comparison key, if there is anything to send there.
    fn item(&self, k: usize) -> Option<(GbpItem, [f64; 2])> {
        let n = self.own.len();
        let beliefs_from = self.first_belief_slot();
        if k < n {
            let r = self.own[k];
            // At an owned node the factor goes to the patch's backup (any other live robot
            // may be it: the receivers tell).
            let alone = self.membership.live().iter().filter(|&&l| l).count() < 2;
            if r.count == 0 || (self.ownership.owner_of_node(k) == self.me && alone) {
                return None;
            }
            let owner = self.ownership.owner_of_node(k);
            // Out of contact with the owner: ask whoever hears it to carry it there.
            let plain = owner == self.me || self.membership.heard_directly(owner, IN_CONTACT_STEPS);
            let item = if plain {
                GbpItem::Unary {
                    node: k as u16,
                    count: r.count,
                    prec: r.prec,
                    sum: r.sum,
                }
            } else {
                GbpItem::Factor {
                    robot: self.me,
                    node: k as u16,
                    count: r.count,
                    prec: r.prec,
                    sum: r.sum,
                }
            };
            // Sent again when its kind changes (in contact again: to the owner directly).
            return Some((item, [f64::from(r.count), f64::from(u8::from(!plain))]));
        }
        if k < beliefs_from {
            let (le, end) = ((k - n) / 2, (k - n) % 2);
            let e = &self.local.edges[le];
            let node = e.ends[end] as u16;
            return if e.end_here[end] && !e.factor_here {
                let m = e.from_end[end];
                let item = GbpItem::ToFactor {
                    edge: e.edge,
                    node,
                    eta: m[0],
                    lam: m[1],
                };
                Some((item, m))
            } else if e.factor_here && !e.end_here[end] {
                let m = e.to_end[end];
                let item = GbpItem::ToVariable {
                    edge: e.edge,
                    node,
                    eta: m[0],
                    lam: m[1],
                };
                Some((item, m))
            } else {
                None
            };
        }
        let v = &self.local.vars[k - beliefs_from];
        (v.belief[1] > 0.0).then(|| {
            (
                self.own_belief(v.node as usize).item(v.node as u16),
                v.belief,
            )
        })
    }

    /// A peer said hello (it has just started and holds nothing): every slot whose receiver
    /// is that peer, and every belief, is due again.
    fn on_hello(&mut self, graph: &PatrolGraph, sender: u16) {
        if let Some(l) = &mut self.learn {
            l.on_hello();
        }
        let n = self.own.len();
        for k in 0..n {
            let to = match self.ownership.owner_of_node(k) {
                o if o == self.me => self.backup_of_node(k),
                o => Some(o),
            };
            if to == Some(sender) {
                self.outbox.clear(k);
            }
        }
        for (le, e) in self.local.edges.iter().enumerate() {
            for end in 0..2 {
                let to = if e.factor_here {
                    self.ownership.owner_of_node(e.ends[end] as usize)
                } else {
                    self.ownership.owner_of_edge(graph, e.edge as usize)
                };
                if to == sender {
                    self.outbox.clear(n + 2 * le + end);
                }
            }
        }
        for k in self.first_belief_slot()..self.outbox.slots() {
            self.outbox.clear(k);
        }
    }

    /// The items of one message from `sender`, stamped with its header's `(step, seq)`.
    pub fn on_items(
        &mut self,
        graph: &PatrolGraph,
        sender: u16,
        stamp: Stamp,
        hello: bool,
        items: &[GbpItem],
    ) -> ItemTally {
        let mut tally = ItemTally::default();
        if sender == self.me {
            return tally;
        }
        if usize::from(sender) >= self.ownership.team() {
            tally.refused = items.len() as u64;
            return tally;
        }
        self.membership.heard(sender, stamp.step, true);
        if hello {
            self.on_hello(graph, sender);
        }
        for item in items {
            match self.on_item(graph, sender, stamp, item) {
                Fate::Accepted => tally.accepted += 1,
                Fate::Carried => tally.carried += 1,
                Fate::Stale => tally.stale += 1,
                Fate::NotMine => tally.not_mine += 1,
                Fate::Refused => tally.refused += 1,
            }
        }
        if self
            .learn
            .as_mut()
            .is_some_and(|l| l.advance(self.membership.live()))
        {
            self.apply_model();
        }
        tally
    }

    fn on_item(&mut self, graph: &PatrolGraph, sender: u16, stamp: Stamp, item: &GbpItem) -> Fate {
        match *item {
            GbpItem::Unary { .. } | GbpItem::Factor { .. } => {
                match item.measurement_factor(sender) {
                    // A carried factor's robot is only the message's word (the sender's id
                    // was checked by `on_items`).
                    Some(f) if usize::from(f.robot) < self.ownership.team() => {
                        let row = UnaryRow {
                            robot: f.robot,
                            count: f.count,
                            prec: f.prec,
                            sum: f.sum,
                        };
                        self.on_factor(usize::from(f.node), row, f.carrier)
                    }
                    _ => Fate::Refused,
                }
            }
            GbpItem::ToFactor {
                edge,
                node,
                eta,
                lam,
            } => self.on_edge_item(graph, sender, stamp, edge, node, [eta, lam], false),
            GbpItem::ToVariable {
                edge,
                node,
                eta,
                lam,
            } => self.on_edge_item(graph, sender, stamp, edge, node, [eta, lam], true),
            GbpItem::ModelStat {
                robot,
                epoch,
                part,
                a,
                b,
            } => match &mut self.learn {
                None => Fate::NotMine,
                Some(l) => match l.on_item(robot, epoch, part, a, b) {
                    RecordFate::Accepted => Fate::Accepted,
                    RecordFate::Stale => Fate::Stale,
                    RecordFate::Refused => Fate::Refused,
                },
            },
            GbpItem::Belief { .. } => match CarriedBelief::from_item(item) {
                Some((node, b)) => self.on_belief(usize::from(node), b),
                None => Fate::Refused,
            },
            GbpItem::Heartbeat { robot, step } => {
                if usize::from(robot) >= self.ownership.team() {
                    return Fate::Refused;
                }
                self.membership.heard(robot, step, false);
                Fate::Carried
            }
            GbpItem::Digest {
                patch,
                owner,
                held,
                step,
                seq,
                sum,
            } => {
                if usize::from(patch) >= self.ownership.team()
                    || usize::from(owner) >= self.ownership.team()
                {
                    return Fate::Refused;
                }
                let d = PatchDigest {
                    patch,
                    owner,
                    held,
                    newest: Stamp { step, seq },
                    sum,
                };
                self.carried
                    .on_digest(d, self.ownership.owner_of_patch(patch));
                Fate::Carried
            }
        }
    }

    /// A variable → factor (`to_variable` false) or factor → variable message on `edge`.
    #[allow(clippy::too_many_arguments)]
    fn on_edge_item(
        &mut self,
        graph: &PatrolGraph,
        sender: u16,
        stamp: Stamp,
        edge: u32,
        node: u16,
        m: [f64; 2],
        to_variable: bool,
    ) -> Fate {
        let (edge, node) = (edge as usize, usize::from(node));
        if edge >= graph.edge_count() || !m[0].is_finite() || !(m[1].is_finite() && m[1] >= 0.0) {
            return Fate::Refused;
        }
        let g = graph.edge(edge);
        let end = match node {
            x if x == g.a && x != g.b => 0,
            x if x == g.b => 1,
            _ => return Fate::Refused,
        };
        // The sender must be the one that computes this message.
        let computes = if to_variable {
            self.ownership.owner_of_edge(graph, edge)
        } else {
            self.ownership.owner_of_node(node)
        };
        if computes != sender {
            // Plausible under another view of the owners (one robot heard of a death or a
            // restart before the other): not this robot's to take.
            return Fate::NotMine;
        }
        let le = self.local.edge_of[edge];
        if le == u32::MAX {
            return Fate::NotMine;
        }
        let e = &mut self.local.edges[le as usize];
        let mine = if to_variable {
            e.end_here[end]
        } else {
            e.factor_here
        };
        if !mine {
            return Fate::NotMine;
        }
        let (slot, held) = if to_variable {
            (&mut e.to_end[end], &mut e.to_stamp[end])
        } else {
            (&mut e.from_end[end], &mut e.from_stamp[end])
        };
        if held.is_some_and(|h| h >= stamp) {
            return Fate::Stale;
        }
        *held = Some(stamp);
        *slot = m;
        Fate::Accepted
    }
}

enum Fate {
    Accepted,
    Carried,
    Stale,
    NotMine,
    Refused,
}
