//! Who a robot believes alive, from what it hears (docs/model.md §17).
//!
//! A heartbeat is a robot's step: every message's header is its sender's, heard directly, and
//! robots relay the newest heartbeat they know of others ([`crate::wire::GbpItem::Heartbeat`],
//! a few per announcement, round-robin), so a robot out of range is still heard of through
//! those that met it. Heartbeats are soft state (the newest replaces the rest), so relays
//! never mislead. A robot is *suspected* (believed dead) once `timeout` steps passed without a
//! fresher heartbeat, and alive again as soon as one arrives; a robot never suspects itself.
//! Until it has heard of a robot at all, a robot counts that robot as heard at its own first
//! step, so a (re)started robot does not suspect the whole team at once. Sans I/O: steps in,
//! verdicts out; every robot that heard the same heartbeats by the same step agrees.

/// Steps without a fresher heartbeat after which a robot is suspected, at least: longer than
/// the gap between a patrolling robot's announcements (it speaks when it reaches a node) with
/// room for relays. Grows with the team ([`suspect_after`]) because a relayed heartbeat waits
/// its turn in the round-robin.
pub const SUSPECT_AFTER_STEPS: u64 = 200;

/// Heartbeats of others relayed per announcement.
pub const HEARTBEATS_PER_ANNOUNCEMENT: usize = 4;

/// How long a robot of a team of `team` may go unheard before it is suspected: the floor, or
/// twice a full round-robin of relayed heartbeats if that takes longer.
pub fn suspect_after(team: usize) -> u64 {
    SUSPECT_AFTER_STEPS.max(2 * (team / HEARTBEATS_PER_ANNOUNCEMENT) as u64)
}

#[derive(Debug, Clone)]
pub struct Membership {
    me: u16,
    timeout: u64,
    /// The first step this incarnation saw (`None` before any).
    born: Option<u64>,
    /// The newest heartbeat heard of every robot, directly or relayed.
    last: Vec<Option<u64>>,
    /// The newest heartbeat heard directly (a message from that robot).
    direct: Vec<Option<u64>>,
    live: Vec<bool>,
    now: u64,
    /// No live robot's heartbeat expires before this step (a scan is due after it).
    next_expiry: u64,
    /// The live set changed since the last [`Membership::tick`].
    changed: bool,
    relay_cursor: usize,
}

impl Membership {
    pub fn new(team: usize, me: u16) -> Membership {
        Membership {
            me,
            timeout: suspect_after(team),
            born: None,
            last: vec![None; team],
            direct: vec![None; team],
            live: vec![true; team],
            now: 0,
            next_expiry: 0,
            changed: false,
            relay_cursor: 0,
        }
    }

    pub fn live(&self) -> &[bool] {
        &self.live
    }

    pub fn is_live(&self, robot: u16) -> bool {
        self.live.get(usize::from(robot)).copied().unwrap_or(false)
    }

    pub fn now(&self) -> u64 {
        self.now
    }

    fn heard_at(&self, robot: usize) -> u64 {
        self.last[robot].or(self.born).unwrap_or(self.now)
    }

    /// Whether `robot` was heard from directly within the last `within` steps.
    pub fn heard_directly(&self, robot: u16, within: u64) -> bool {
        self.direct
            .get(usize::from(robot))
            .copied()
            .flatten()
            .is_some_and(|s| s.saturating_add(within) >= self.now)
    }

    /// A heartbeat of `robot` at `step` (`direct`: its own message). Returns false when
    /// `robot` is not a team member.
    pub fn heard(&mut self, robot: u16, step: u64, direct: bool) -> bool {
        let r = usize::from(robot);
        if r >= self.last.len() {
            return false;
        }
        if direct {
            self.direct[r] = self.direct[r].max(Some(step));
        }
        if self.last[r].is_some_and(|l| l >= step) {
            return true;
        }
        self.last[r] = Some(step);
        if !self.live[r] && step.saturating_add(self.timeout) >= self.now {
            self.live[r] = true;
            self.changed = true;
            self.next_expiry = self.next_expiry.min(step.saturating_add(self.timeout));
        }
        true
    }

    /// Advances to step `now` (never backwards) and judges the live set. Returns whether it
    /// changed since the last call.
    pub fn tick(&mut self, now: u64) -> bool {
        self.now = self.now.max(now);
        if self.born.is_none() {
            self.born = Some(self.now);
            self.next_expiry = self.now.saturating_add(self.timeout);
        }
        if self.now > self.next_expiry {
            let mut next = u64::MAX;
            for r in 0..self.live.len() {
                if r == usize::from(self.me) {
                    continue;
                }
                let expiry = self.heard_at(r).saturating_add(self.timeout);
                let alive = expiry >= self.now;
                if alive != self.live[r] {
                    self.live[r] = alive;
                    self.changed = true;
                }
                if alive {
                    next = next.min(expiry);
                }
            }
            self.next_expiry = next;
        }
        std::mem::take(&mut self.changed)
    }

    /// Up to `k` heartbeats of live robots other than `me` to relay, round-robin.
    pub fn relay(&mut self, k: usize) -> Vec<(u16, u64)> {
        let team = self.last.len();
        let mut out = Vec::new();
        for _ in 0..team {
            if out.len() == k {
                break;
            }
            let r = self.relay_cursor % team.max(1);
            self.relay_cursor = (r + 1) % team.max(1);
            if r != usize::from(self.me)
                && self.live[r]
                && let Some(s) = self.last[r]
            {
                out.push((r as u16, s));
            }
        }
        out
    }

    pub fn heap_bytes(&self) -> usize {
        (self.last.capacity() + self.direct.capacity()) * std::mem::size_of::<Option<u64>>()
            + self.live.capacity()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suspicion_after_the_timeout_and_revival_on_a_fresher_heartbeat() {
        let t = suspect_after(4);
        let mut m = Membership::new(4, 0);
        assert!(!m.tick(10));
        for r in 1..4 {
            m.heard(r, 10, true);
        }
        m.heard(2, 50, false);
        assert!(!m.tick(10 + t));
        assert!(m.tick(11 + t), "robots 1 and 3 suspected");
        assert_eq!(m.live(), &[true, false, true, false]);
        // A stale relayed heartbeat does not revive; a fresh one does.
        m.heard(1, 10, false);
        assert!(!m.tick(12 + t));
        m.heard(1, 12 + t, false);
        assert!(m.tick(12 + t));
        assert!(m.is_live(1));
        assert!(m.tick(51 + t), "robot 2's relayed heartbeat ran out");
        assert!(!m.is_live(2));
        assert!(m.is_live(0), "never suspects itself");
        assert!(m.heard_directly(3, 10 * t) && !m.heard_directly(2, 0));
        assert_eq!(m.relay(8), vec![(1, 12 + t)]);
    }

    #[test]
    fn a_robot_never_heard_of_counts_from_the_first_step() {
        let t = suspect_after(3);
        let mut m = Membership::new(3, 1);
        assert!(!m.tick(500));
        assert!(!m.tick(500 + t));
        assert!(m.tick(501 + t));
        assert_eq!(m.live(), &[false, true, false]);
    }
}
