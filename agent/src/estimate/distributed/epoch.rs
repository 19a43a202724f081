//! Epochs of a learned model in fusion mode `gbp` (docs/model.md, "Learning without anyone
//! holding all the data"): a versioned table of every robot's statistics, relayed like the
//! rest of the soft state, and the rule by which every robot switches to the same κ and
//! noise scales at the same epoch.
//!
//! * **Records.** At epoch `e` (model `m_e`) each robot publishes one record: `m_e` itself and
//!   its [`OwnerStats`] computed under `m_e`, in [`PARTS`] wire items
//!   ([`GbpItem::ModelStat`]). A record is immutable: first wins per `(robot, epoch, part)`,
//!   so duplicates, reordering and relays change nothing, and loss is repaired by relaying
//!   (every robot forwards what it accepts, and refreshes one record per announcement).
//! * **Switch.** A robot that holds complete records of *every* robot at an epoch `k` at or
//!   above its own computes `m_{k+1}` = [`next_model`] of that set (robot order) and moves to
//!   `k + 1`. Every robot computes from the same set, so every robot's κ is bit-identical at
//!   every epoch; since a robot publishes at `k + 1` only after switching, no robot can get
//!   two epochs ahead of another, and the records of the epoch before a robot's own, kept
//!   and relayed, are all a laggard or a restarted robot needs to catch up.
//! * **When.** A robot publishes once its patch has been quiet for [`QUIET_BEFORE_PUBLISH`]
//!   announcements (its statistics are those of the converged model), or after [`MAX_WAIT`]
//!   announcements regardless, and only while a run of epochs is under way: until the
//!   model has settled ([`super::model_stats::KAPPA_TOL`]), when its own data grew like the
//!   replica's refit rule ([`REFIT_MIN_NEW`], [`REFIT_GROWTH`]), or when any peer has
//!   published at its epoch. A settled swarm sends no records.
//!
//! * **Gone for good.** A robot this robot suspects ([`super::membership`]) is not waited
//!   for: an epoch is complete once every robot not suspected has its complete record there
//!   (and this robot its own at its own epoch, or at a later one that a peer's record at a
//!   still later epoch shows the swarm went past without it: a restarted robot catching
//!   up), a suspected robot's record entering if it is complete,
//!   and a robot without one counting as no statistics (no edges, no scatter: the team's
//!   noise scale for its readings, which its patch's new owner now holds). The dead
//!   robot's patch is the new owner's, so its edges and readings enter that owner's record.
//!   Robots that judged a dead robot at different moments may compute one epoch from
//!   different sets; the next epoch heals that, because every set there is the same (a
//!   dead robot publishes nothing new). So a switch whose set of robots left out differs
//!   from the previous switch's makes every robot publish once more at the new epoch
//!   ([`Learner::advance`]), settled or not: the epoch after it is computed from one set by
//!   all, and the epochs end with one model on every live robot. A left-out robot heard
//!   again (restarted) makes every robot publish at its epoch, settled or not, so the
//!   restarted robot finds records past the last epoch it can complete and catches up.

use std::collections::VecDeque;

use super::DistributedError;
use super::local::{LocalGraph, UnaryRow};
use super::model_stats::{EpochModel, MAX_COMPONENTS, OwnerStats, next_model, patch_stats};
use crate::estimate::model::{EdgePrecision, GbpParams};
use crate::estimate::model_fit::{REFIT_GROWTH, REFIT_MIN_NEW, scatter_of};
use crate::estimate::stats_table::Entry;
use crate::map::{NodeId, PatrolGraph};
use crate::wire::GbpItem;

/// Wire items per record.
pub const PARTS: usize = 6;
/// A robot publishes after this many announcements without GBP news...
pub const QUIET_BEFORE_PUBLISH: u32 = 2;
/// ... or after this many since it wanted to, whatever its patch does.
pub const MAX_WAIT: u32 = 10;
/// Epochs of records kept per robot (its own epoch's, the one before, and one ahead).
const KEPT_EPOCHS: usize = 3;

