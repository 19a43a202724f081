//! Store–carry–forward of the owners' beliefs (docs/model.md §17).
//!
//! Every robot keeps, per node, the newest owner belief it has seen, with the owner's
//! identity and version (the owner's `(step, round)` when the value last moved), and the
//! owner's simple and visit-weighted baselines there. A copy only ever replaces an older one,
//! so relaying can never count anything twice, and it never enters a factor: it is what a
//! robot ranks the nodes it does not own from. Memory: one entry per node.
//!
//! Anti-entropy, bounded per announcement whatever the team size: a robot names a few
//! patches per announcement in a *digest* (how many of the patch's beliefs it holds from the
//! patch's owner, the newest version among them and a checksum of all their versions); a
//! robot that hears a digest that differs from its own for that patch owes the beliefs newer
//! than the digest's newest, or, when that does not tell them apart, the whole patch (copies
//! only replace older ones, so both sides sending everything ends with both equal), and
//! forwards up to a cap per announcement, the rest carried over. Equal digests owe nothing,
//! so once the copies agree the forwarding stops. So beliefs travel as far as robots carry them, past
//! any one radio hop, and a robot that never meets an owner still ranks its nodes.

use super::Stamp;
use crate::estimate::value::Estimate;
use crate::wire::GbpItem;

/// Patches named per announcement in digests.
pub const DIGESTS_PER_ANNOUNCEMENT: usize = 4;
/// Owed beliefs forwarded per announcement.
pub const FORWARDS_PER_ANNOUNCEMENT: usize = 16;

/// An owner's belief of one node as carried: `(η, Λ)` and the owner's baselines there
/// (`[mean, var]`; `None`: the owner held no reading at the node).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CarriedBelief {
    pub owner: u16,
    pub version: Stamp,
    pub eta: f64,
    pub lam: f64,
    pub simple: Option<[f64; 2]>,
    pub weighted: Option<[f64; 2]>,
}

impl CarriedBelief {
    /// The node and belief a [`GbpItem::Belief`] carries (`None` for any other item): the one
    /// place the wire item becomes the carried register, for received and published beliefs.
    pub fn from_item(item: &GbpItem) -> Option<(u16, CarriedBelief)> {
        let GbpItem::Belief {
            node,
            owner,
            step,
            seq,
            eta,
            lam,
            simple,
            weighted,
        } = *item
        else {
            return None;
        };
        let version = Stamp { step, seq };
        Some((
            node,
            CarriedBelief {
                owner,
                version,
                eta,
                lam,
                simple,
                weighted,
            },
        ))
    }

    pub fn estimate(&self) -> Estimate {
        Estimate::from_information(self.eta, self.lam)
    }

    pub fn item(&self, node: u16) -> GbpItem {
        GbpItem::Belief {
            node,
            owner: self.owner,
            step: self.version.step,
            seq: self.version.seq,
            eta: self.eta,
            lam: self.lam,
            simple: self.simple,
            weighted: self.weighted,
        }
    }

    /// Whether `self` should replace `held` for a robot that believes `view_owner` owns the
    /// node: a copy from the believed owner beats one from anyone else (after a takeover, or
    /// a restart, the views settle and so do the copies); otherwise the newer version wins.
    pub fn supersedes(&self, held: &CarriedBelief, view_owner: u16) -> bool {
        match (self.owner == view_owner, held.owner == view_owner) {
            (true, false) => true,
            (false, true) => false,
            _ => self.version > held.version,
        }
    }
}

/// The baseline of an estimate as carried.
pub fn baseline(e: Estimate) -> Option<[f64; 2]> {
    match e {
        Estimate::Known { mean, var } => Some([mean, var]),
        Estimate::Unknown => None,
    }
}

/// A carried baseline as an estimate.
pub fn baseline_estimate(b: Option<[f64; 2]>) -> Estimate {
    match b {
        Some([mean, var]) if mean.is_finite() && var.is_finite() && var >= 0.0 => {
            Estimate::Known { mean, var }
        }
        _ => Estimate::Unknown,
    }
}

/// One patch as a digest names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PatchDigest {
    pub patch: u16,
    /// The owner the counted beliefs come from.
    pub owner: u16,
    pub held: u16,
    /// The newest version held (`(0, 0)` when none).
    pub newest: Stamp,
    /// Wrapping sum of a hash of every held `(node, version)`.
    pub sum: u64,
}

