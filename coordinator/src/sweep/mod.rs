//! Experiment sweeps: a grid of conditions × seeds run in parallel, resumable, with summary
//! tables, the paper's Figure 3 layout and the channel figures (metrics against message loss
//! or communication range); split into shards for a cluster and merged back.

pub mod axis_figure;
pub mod experiment;
pub mod facet_series;
pub mod fusion_figure;
pub mod fusion_rule;
pub mod merge;
pub mod progress;
pub mod range_value;
pub mod runner;
pub mod shard;
pub mod shard_manifest;
pub mod summary;
pub mod sweep_row;

pub use experiment::{Condition, Experiment};
pub use merge::merge_shards;
pub use range_value::RangeValue;
pub use runner::{SweepOptions, run_shard, run_sweep};
pub use shard::Shard;
pub use summary::{SummaryRow, summarise};
pub use sweep_row::{ChannelColumns, PoseColumns, ScenarioColumn, SweepRow};
