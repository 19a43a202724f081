//! What a replica's entry counts would be once an envelope reaches it: the rule of the
//! end-of-run ledger check ("the run stops, the radio does not"), shared by the in-process
//! runner and the world process so both count messages in flight the same way.

use super::{Envelope, Payload};

/// Folds the table entries of `env` into `receiver`'s robot-major `counts` (`robot * nodes +
/// node`) as the agent's merge would: max count per entry; the receiver's own row and its own
/// messages skipped; entries outside the table ignored.
pub fn fold_counts(env: &Envelope, receiver: usize, nodes: usize, counts: &mut [u32]) {
    if usize::from(env.header.sender) == receiver {
        return;
    }
    let Payload::Stats { entries } = &env.payload else {
        return;
    };
    for e in entries {
        let (robot, node) = (usize::from(e.robot), usize::from(e.node));
        if robot == receiver || node >= nodes {
            continue;
        }
        if let Some(c) = counts.get_mut(robot * nodes + node) {
            *c = (*c).max(e.count);
        }
    }
}