/// What became of one record item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordFate {
    Accepted,
    Stale,
    Refused,
}

#[derive(Debug, Clone)]
struct Slot {
    epoch: u16,
    parts: [Option<[f64; 2]>; PARTS],
}

impl Slot {
    fn complete(&self) -> bool {
        self.parts.iter().all(Option::is_some)
    }
}

/// One robot's side of the learned model.
#[derive(Debug, Clone)]
pub struct Learner {
    me: u16,
    params: GbpParams,
    epoch: u16,
    model: EpochModel,
    /// Every robot's noise scale `s²_r` under the current model.
    scales: Vec<f64>,
    /// Records by robot, at most [`KEPT_EPOCHS`] epochs each, ascending.
    table: Vec<Vec<Slot>>,
    /// Parts to send (own and relayed), oldest first.
    due: VecDeque<(u16, u16, u8)>,
    refresh: usize,
    base: Vec<f64>,
    /// Edge lengths by edge id (the weights at a new κ).
    lengths: Vec<f64>,
    label: Vec<usize>,
    sizes: Vec<usize>,
    /// `Σ p z²` of this robot's own readings at every node.
    own_sq: Vec<f64>,
    /// Own and held readings at this robot's last record.
    last: (u64, u64),
    wait: u32,
    quiet_streak: u32,
    wants: bool,
    /// Components holding a measured node by the last switch's records (the mask of
    /// [`next_model`]'s `N − c`): where an edge GBP has not reached yet still counts.
    known: u64,
    /// The robots the last switch left out (suspected, no complete record), by id.
    left_out: Vec<u16>,
    /// The last switch left out a different set than the one before: publish at this epoch
    /// even if the model has settled (see the module header).
    republish: bool,
}

fn threshold(x: u64) -> u64 {
    let grown = (x as f64 * (1.0 + REFIT_GROWTH)).ceil() as u64;
    grown.max(x + REFIT_MIN_NEW)
}

/// Whether part `part` of a record carries values it can carry.
fn part_ok(part: usize, a: f64, b: f64) -> bool {
    let count = |x: f64| x >= 0.0 && x.fract() == 0.0 && x < 2f64.powi(52);
    a.is_finite()
        && b.is_finite()
        && match part {
            0 => a > 0.0 && b > 0.0,
            1 => true,
            2 => count(a) && a <= f64::from(u32::MAX) && (b == 0.0 || b == 1.0),
            3 => a >= 0.0 && count(b),
            4 => a >= 0.0 && b >= 0.0,
            5 => count(a) && count(b),
            _ => false,
        }
}

fn encode(m: &EpochModel, s: &OwnerStats) -> [[f64; 2]; PARTS] {
    [
        [m.kappa, m.noise],
        [m.t_prev, m.h_prev],
        [f64::from(m.iter), f64::from(u8::from(m.settled))],
        [s.q, s.mask as f64],
        [s.ss, s.dof],
        [s.own as f64, s.held as f64],
    ]
}

fn decode(p: &[[f64; 2]; PARTS]) -> (EpochModel, OwnerStats) {
    let m = EpochModel {
        kappa: p[0][0],
        noise: p[0][1],
        t_prev: p[1][0],
        h_prev: p[1][1],
        iter: p[2][0] as u32,
        settled: p[2][1] == 1.0,
    };
    let s = OwnerStats {
        q: p[3][0],
        mask: p[3][1] as u64,
        ss: p[4][0],
        dof: p[4][1],
        own: p[5][0] as u64,
        held: p[5][1] as u64,
    };
    (m, s)
}

