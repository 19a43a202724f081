//! What went wrong outside the plan in a launch, in words (run.json's `launch.problems`, the
//! printed summary) and as an exit code: a run that finished with problems is *degraded*.
//! Planned faults are the experiment, not problems; an agent that died or went silent on its
//! own, a ledger that could not be checked or records that never arrived are.

use crate::exit::Exit;
use crate::run::RunReport;

use super::report::{LaunchInfo, LaunchStop};

/// Every problem of the run, in agent order then run-wide.
pub fn problems(info: &LaunchInfo, report: &RunReport) -> Vec<String> {
    let mut out = Vec::new();
    for a in &info.agents {
        if let Some(step) = a.died_after_step {
            let back = if a.alive_at_end {
                ", restarted by the plan later"
            } else {
                ""
            };
            out.push(format!(
                "agent {} died outside the plan after step {step}{back}",
                a.id
            ));
        }
        if a.alive_at_end && a.stats.is_none() && info.stop != LaunchStop::WorldDied {
            out.push(format!(
                "agent {} gave no final account (stopped from outside or unresponsive)",
                a.id
            ));
        }
    }
    let ledger_sent = info
        .world
        .summary
        .as_ref()
        .is_some_and(|s| !s.ledger.is_empty());
    if ledger_sent && report.ledger.is_none() {
        let silent: Vec<String> = info
            .agents
            .iter()
            .filter(|a| a.alive_at_end && a.stats.is_none())
            .map(|a| a.id.to_string())
            .collect();
        out.push(if silent.is_empty() {
            "the ledger was not checked: a surviving agent's table did not arrive".to_string()
        } else {
            format!(
                "the ledger was not checked: no table from agents {}",
                list(&silent)
            )
        });
    }
    if info.records_missing > 0 {
        out.push(format!(
            "{} step records never reached the coordinator",
            info.records_missing
        ));
    }
    if info.telemetry_malformed > 0 {
        out.push(format!(
            "{} telemetry blobs did not decode",
            info.telemetry_malformed
        ));
    }
    match info.stop {
        LaunchStop::StartTimeout => out.push("not every process was ready in time".into()),
        LaunchStop::AllAgentsDead => out.push("every agent died: the run stopped early".into()),
        LaunchStop::Unknown => out.push("the run ended without a known reason".into()),
        _ => {}
    }
    out
}

/// At most ten ids, then how many more.
fn list(ids: &[String]) -> String {
    match ids.len() {
        0..=10 => ids.join(", "),
        n => format!("{} and {} more", ids[..10].join(", "), n - 10),
    }
}

/// The exit code of a launch that wrote its outputs (`None`: clean).
pub fn exit_of(info: &LaunchInfo) -> Option<Exit> {
    match info.stop {
        LaunchStop::WorldDied | LaunchStop::WorldFailed => Some(Exit::WorldFailed),
        LaunchStop::Interrupted => Some(Exit::Interrupted),
        _ if !info.problems.is_empty() => Some(Exit::Degraded),
        _ => None,
    }
}
