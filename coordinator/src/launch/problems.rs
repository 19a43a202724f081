//! What went wrong outside the plan in a launch, in words (run.json's `launch.problems`, the
//! printed summary) and as an exit code: a run that finished with problems is *degraded*.
//! Planned faults are the experiment, not problems; an agent that died or went silent on its
//! own, a ledger that could not be checked or records that never arrived are.

use swarmrank_protocol::launch_spec::ClockMode;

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
    }
    // One line for them all: a swarm that never started has a thousand of them.
    let silent: Vec<String> = info
        .agents
        .iter()
        .filter(|a| a.alive_at_end && a.stats.is_none() && !world_gone(info))
        .map(|a| a.id.to_string())
        .collect();
    match silent.len() {
        0 => {}
        1 => out.push(format!(
            "agent {} gave no final account (stopped from outside or unresponsive)",
            silent[0]
        )),
        _ => out.push(format!(
            "agents {} gave no final account (stopped from outside or unresponsive)",
            list(&silent)
        )),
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
    if let Some(n) = lockstep_timeouts(info) {
        out.push(format!(
            "{n} lockstep steps closed at the step timeout ({} ms without a reply) with a live \
             agent's reply missing: the run is not the reproducible one (raise \
             --step-timeout-ms)",
            step_timeout_ms(info).unwrap_or_default()
        ));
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
    if let Some(f) = &info.world.failed {
        out.push(format!("the world process ended outside the plan: {f}"));
    }
    match info.stop {
        LaunchStop::StartTimeout => out.push("not every process was ready in time".into()),
        // Every agent down for good by the plan is the plan (`run` ends there too, cleanly);
        // a death outside it is the problem, and then so is the early end.
        LaunchStop::AllAgentsDead if !info.dead_agents.is_empty() => {
            out.push("every agent died: the run stopped early".into())
        }
        LaunchStop::Unknown => out.push("the run ended without a known reason".into()),
        _ => {}
    }
    out
}

/// The world died or failed: the agents' final accounts, which travel through it, cannot come.
fn world_gone(info: &LaunchInfo) -> bool {
    matches!(info.stop, LaunchStop::WorldDied | LaunchStop::WorldFailed)
}

fn step_timeout_ms(info: &LaunchInfo) -> Option<u64> {
    match info.clock_mode {
        ClockMode::Lockstep {
            step_timeout_ms, ..
        } => Some(step_timeout_ms),
        _ => None,
    }
}

/// Lockstep steps that closed without a reply (realtime steps close at their tick by design).
/// An agent killed from outside is detected and stops being awaited, so what remains is a
/// live agent that did not answer in time: busy, stopped from outside or hung.
fn lockstep_timeouts(info: &LaunchInfo) -> Option<u64> {
    step_timeout_ms(info)?;
    let n = info.world.summary.as_ref()?.step_timeouts;
    (n > 0).then_some(n)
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
    exit_for(info.stop, !info.problems.is_empty())
}

/// The rule of [`exit_of`]: how the run stopped, and whether it had problems.
fn exit_for(stop: LaunchStop, any_problems: bool) -> Option<Exit> {
    match stop {
        LaunchStop::WorldDied | LaunchStop::WorldFailed => Some(Exit::WorldFailed),
        LaunchStop::Interrupted => Some(Exit::Interrupted),
        _ if any_problems => Some(Exit::Degraded),
        _ => None,
    }
}

/// How a run ended, read back from its run.json by [`exit_of`]'s rule (for the live view and
/// a recording's report): the exit code and the problems.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunEnd {
    /// `clean`, `degraded`, `interrupted` or `world-failed` ([`Exit::verdict`]).
    pub verdict: &'static str,
    pub exit_code: u8,
    /// run.json's `launch.stop` (`None`: an in-process `run`, which has no launch section).
    pub stop: Option<LaunchStop>,
    /// run.json's `launch.problems`.
    pub problems: Vec<String>,
}

/// [`RunEnd`] of a run.json. `swarmrank run` writes no `launch` section: it has no processes
/// to lose and ends clean whenever it writes its outputs. A `launch` section that does not
/// parse is an error naming the field.
pub fn end_of_run_json(run: &serde_json::Value) -> Result<RunEnd, String> {
    let Some(launch) = run.get("launch") else {
        return Ok(RunEnd {
            verdict: Exit::verdict(None),
            exit_code: 0,
            stop: None,
            problems: Vec::new(),
        });
    };
    let stop: LaunchStop = serde_json::from_value(launch["stop"].clone())
        .map_err(|e| format!("run.json launch.stop: {e}"))?;
    let problems: Vec<String> = serde_json::from_value(launch["problems"].clone())
        .map_err(|e| format!("run.json launch.problems: {e}"))?;
    let exit = exit_for(stop, !problems.is_empty());
    Ok(RunEnd {
        verdict: Exit::verdict(exit),
        exit_code: exit.map_or(0, |e| e as u8),
        stop: Some(stop),
        problems,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_json_reads_back_to_the_exit_codes_rule() {
        let launch = |stop: &str, problems: &[&str]| serde_json::json!({ "launch": { "stop": stop, "problems": problems } });
        let end = end_of_run_json(&launch("step-limit", &[])).unwrap();
        assert_eq!((end.verdict, end.exit_code), ("clean", 0));
        let end = end_of_run_json(&launch("step-limit", &["agent 3 died"])).unwrap();
        assert_eq!((end.verdict, end.exit_code), ("degraded", 4));
        assert_eq!(end.problems, ["agent 3 died"]);
        let end = end_of_run_json(&launch("interrupted", &[])).unwrap();
        assert_eq!((end.verdict, end.exit_code), ("interrupted", 3));
        let end = end_of_run_json(&launch("world-died", &["x"])).unwrap();
        assert_eq!((end.verdict, end.exit_code), ("world-failed", 5));
        let run = end_of_run_json(&serde_json::json!({ "report": {} })).unwrap();
        assert_eq!((run.verdict, run.stop), ("clean", None));
        let bad = end_of_run_json(&launch("sideways", &[])).unwrap_err();
        assert!(bad.contains("launch.stop"), "{bad}");
    }
}
