//! What a replica's entry counts would be once an envelope reaches it: the rule of the
//! end-of-run ledger check ("the run stops, the radio does not"), shared by the in-process
//! runner and the world process so both count messages in flight the same way.

use super::{Envelope, GbpItem, Payload};

/// Folds the table entries of `env` into `receiver`'s robot-major `counts` (`robot * nodes +
/// node`) as the agent's merge would: max count per entry; the receiver's own row and its own
/// messages skipped; entries outside the table ignored.
pub fn fold_counts(env: &Envelope, receiver: usize, nodes: usize, counts: &mut [u32]) {
    if usize::from(env.header.sender) == receiver {
        return;
    }
    let entries = match &env.payload {
        Payload::Stats { entries } => entries,
        Payload::Gbp { items, .. } => {
            // Fusion mode `gbp`: a unary factor carries its sender's count at a node. Folded
            // for every receiver; the ledger check only asks the node's owner for it.
            let sender = usize::from(env.header.sender);
            for item in items {
                if let GbpItem::Unary { node, count, .. } = *item
                    && usize::from(node) < nodes
                    && let Some(c) = counts.get_mut(sender * nodes + usize::from(node))
                {
                    *c = (*c).max(count);
                }
            }
            return;
        }
        _ => return,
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