impl Learner {
    pub fn new(
        graph: &PatrolGraph,
        params: GbpParams,
        me: u16,
        team: usize,
    ) -> Result<Learner, DistributedError> {
        let label = graph.components();
        let count = label.iter().copied().max().map_or(0, |m| m + 1);
        if count > MAX_COMPONENTS {
            return Err(DistributedError::UnsupportedFit(
                "a learned κ (smoothness_kappa = auto) on a map of more than 52 components",
            ));
        }
        let mut sizes = vec![0usize; count];
        for &c in &label {
            sizes[c] += 1;
        }
        let base = GbpParams {
            kappa: 1.0,
            ..params
        }
        .edge_weights(graph)?;
        Ok(Learner {
            me,
            params,
            epoch: 0,
            model: EpochModel::initial(params.kappa),
            scales: vec![1.0; team],
            table: vec![Vec::new(); team],
            due: VecDeque::new(),
            refresh: 0,
            base,
            lengths: graph.edges().iter().map(|e| e.length_m).collect(),
            own_sq: vec![0.0; label.len()],
            label,
            sizes,
            last: (0, 0),
            wait: 0,
            quiet_streak: 0,
            wants: false,
            known: 0,
            left_out: Vec::new(),
            republish: false,
        })
    }

    pub fn epoch(&self) -> u16 {
        self.epoch
    }
    pub fn model(&self) -> &EpochModel {
        &self.model
    }
    /// The model's parameters (κ learned, the rest configured).
    pub fn params(&self) -> GbpParams {
        GbpParams {
            kappa: self.model.kappa,
            ..self.params
        }
    }
    /// Every robot's noise scale `s²_r`, by robot id.
    pub fn scales(&self) -> &[f64] {
        &self.scales
    }
    /// Whether this robot wants to publish and is waiting for its patch to settle.
    pub fn pending(&self) -> bool {
        self.wants
    }

    pub fn record_own(&mut self, node: NodeId, value: f64, precision: f64) {
        self.own_sq[node] += precision * value * value;
    }

    fn slot(&self, robot: usize, epoch: u16) -> Option<&Slot> {
        self.table[robot].iter().find(|s| s.epoch == epoch)
    }

    /// Called at every announcement with whether the patch had GBP news: publishes this
    /// robot's record when due (see the module header).
    /// `live` is who this robot believes alive: a robot the last switch left out that is
    /// heard again makes it publish at its epoch (the restarted robot catches up on it).
    pub(super) fn poll(
        &mut self,
        gbp_quiet: bool,
        local: &LocalGraph,
        own: &[UnaryRow],
        live: &[bool],
    ) {
        self.quiet_streak = if gbp_quiet { self.quiet_streak + 1 } else { 0 };
        let me = usize::from(self.me);
        if self.slot(me, self.epoch).is_some() {
            self.wants = false;
            self.republish = false;
            return;
        }
        let own_count: u64 = own.iter().map(|r| u64::from(r.count)).sum();
        let held: u64 = local
            .vars
            .iter()
            .flat_map(|v| &v.rows)
            .map(|r| u64::from(r.count))
            .sum();
        let grew = own_count >= threshold(self.last.0) || held >= threshold(self.last.1);
        let peer_started =
            (0..self.table.len()).any(|r| r != me && self.slot(r, self.epoch).is_some());
        let revived = self
            .left_out
            .iter()
            .any(|&r| r != self.me && live.get(usize::from(r)).copied().unwrap_or(false));
        let due = self.wants || !self.model.settled || grew || peer_started;
        if !(due || self.republish || revived) {
            return;
        }
        if !self.wants {
            self.wants = true;
            self.wait = 0;
        }
        self.wait += 1;
        if self.quiet_streak < QUIET_BEFORE_PUBLISH && self.wait < MAX_WAIT {
            return;
        }
        let mut stats = patch_stats(local, &self.base, &self.label, self.known);
        let entries = own.iter().zip(&self.own_sq).map(|(r, &sq)| Entry {
            count: r.count,
            prec_sum: r.prec,
            weighted_sum: r.sum,
            sq_sum: sq,
            ..Entry::default()
        });
        let rows: Vec<Entry> = entries.filter(|e| e.count > 1).collect();
        (stats.ss, stats.dof) = scatter_of(&rows);
        stats.own = own_count;
        debug_assert_eq!(stats.held, held);
        self.last = (own_count, held);
        self.wants = false;
        self.republish = false;
        let parts = encode(&self.model, &stats);
        for (k, p) in parts.iter().enumerate() {
            self.insert(self.me, self.epoch, k, *p);
        }
    }

