//! Experiment sweeps: a grid of conditions × seeds run in parallel, resumable, with summary
//! tables and the paper's Figure 3 layout.

pub mod experiment;
pub mod runner;
pub mod summary;

pub use experiment::{Condition, Experiment};
pub use runner::{SweepOptions, run_sweep};
pub use summary::{SummaryRow, summarise};