/// A node's version, mixed for the digest checksum.
fn version_hash(node: u32, v: Stamp) -> u64 {
    let mut z = (u64::from(node) << 40)
        ^ v.step.rotate_left(17)
        ^ v.seq.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[derive(Debug, Clone)]
pub struct Carried {
    beliefs: Vec<Option<CarriedBelief>>,
    /// Nodes of every patch (CSR: `patch_nodes[start[p]..start[p + 1]]`).
    start: Vec<u32>,
    patch_nodes: Vec<u32>,
    owed: Vec<bool>,
    owed_list: Vec<u32>,
    digest_cursor: usize,
}

impl Carried {
    /// A store for `nodes` nodes cut into patches by `patch_of`, over `patches` patches.
    pub fn new(nodes: usize, patches: usize, patch_of: impl Fn(usize) -> u16) -> Carried {
        let mut start = vec![0u32; patches + 1];
        for i in 0..nodes {
            start[usize::from(patch_of(i)) + 1] += 1;
        }
        for p in 0..patches {
            start[p + 1] += start[p];
        }
        let mut fill = start.clone();
        let mut patch_nodes = vec![0u32; nodes];
        for i in 0..nodes {
            let p = usize::from(patch_of(i));
            patch_nodes[fill[p] as usize] = i as u32;
            fill[p] += 1;
        }
        Carried {
            beliefs: vec![None; nodes],
            start,
            patch_nodes,
            owed: vec![false; nodes],
            owed_list: Vec::new(),
            digest_cursor: 0,
        }
    }

    pub fn get(&self, node: usize) -> Option<&CarriedBelief> {
        self.beliefs.get(node).and_then(Option::as_ref)
    }

    /// Stores `b` at `node` if it supersedes what is held (see [`CarriedBelief::supersedes`]).
    pub fn offer(&mut self, node: usize, b: CarriedBelief, view_owner: u16) -> bool {
        let take = match &self.beliefs[node] {
            None => true,
            Some(held) => b.supersedes(held, view_owner),
        };
        if take {
            self.beliefs[node] = Some(b);
        }
        take
    }

    /// Overwrites `node` with this robot's own publication.
    pub fn publish(&mut self, node: usize, b: CarriedBelief) {
        self.beliefs[node] = Some(b);
    }

    fn nodes_of(&self, patch: usize) -> &[u32] {
        &self.patch_nodes[self.start[patch] as usize..self.start[patch + 1] as usize]
    }

    fn digest_of(&self, patch: usize, owner: u16) -> PatchDigest {
        let mut d = PatchDigest {
            patch: patch as u16,
            owner,
            held: 0,
            newest: Stamp { step: 0, seq: 0 },
            sum: 0,
        };
        for &i in self.nodes_of(patch) {
            if let Some(b) = &self.beliefs[i as usize]
                && b.owner == owner
            {
                d.held = d.held.saturating_add(1);
                d.newest = d.newest.max(b.version);
                d.sum = d.sum.wrapping_add(version_hash(i, b.version));
            }
        }
        d
    }

    /// The next `k` patches' digests, round-robin (`owner_of_patch`: this robot's view).
    pub fn take_digests(
        &mut self,
        k: usize,
        owner_of_patch: impl Fn(u16) -> u16,
    ) -> Vec<PatchDigest> {
        let patches = self.start.len() - 1;
        let mut out = Vec::new();
        for _ in 0..k.min(patches) {
            let p = self.digest_cursor % patches;
            self.digest_cursor = (p + 1) % patches;
            out.push(self.digest_of(p, owner_of_patch(p as u16)));
        }
        out
    }

    /// A peer's digest: what of that patch this robot holds from its view's owner and the
    /// peer may lack is owed (see the module header). Returns false for a patch that does
    /// not exist.
    pub fn on_digest(&mut self, d: PatchDigest, view_owner: u16) -> bool {
        let p = usize::from(d.patch);
        if p + 1 >= self.start.len() {
            return false;
        }
        let mine = self.digest_of(p, view_owner);
        let same = PatchDigest {
            patch: d.patch,
            ..mine
        } == d;
        if same || mine.held == 0 {
            return true;
        }
        // Newer beliefs than any the peer holds; else, with nothing to tell them apart
        // (another owner's copies, or as many and as new but different), the whole patch.
        let all = d.owner != view_owner
            || (mine.newest <= d.newest
                && (mine.held > d.held || (mine.held == d.held && mine.newest == d.newest)));
        if mine.newest <= d.newest && !all {
            return true;
        }
        let (lo, hi) = (self.start[p] as usize, self.start[p + 1] as usize);
        for k in lo..hi {
            let i = self.patch_nodes[k] as usize;
            let Some(b) = &self.beliefs[i] else { continue };
            if b.owner == view_owner && (all || b.version > d.newest) && !self.owed[i] {
                self.owed[i] = true;
                self.owed_list.push(i as u32);
            }
        }
        true
    }

    /// Another robot was heard sending `b` at `node`: if this robot owed a copy no newer, that
    /// one has answered for it (in range, the peer that asked heard it too; out of range its
    /// next digest asks again), so one forward answers a digest rather than every listener's.
    pub fn heard_sent(&mut self, node: usize, b: &CarriedBelief) {
        if self.owed.get(node).copied().unwrap_or(false)
            && self.beliefs[node]
                .as_ref()
                .is_some_and(|h| h.owner == b.owner && h.version <= b.version)
        {
            self.owed[node] = false;
        }
    }

    /// Up to `k` owed beliefs to forward, oldest-owed first.
    pub fn take_forwards(&mut self, k: usize) -> Vec<GbpItem> {
        let mut out = Vec::new();
        let mut used = 0;
        for &i in &self.owed_list {
            if out.len() == k {
                break;
            }
            used += 1;
            let i = i as usize;
            if !std::mem::replace(&mut self.owed[i], false) {
                continue; // answered by another robot
            }
            if let Some(b) = &self.beliefs[i] {
                out.push(b.item(i as u16));
            }
        }
        self.owed_list.drain(..used);
        out
    }

    pub fn heap_bytes(&self) -> usize {
        use std::mem::size_of;
        self.beliefs.capacity() * size_of::<Option<CarriedBelief>>()
            + (self.start.capacity() + self.patch_nodes.capacity() + self.owed_list.capacity())
                * size_of::<u32>()
            + self.owed.capacity()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn b(owner: u16, step: u64, eta: f64) -> CarriedBelief {
        CarriedBelief {
            owner,
            version: Stamp { step, seq: 0 },
            eta,
            lam: 1.0,
            simple: None,
            weighted: Some([eta, 1.0]),
        }
    }

    #[test]
    fn newest_wins_and_the_believed_owner_beats_anyone_else() {
        let mut c = Carried::new(4, 2, |i| (i / 2) as u16);
        assert!(c.offer(0, b(0, 5, 1.0), 0));
        assert!(!c.offer(0, b(0, 4, 2.0), 0), "older");
        assert!(!c.offer(0, b(0, 5, 2.0), 0), "same version");
        assert!(c.offer(0, b(0, 6, 3.0), 0));
        // An interim owner's newer copy loses to the believed owner's, and vice versa.
        assert!(!c.offer(0, b(1, 9, 4.0), 0));
        assert!(c.offer(0, b(1, 2, 4.0), 1));
        assert_eq!(c.get(0).map(|x| x.eta), Some(4.0));
    }

    #[test]
    fn a_digest_owes_what_the_peer_lacks_and_forwards_are_capped() {
        let mut c = Carried::new(6, 2, |i| (i / 3) as u16);
        for i in 0..3 {
            c.offer(i, b(0, 10 + i as u64, i as f64), 0);
        }
        let mine = c.take_digests(4, |p| p);
        assert_eq!(mine.len(), 2);
        assert_eq!((mine[0].held, mine[0].newest.step), (3, 12));
        assert_eq!((mine[1].held, mine[1].newest.step), (0, 0));
        // A peer in the same state is owed nothing.
        assert!(c.on_digest(mine[0], 0));
        assert!(c.take_forwards(16).is_empty());
        // A peer whose newest is 11 is owed node 2 only.
        let mut peer = Carried::new(6, 2, |i| (i / 3) as u16);
        for i in 0..2 {
            peer.offer(i, b(0, 10 + i as u64, i as f64), 0);
        }
        let d = peer.take_digests(2, |p| p)[0];
        assert!(c.on_digest(d, 0));
        let f = c.take_forwards(16);
        assert!(matches!(f[..], [GbpItem::Belief { node: 2, .. }]), "{f:?}");
        // As many, as new, but different: the whole patch, capped per call and carried over.
        let mut peer = Carried::new(6, 2, |i| (i / 3) as u16);
        for (i, v) in [(0, 10), (1, 9), (2, 12)] {
            peer.offer(i, b(0, v, i as f64), 0);
        }
        let d = peer.take_digests(2, |p| p)[0];
        assert_eq!((d.held, d.newest), (mine[0].held, mine[0].newest));
        assert_ne!(d.sum, mine[0].sum);
        assert!(c.on_digest(d, 0));
        assert_eq!(c.take_forwards(2).len(), 2);
        assert_eq!(c.take_forwards(2).len(), 1);
        assert!(c.take_forwards(2).is_empty());
        // A peer that is ahead is owed nothing (it will repair this robot instead).
        let mut ahead = c.clone();
        ahead.offer(0, b(0, 20, 5.0), 0);
        assert!(c.on_digest(ahead.take_digests(2, |p| p)[0], 0));
        assert!(c.take_forwards(16).is_empty());
    }
}
