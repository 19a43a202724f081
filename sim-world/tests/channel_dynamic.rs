//! Run-time changes of the channel: loss, range, partitions without a fixed end, and dropping
//! what is queued for a killed receiver.

use swarmrank_agent::wire::{Envelope, Header, PROTOCOL_VERSION, Payload};
use swarmrank_sim_world::channel::{Channel, CommsConfig};
use swarmrank_sim_world::faults::FaultAction;

fn env(sender: u16, seq: u64) -> Envelope {
    Envelope {
        header: Header {
            version: PROTOCOL_VERSION,
            run_id: 1,
            sender,
            seq,
            step: 0,
        },
        payload: Payload::Visit { node: 1, next: 2 },
    }
}

const POS: [[f64; 2]; 4] = [[0.0, 0.0], [3.0, 0.0], [10.0, 0.0], [20.0, 0.0]];
const ALIVE: [bool; 4] = [true; 4];

/// Every agent broadcasts once at `step`; returns (receiver, sender) delivered at `step + 1`.
fn round(c: &mut Channel, step: u64) -> Vec<(usize, u16)> {
    for a in 0..4 {
        c.send(step, a, &env(a as u16, step), &POS, &ALIVE);
    }
    c.deliver(step + 1)
        .into_iter()
        .map(|(r, e)| (r, e.header.sender))
        .collect()
}

#[test]
fn full_loss_drops_everything_from_that_step_and_recovers() {
    let mut c = Channel::new(CommsConfig::default(), 3, 4);
    assert_eq!(round(&mut c, 1).len(), 12);
    assert!(c.apply(&FaultAction::SetLoss { loss: 1.0 }));
    for step in 2..50 {
        assert!(round(&mut c, step).is_empty(), "step {step}");
    }
    assert_eq!(c.stats().dropped_loss, 48 * 12);
    c.set_loss(0.0);
    assert_eq!(round(&mut c, 50).len(), 12);
}

#[test]
fn range_changes_at_run_time() {
    let mut c = Channel::new(CommsConfig::default(), 3, 4);
    assert!(c.apply(&FaultAction::SetRange { range_m: Some(5.0) }));
    // Only 0 and 1 are within 5 m of each other.
    assert_eq!(round(&mut c, 1), vec![(0, 1), (1, 0)]);
    assert!(c.apply(&FaultAction::SetRange { range_m: None }));
    assert_eq!(round(&mut c, 2).len(), 12);
}

#[test]
fn a_runtime_partition_blocks_across_groups_until_healed() {
    let mut c = Channel::new(CommsConfig::default(), 3, 4);
    let start = FaultAction::PartitionStart {
        id: 7,
        groups: vec![vec![0, 1], vec![2]],
    };
    assert!(c.apply(&start));
    for step in 1..100 {
        // Within {0, 1} only; 2 is alone; 3 is in no group and hears nobody.
        assert_eq!(round(&mut c, step), vec![(0, 1), (1, 0)], "step {step}");
    }
    // Healing another id changes nothing.
    c.heal_partition(8);
    assert_eq!(round(&mut c, 100).len(), 2);
    assert!(c.apply(&FaultAction::PartitionHeal { id: 7 }));
    assert_eq!(round(&mut c, 101).len(), 12);
    assert_eq!(c.stats().dropped_partition, 100 * 10);
}

#[test]
fn overlapping_runtime_partitions_each_block() {
    let mut c = Channel::new(CommsConfig::default(), 3, 4);
    c.start_partition(1, vec![vec![0, 1, 2, 3]]);
    c.start_partition(2, vec![vec![0, 1], vec![2, 3]]);
    assert_eq!(round(&mut c, 1), vec![(0, 1), (1, 0), (2, 3), (3, 2)]);
    c.heal_partition(2);
    assert_eq!(round(&mut c, 2).len(), 12);
}

#[test]
fn forget_receiver_drops_what_is_queued_for_it() {
    let cfg = CommsConfig {
        latency_steps: 5,
        ..CommsConfig::default()
    };
    let mut c = Channel::new(cfg, 3, 4);
    for step in 1..=3 {
        for a in 0..4 {
            c.send(step, a, &env(a as u16, step), &POS, &ALIVE);
        }
    }
    assert_eq!(c.in_flight(), 36);
    assert_eq!(c.forget_receiver(2), 9);
    assert_eq!(c.forget_receiver(2), 0);
    assert_eq!(c.in_flight(), 27);
    assert_eq!(c.stats().dropped_dead, 9);
    let got: Vec<(usize, Envelope)> = (1..=10).flat_map(|s| c.deliver(s)).collect();
    assert_eq!(got.len(), 27);
    assert!(got.iter().all(|(r, _)| *r != 2));
    // Messages sent after the receiver is gone (not alive) count as dropped too.
    c.send(20, 0, &env(0, 20), &POS, &[true, true, false, true]);
    assert_eq!(c.stats().dropped_dead, 10);
    assert_eq!(c.deliver(30).len(), 2);
}

#[test]
fn apply_declines_the_other_kinds() {
    let mut c = Channel::new(CommsConfig::default(), 3, 4);
    for a in [
        FaultAction::Kill { agent: 1 },
        FaultAction::Restart { agent: 1 },
        FaultAction::Pause { agent: 1 },
        FaultAction::Resume { agent: 1 },
        FaultAction::SensorClear { agent: 1 },
    ] {
        assert!(!c.apply(&a), "{a:?}");
    }
    assert_eq!(round(&mut c, 1).len(), 12);
}
