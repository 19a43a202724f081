//! The `swarmrank` command: runs swarms, sweeps experiments and draws figures.

pub mod figures;