    /// Stores part `part` of `robot`'s record at `epoch` (first wins) and queues it to send.
    fn insert(&mut self, robot: u16, epoch: u16, part: usize, v: [f64; 2]) -> RecordFate {
        let slots = &mut self.table[usize::from(robot)];
        let k = match slots.binary_search_by_key(&epoch, |s| s.epoch) {
            Ok(k) => k,
            Err(k) => {
                if slots.len() == KEPT_EPOCHS && k == 0 {
                    return RecordFate::Stale;
                }
                slots.insert(
                    k,
                    Slot {
                        epoch,
                        parts: [None; PARTS],
                    },
                );
                if slots.len() > KEPT_EPOCHS {
                    slots.remove(0);
                    k - 1
                } else {
                    k
                }
            }
        };
        if slots[k].parts[part].is_some() {
            return RecordFate::Stale;
        }
        slots[k].parts[part] = Some(v);
        self.due.push_back((robot, epoch, part as u8));
        RecordFate::Accepted
    }

    /// A record item heard from a peer (its own or relayed).
    pub fn on_item(&mut self, robot: u16, epoch: u16, part: u8, a: f64, b: f64) -> RecordFate {
        let part = usize::from(part);
        if usize::from(robot) >= self.table.len() || part >= PARTS || !part_ok(part, a, b) {
            return RecordFate::Refused;
        }
        if epoch.saturating_add(1) < self.epoch {
            return RecordFate::Stale;
        }
        self.insert(robot, epoch, part, [a, b])
    }

    /// A peer said hello (it holds nothing): every record held is due again.
    pub fn on_hello(&mut self) {
        for (r, slots) in self.table.iter().enumerate() {
            for s in slots {
                for (k, p) in s.parts.iter().enumerate() {
                    if p.is_some() {
                        self.due.push_back((r as u16, s.epoch, k as u8));
                    }
                }
            }
        }
    }

    /// Switches to the next epoch for every complete set of records at or above this
    /// robot's epoch, `live` being who it believes alive (by robot id). Returns whether the
    /// model changed.
    pub fn advance(&mut self, live: &[bool]) -> bool {
        let mut changed = false;
        while let Some((k, included)) = self.complete_epoch(live) {
            let mut header = None;
            let mut stats = Vec::with_capacity(self.table.len());
            let mut left_out = Vec::new();
            for (r, slots) in self.table.iter().enumerate() {
                let slot = slots.iter().find(|s| s.epoch == k);
                match slot.filter(|_| included[r]) {
                    Some(slot) => {
                        let (m, s) = decode(&slot.parts.map(|p| p.unwrap_or([0.0; 2])));
                        header.get_or_insert(m);
                        stats.push(s);
                    }
                    None => {
                        left_out.push(r as u16);
                        stats.push(OwnerStats::default());
                    }
                }
            }
            let Some(header) = header else {
                return changed;
            };
            let (next, scales) = next_model(&header, &stats, &self.sizes);
            changed |= next.kappa != self.model.kappa || scales != self.scales;
            self.model = next;
            self.scales = scales;
            self.known = stats.iter().fold(0u64, |m, s| m | s.mask);
            self.epoch = k + 1;
            self.wants = false;
            self.republish = left_out != self.left_out;
            self.left_out = left_out;
            for slots in &mut self.table {
                slots.retain(|s| s.epoch >= k);
            }
        }
        changed
    }

