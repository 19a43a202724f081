//! Command-line interface: parses arguments and dispatches to one command module per verb.

use crate::commands;
use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "swarmrank",
    version,
    about = "Collective ranking of environmental signals by a patrolling robot swarm"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// List the embedded patrol maps with node and edge counts.
    Maps(commands::maps::MapsArgs),
    /// Print the mis-ordering → σ calibration table and draw the curve (paper Figure 2).
    Calibrate(commands::calibrate::CalibrateArgs),
    /// Run one swarm in this process (deterministic for a seed).
    Run(commands::run::RunArgs),
    /// Estimate every node from recorded measurements (`robot,node,value[,step]` CSV).
    Estimate(commands::estimate::EstimateArgs),
    /// Run an experiment grid (conditions × seeds) in parallel; resumable.
    Sweep(commands::sweep::SweepArgs),
    /// Run the swarm as processes: a world and one process per agent over iceoryx2.
    Launch(commands::launch::LaunchArgs),
    /// Play a recording (`--mcap`) in the live view in a browser.
    View(commands::view::ViewArgs),
    /// Replay recorded trials through the estimators against a survey's ground truth (Figure 5).
    Replay(commands::replay::ReplayArgs),
    /// Write a synthetic trial folder (lobby, simulated RSSI field, CGG patrol) for tests.
    #[command(hide = true)]
    SynthTrial(commands::replay::SynthTrialArgs),
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(swarmrank_protocol::log_style::colour_on_stderr())
        .with_target(false)
        .try_init();
    // Checked before any work, so a typo is not found after an hour of `sweep`.
    if let Err(e) = crate::progress::plain_every() {
        eprintln!("error: {e}");
        return crate::exit::code(&Err(anyhow::anyhow!(e)));
    }
    let result = match cli.command {
        Command::Maps(a) => commands::maps::run(a),
        Command::Calibrate(a) => commands::calibrate::run(a),
        Command::Run(a) => commands::run::run(a),
        Command::Launch(a) => commands::launch::run(a),
        Command::Sweep(a) => commands::sweep::run(a),
        Command::Estimate(a) => commands::estimate::run(a),
        Command::Replay(a) => commands::replay::run(a),
        Command::View(a) => commands::view::run(a),
        Command::SynthTrial(a) => commands::replay::run_synth(a),
    };
    if let Err(e) = &result {
        match e.downcast_ref::<crate::exit::RunEnded>() {
            Some(ended) => eprintln!("swarmrank: {ended}"),
            None => eprintln!("error: {}", describe(e)),
        }
    }
    crate::exit::code(&result)
}

/// An error and its causes on one line (see [`swarmrank_agent::error_text`]).
pub fn describe(e: &anyhow::Error) -> String {
    swarmrank_agent::error_text::describe(e.as_ref())
}

#[cfg(test)]
mod tests {
    use super::{Cli, describe};
    use clap::CommandFactory;

    /// Every flag and argument of every verb (hidden ones included) and of every nested
    /// sub-command says what it is in `--help`.
    #[test]
    fn every_flag_of_every_verb_has_help_text() {
        fn walk(cmd: &clap::Command, path: &str, missing: &mut Vec<String>) {
            for arg in cmd.get_arguments() {
                let id = arg.get_id().as_str();
                // clap's own --help and --version.
                if id == "help" || id == "version" {
                    continue;
                }
                let said = arg.get_help().or(arg.get_long_help());
                if said.is_none_or(|h| h.to_string().trim().is_empty()) {
                    missing.push(format!("{path} {id}"));
                }
            }
            for sub in cmd.get_subcommands() {
                if sub.get_name() == "help" {
                    continue;
                }
                let sub_path = format!("{path} {}", sub.get_name());
                if sub.get_about().is_none() {
                    missing.push(format!("{sub_path} (the verb itself)"));
                }
                walk(sub, &sub_path, missing);
            }
        }
        let cmd = Cli::command();
        let mut missing = Vec::new();
        walk(&cmd, "swarmrank", &mut missing);
        assert!(cmd.get_subcommands().count() >= 9, "the verbs are walked");
        assert!(missing.is_empty(), "no help text: {missing:#?}");
    }

    #[derive(Debug, thiserror::Error)]
    #[error("grid world: {0}")]
    struct Outer(#[source] std::io::Error);

    #[test]
    fn a_cause_already_in_the_message_is_not_repeated() {
        let io = std::io::Error::other("node 3 lies outside the grid");
        let e = anyhow::Error::new(Outer(io)).context("loading map `x`");
        assert_eq!(
            describe(&e),
            "loading map `x`: grid world: node 3 lies outside the grid"
        );
    }
}
