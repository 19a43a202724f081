//! The faults carried out in a run, written back in the `--fault` syntax a user types
//! ([`super::flag`]): `kill:1@80`, `pause:2@100..400`, `partition:0,1|2,3@100..200`. An
//! action that starts a window is paired with the action that ends it (same `[[faults]]`
//! entry, same agent or partition); a window the run did not reach the end of is written
//! `FROM..` (open).

use super::action::{FaultAction, FaultEvent, SensorFault};

/// The events of a run, in order, each window written once at its start. Takes anything that
/// says what happened when and from which entry: a plan's [`FaultEvent`]s, or the faults a
/// world carried out.
pub fn as_flags<'a>(
    events: impl IntoIterator<Item = (u64, usize, &'a FaultAction)>,
) -> Vec<String> {
    let events: Vec<FaultEvent> = events
        .into_iter()
        .map(|(step, spec, action)| FaultEvent {
            step,
            action: action.clone(),
            spec,
        })
        .collect();
    let mut out = Vec::new();
    for (i, e) in events.iter().enumerate() {
        let until = || closing_step(&events[i + 1..], e);
        let window = |from: u64| match until() {
            Some(to) => format!("{from}..{to}"),
            None => format!("{from}.."),
        };
        let flag = match &e.action {
            FaultAction::Kill { agent } => format!("kill:{agent}@{}", e.step),
            FaultAction::Restart { agent } => format!("restart:{agent}@{}", e.step),
            FaultAction::SetLoss { loss } => format!("loss:{loss}@{}", e.step),
            FaultAction::SetRange { range_m: Some(m) } => format!("range:{m}@{}", e.step),
            FaultAction::SetRange { range_m: None } => format!("range:global@{}", e.step),
            FaultAction::Pause { agent } => format!("pause:{agent}@{}", window(e.step)),
            FaultAction::PartitionStart { groups, .. } => {
                let groups: Vec<String> = groups
                    .iter()
                    .map(|g| g.iter().map(usize::to_string).collect::<Vec<_>>().join(","))
                    .collect();
                format!("partition:{}@{}", groups.join("|"), window(e.step))
            }
            FaultAction::SensorFault { agent, fault } => {
                let (kind, value) = match *fault {
                    SensorFault::Stuck(v) => ("stuck", v),
                    SensorFault::Bias(b) => ("bias", b),
                    SensorFault::NoiseFactor(f) => ("noise", f),
                    SensorFault::Outliers { rate, .. } => ("outliers", rate),
                };
                format!("{kind}:{agent}={value}@{}", window(e.step))
            }
            // Written with the action that opened the window.
            FaultAction::Resume { .. }
            | FaultAction::PartitionHeal { .. }
            | FaultAction::SensorClear { .. } => continue,
        };
        out.push(flag);
    }
    out
}

/// The step of the first later event that closes the window `open` starts.
fn closing_step(later: &[FaultEvent], open: &FaultEvent) -> Option<u64> {
    later
        .iter()
        .find(|e| e.spec == open.spec && closes(&open.action, &e.action))
        .map(|e| e.step)
}

fn closes(open: &FaultAction, close: &FaultAction) -> bool {
    match (open, close) {
        (FaultAction::Pause { agent: a }, FaultAction::Resume { agent: b })
        | (FaultAction::SensorFault { agent: a, .. }, FaultAction::SensorClear { agent: b }) => {
            a == b
        }
        (FaultAction::PartitionStart { id: a, .. }, FaultAction::PartitionHeal { id: b }) => a == b,
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::faults::{FaultPlan, parse_fault_flag};

    fn event(step: u64, spec: usize, action: FaultAction) -> FaultEvent {
        FaultEvent { step, action, spec }
    }

    #[test]
    fn kills_and_restarts_read_as_typed() {
        let events = [
            event(80, 0, FaultAction::Kill { agent: 1 }),
            event(200, 1, FaultAction::Restart { agent: 1 }),
            event(300, 2, FaultAction::SetRange { range_m: None }),
        ];
        assert_eq!(
            as_flags(events.iter().map(|e| (e.step, e.spec, &e.action))),
            ["kill:1@80", "restart:1@200", "range:global@300"]
        );
    }

    #[test]
    fn windows_are_paired_and_an_open_one_says_so() {
        let events = [
            event(100, 0, FaultAction::Pause { agent: 2 }),
            event(150, 1, FaultAction::Pause { agent: 3 }),
            event(400, 0, FaultAction::Resume { agent: 2 }),
        ];
        assert_eq!(
            as_flags(events.iter().map(|e| (e.step, e.spec, &e.action))),
            ["pause:2@100..400", "pause:3@150.."]
        );
    }

    /// What `as_flags` writes parses back into the flag it came from.
    #[test]
    fn flags_round_trip_through_the_parser_and_the_plan() {
        let flags = [
            "kill:3@500",
            "restart:3@900",
            "pause:2@100..400",
            "partition:0,1|2,3@100..200",
            "loss:0.5@300",
            "range:10@300",
            "stuck:1=0.9@0..500",
            "bias:4=0.2@0..500",
            "noise:5=3@0..500",
            "outliers:6=0.1@0..500",
        ];
        let specs: Vec<_> = flags
            .iter()
            .map(|f| parse_fault_flag(f).expect("parses"))
            .collect();
        let plan = FaultPlan::resolve(&specs, 8, 1000, 7).expect("resolves");
        let mut written = as_flags(plan.events().iter().map(|e| (e.step, e.spec, &e.action)));
        let mut expected: Vec<String> = flags.iter().map(|f| f.to_string()).collect();
        written.sort();
        expected.sort();
        assert_eq!(written, expected);
    }
}