    /// The lowest epoch at or above this robot's own that is complete (see the module
    /// header), with which robots' records enter it.
    fn complete_epoch(&self, live: &[bool]) -> Option<(u16, Vec<bool>)> {
        if self.epoch == u16::MAX {
            return None;
        }
        let mut candidates: Vec<u16> = self
            .table
            .iter()
            .flatten()
            .map(|s| s.epoch)
            .filter(|&k| k >= self.epoch && k < u16::MAX)
            .collect();
        candidates.sort_unstable();
        candidates.dedup();
        let me = usize::from(self.me);
        let ahead = |k: u16| {
            let later = |(r, slots): (usize, &Vec<Slot>)| {
                r != me && slots.iter().any(|s| s.epoch > k && s.complete())
            };
            self.table.iter().enumerate().any(later)
        };
        candidates.into_iter().find_map(|k| {
            let mut included = vec![false; self.table.len()];
            for (r, slots) in self.table.iter().enumerate() {
                included[r] = slots.iter().any(|s| s.epoch == k && s.complete());
                // Who is not waited for at `k`: a robot this one suspects, and this robot
                // itself past its own epoch once a peer's record at a later epoch shows the
                // others went past `k` without it.
                let excused = if r == me {
                    k > self.epoch && ahead(k)
                } else {
                    !live.get(r).copied().unwrap_or(true)
                };
                if !included[r] && !excused {
                    return None;
                }
            }
            included.contains(&true).then_some((k, included))
        })
    }

    /// Up to `max_due` queued parts, then `refresh` records resent round-robin (one robot's
    /// newest complete record each), as wire items; and how many were due (news).
    pub fn take(&mut self, max_due: usize, refresh: usize) -> (usize, Vec<GbpItem>) {
        let mut items = Vec::new();
        while items.len() < max_due {
            let Some((robot, epoch, part)) = self.due.pop_front() else {
                break;
            };
            if let Some(v) = self
                .slot(usize::from(robot), epoch)
                .and_then(|s| s.parts[usize::from(part)])
            {
                items.push(item(robot, epoch, part, v));
            }
        }
        let due = items.len();
        let team = self.table.len();
        for _ in 0..refresh.min(team) {
            let r = self.refresh % team;
            self.refresh = (r + 1) % team;
            if let Some(s) = self.table[r].iter().rev().find(|s| s.complete()) {
                for (k, p) in s.parts.iter().enumerate() {
                    if let Some(v) = *p {
                        items.push(item(r as u16, s.epoch, k as u8, v));
                    }
                }
            }
        }
        (due, items)
    }

    /// The edge precisions of the current model, by graph edge id: the formula of
    /// [`GbpParams::edge_weight`] (`κ / d` or `κ`), so the exact solve at this κ is the oracle
    /// bit for bit in its weights.
    pub fn weights(&self) -> Vec<f64> {
        let kappa = self.model.kappa;
        match self.params.edge_precision {
            EdgePrecision::Constant => vec![kappa; self.lengths.len()],
            EdgePrecision::InverseDistance => self.lengths.iter().map(|d| kappa / d).collect(),
        }
    }

    /// Approximate heap bytes held.
    pub fn heap_bytes(&self) -> usize {
        use std::mem::size_of;
        self.table
            .iter()
            .map(|s| s.capacity() * size_of::<Slot>())
            .sum::<usize>()
            + self.table.capacity() * size_of::<Vec<Slot>>()
            + self.due.capacity() * size_of::<(u16, u16, u8)>()
            + (self.scales.capacity()
                + self.base.capacity()
                + self.lengths.capacity()
                + self.own_sq.capacity())
                * size_of::<f64>()
            + (self.label.capacity() + self.sizes.capacity()) * size_of::<usize>()
    }
}

fn item(robot: u16, epoch: u16, part: u8, v: [f64; 2]) -> GbpItem {
    GbpItem::ModelStat {
        robot,
        epoch,
        part,
        a: v[0],
        b: v[1],
    }
}
