//! Who owns a patch, and who backs it up, as a function of the live set (rendezvous hashing
//! with a home robot; docs/model.md §17).
//!
//! Patch `p` is the breadth-first patch [`super::Ownership`] cuts for robot `p`. Its
//! preference order is its home robot `p` first, then every other robot by descending
//! `rank(p, r)`, a fixed hash of the pair (ties, which a 64-bit hash makes vanishingly rare,
//! by ascending id). The owner is the first *live* robot of that order and the backup the
//! second. So with everyone alive the partition is the balanced one; when a robot dies only
//! its patches move (each to the next live robot of its own order, spread over the team), the
//! backup of a patch is the robot that takes it over, and a restarted robot gets its patches
//! back. Every robot computes the same order from ids alone: nothing about ownership is sent,
//! only the heartbeats the live set is judged from ([`super::membership`]).

/// A fixed 64-bit mix of `(patch, robot)` (SplitMix64's finaliser; no seed, so every robot
/// and every run agree).
pub fn rank(patch: u16, robot: u16) -> u64 {
    let mut z = ((u64::from(patch) << 16) | u64::from(robot)) ^ 0x5EED_0F5A_4A7E_2026;
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The live robot that comes first in patch `patch`'s order after its home and `skip`
/// (`None`: no live robot other than those).
fn best_other(patch: u16, live: &[bool], skip: Option<u16>) -> Option<u16> {
    let mut best: Option<(u64, u16)> = None;
    for (r, &alive) in live.iter().enumerate() {
        let r = r as u16;
        if !alive || r == patch || Some(r) == skip {
            continue;
        }
        let k = rank(patch, r);
        // Descending rank, then ascending id.
        if best.is_none_or(|(bk, br)| k > bk || (k == bk && r < br)) {
            best = Some((k, r));
        }
    }
    best.map(|(_, r)| r)
}

/// The owner of `patch` among `live` (`live[r]`: robot `r` is believed alive; ids ≥ the team
/// length are not robots). `None` only when nobody is alive.
pub fn owner(patch: u16, live: &[bool]) -> Option<u16> {
    if live.get(usize::from(patch)).copied().unwrap_or(false) {
        Some(patch)
    } else {
        best_other(patch, live, None)
    }
}

/// The backup of `patch` among `live`: the second live robot of its order (`None` when
/// fewer than two are alive).
pub fn backup(patch: u16, live: &[bool]) -> Option<u16> {
    let first = owner(patch, live)?;
    if first == patch {
        best_other(patch, live, None)
    } else {
        best_other(patch, live, Some(first))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn home_first_backup_takes_over_and_only_the_dead_patches_move() {
        let team = 16;
        let all = vec![true; team];
        for p in 0..team as u16 {
            assert_eq!(owner(p, &all), Some(p));
            let b = backup(p, &all).expect("a backup");
            assert_ne!(b, p);
            let mut dead = all.clone();
            dead[usize::from(p)] = false;
            // The backup takes over; every other patch stays where it was.
            assert_eq!(owner(p, &dead), Some(b));
            for q in (0..team as u16).filter(|&q| q != p) {
                assert_eq!(owner(q, &dead), Some(q));
            }
        }
        // The dead robot's patches spread: not all backed up by one robot.
        let backups: std::collections::BTreeSet<u16> =
            (0..team as u16).filter_map(|p| backup(p, &all)).collect();
        assert!(backups.len() > team / 4, "{backups:?}");
        let none = vec![false; team];
        assert_eq!(owner(3, &none), None);
        let one = (0..team).map(|r| r == 5).collect::<Vec<_>>();
        assert_eq!((owner(3, &one), backup(3, &one)), (Some(5), None));
    }
}
