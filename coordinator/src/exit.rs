//! How a command ends, as an exit code a script can branch on. 0 only for a clean run; every
//! other end is a documented code (docs/results.md lists them).

use std::process::ExitCode;

/// A run's end that is not clean.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// An error: nothing, or not everything, was written (1).
    Failed = 1,
    /// SIGINT / SIGTERM / SIGHUP / SIGQUIT: the outputs hold what was collected until then (3).
    Interrupted = 3,
    /// The run finished and its outputs are whole, but something outside the plan happened:
    /// an agent died or gave no final account, the ledger could not be checked, records were
    /// lost (4). run.json's `launch.problems` lists them.
    Degraded = 4,
    /// The world process died or failed: the outputs hold what was collected (5).
    WorldFailed = 5,
}

impl Exit {
    /// How a run with this end (`None`: clean) is called where people read it (the live
    /// view's final state).
    pub fn verdict(exit: Option<Exit>) -> &'static str {
        match exit {
            None => "clean",
            Some(Exit::Degraded) => "degraded",
            Some(Exit::Interrupted) => "interrupted",
            Some(Exit::WorldFailed) => "world-failed",
            Some(Exit::Failed) => "failed",
        }
    }
}

/// A command that ran to an end other than clean (its outputs are written).
#[derive(Debug, thiserror::Error)]
#[error("{summary}")]
pub struct RunEnded {
    pub exit: Exit,
    pub summary: String,
}

/// The exit code of a command's result: [`RunEnded`] carries its own, any other error is 1.
pub fn code(result: &anyhow::Result<()>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => match e.downcast_ref::<RunEnded>() {
            Some(r) => ExitCode::from(r.exit as u8),
            None => ExitCode::from(Exit::Failed as u8),
        },
    }
}
