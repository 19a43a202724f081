//! The faults carried out in a run, written back in the `--fault` syntax a user types
//! ([`super::flag`]): `kill:1@80`, `pause:2@100..400`, `partition:0,1|2,3@100..200`. An
//! action that starts a window is paired with the action that ends it (same `[[faults]]`
//! entry, same agent or partition); a window the run did not reach the end of is written
//! `FROM..` (open).

use super::action::{FaultAction, FaultEvent, SensorFault};
use super::flag::FlagText;
use super::spec::{
    AgentAt, AgentWindow, DEFAULT_OUTLIER_SIGMAS, FaultSpec, LossSpec, PartitionSpec, RangeSpec,
    SensorSpec,
};

/// The events of a run, in order, each window written once at its start. Takes anything that
/// says what happened when and from which entry: a plan's [`FaultEvent`]s, or the faults a
/// world carried out. The text is [`FlagText`]'s, the parser's own syntax.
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
        let until = closing_step(&events[i + 1..], e);
        // Written with the action that opened the window.
        let Some(spec) = as_spec(e, until.unwrap_or(e.step)) else {
            continue;
        };
        let text = FlagText {
            spec: &spec,
            open: until.is_none(),
        };
        out.push(text.to_string());
    }
    out
}

/// The spec a user would write for event `e` (a window ending at `until`); `None` for an
/// action that closes a window.
fn as_spec(e: &FaultEvent, until: u64) -> Option<FaultSpec> {
    let (from, at) = (e.step, e.step);
    Some(match &e.action {
        &FaultAction::Kill { agent } => FaultSpec::Kill(AgentAt { agent, at }),
        &FaultAction::Restart { agent } => FaultSpec::Restart(AgentAt { agent, at }),
        &FaultAction::SetLoss { loss } => FaultSpec::Loss(LossSpec { at, value: loss }),
        &FaultAction::SetRange { range_m } => FaultSpec::Range(RangeSpec { at, range_m }),
        &FaultAction::Pause { agent } => FaultSpec::Pause(AgentWindow { agent, from, until }),
        FaultAction::PartitionStart { groups, .. } => FaultSpec::Partition(PartitionSpec {
            groups: groups.clone(),
            from,
            until,
        }),
        &FaultAction::SensorFault { agent, fault } => {
            let mut s = SensorSpec {
                agent,
                from,
                until,
                stuck: None,
                bias: None,
                noise_factor: None,
                outliers: None,
                outlier_sigmas: None,
            };
            match fault {
                SensorFault::Stuck(v) => s.stuck = Some(v),
                SensorFault::Bias(b) => s.bias = Some(b),
                SensorFault::NoiseFactor(f) => s.noise_factor = Some(f),
                SensorFault::Outliers { rate, sigmas } => {
                    s.outliers = Some(rate);
                    s.outlier_sigmas = (sigmas != DEFAULT_OUTLIER_SIGMAS).then_some(sigmas);
                }
            }
            FaultSpec::Sensor(s)
        }
        FaultAction::Resume { .. }
        | FaultAction::PartitionHeal { .. }
        | FaultAction::SensorClear { .. } => return None,
    })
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
            "outliers:7=0.1@0..500+sigmas:6",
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
