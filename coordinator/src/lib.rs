//! The `swarmrank` command: runs swarms, sweeps experiments and draws figures.

pub mod cli;
pub mod commands;
pub mod config;
pub mod exit;
pub mod figures;
pub mod launch;
pub mod measurements;
pub mod observe;
pub mod output;
pub mod progress;
pub mod replay;
pub mod run;
pub mod sweep;
pub mod view;
