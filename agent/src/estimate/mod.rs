//! Estimators of the per-node signal level and the swarm's shared data.
//!
//! * [`stats_table`]: the per-(robot, node) sufficient-statistics CRDT every robot replicates
//!   (docs/model.md §10(b)); its node totals are the unary factors of the model.
//! * [`sparse_stats`]: the non-empty entries a robot holds in fusion mode `gbp` (its own and,
//!   at the nodes it owns, its peers'), for the baselines and the ledger.
//!   Both tables refuse input by the same rules (`stats_checks`).
//! * [`model`]: the scalar patrol-graph model's parameters (κ, damping, edge precision).
//! * [`gbp`]: Gaussian belief propagation on the patrol graph (the paper's estimator).
//! * [`gbp_message`]: its edge messages (cavity, through the edge factor, damping), shared
//!   with [`distributed`].
//! * [`exact`]: the exact posterior by a direct solve (test oracle).
//! * [`band_order`], [`banded`], [`component_system`]: the banded LDLᵀ the exact solve and the
//!   κ evidence factor the model's system with.
//! * [`means`]: the non-spatial baselines (simple and visit-weighted means).
//! * [`kappa`]: the variogram (moment) estimate of κ.
//! * [`evidence`]: the type-II maximum-likelihood estimate of κ.
//! * [`robust`]: Huber and DCS weights of measurement rows.
//! * [`fusion`]: one replica's table, learned model and GBP, kept consistent.
//! * [`fusion_mode`]: the `fusion` setting, `replica` or `gbp`.
//! * [`distributed`]: fusion mode `gbp`, GBP messages between robots instead of a replica.
//! * [`choice`]: the user's words for them (`auto`, `variogram` or a κ; none, huber or dcs).
//! * [`settings`]: the estimator settings' one home: type, defaults, ranges, the `gbp` rule.
//! * [`model_fit`]: what a replica learns about its model (κ, noise scale, robust weights,
//!   robots' reliability) and the unary factors that follow.
//! * [`joint_pose`]: the joint model of pose offsets and field (`attribution = "joint"`).
//! * [`pose`]: pose-aware attribution (the field's gradient widens a reading's variance).
//! * [`reading`]: one reading and the pose variance of its attribution.
//! * [`precision`]: how a measurement's σ becomes its precision (the caller's choice).
//! * [`value`]: [`Estimate`], Unknown or Known { mean, var }.

pub mod band_order;
pub mod banded;
pub mod choice;
pub mod component_system;
pub mod distributed;
pub mod evidence;
pub mod exact;
pub mod fusion;
pub mod fusion_mode;
pub mod gbp;
pub mod gbp_message;
pub mod joint_pose;
pub mod kappa;
pub mod means;
pub mod model;
pub mod model_fit;
pub mod pose;
pub mod precision;
pub mod reading;
pub mod robust;
pub mod settings;
pub mod sparse_stats;
mod stats_checks;
pub mod stats_table;
pub mod value;

pub use choice::{AUTO_KAPPA_START, KappaSetting, RobustName, fit_settings};
pub use evidence::{KappaFit, kappa_log_evidence, ml_kappa};
pub use exact::exact_solve;
pub use fusion::Fusion;
pub use fusion_mode::FusionMode;
pub use gbp::{ConvergenceReport, GbpState, Schedule, StopReason};
pub use kappa::{KappaEstimate, variogram_kappa};
pub use means::{simple_means, simple_means_into, visit_weighted_means, visit_weighted_means_into};
pub use model::{EdgePrecision, GbpParams, ModelError};
pub use model_fit::{Calibration, FitSettings, ModelFit};
pub use pose::Attribution;
pub use precision::MeasurementPrecision;
pub use reading::{MAX_READING_MAGNITUDE, Reading, plausible_reading};
pub use robust::RobustKernel;
pub use settings::{
    EstimatorSettings, FieldNames, GbpIterations, GbpUnsupported, MAX_KAPPA, SettingsError,
    gbp_unsupported,
};
pub use sparse_stats::{HeldEntry, SparseStats};
pub use stats_table::{Entry, MergeStats, NodeTotals, RobotId, RowDelta, StatsError, StatsTable};
pub use value::Estimate;
