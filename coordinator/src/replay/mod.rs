//! `swarmrank replay`: the paper's real-trial analysis. A recorded trial's measurements are
//! replayed in time order through the three estimators and the exact solve, and every
//! estimate is scored against a survey's ground truth over time.
//!
//! * [`estimators`]: the estimators fed one measurement at a time (shared with
//!   `swarmrank estimate`).
//! * [`evaluate`]: the replay of one trial: figures after every measurement time, final
//!   figures and the convergence time.
//! * [`output`]: `replay.csv`, `replay_series.csv` and the Figure-5-style PNG.
//! * [`recording`]: a run's MCAP recording as a trial (the simulation's truth as ground truth).
//! * [`synthetic`]: a synthetic trial (lobby map, simulated RSSI field, CGG patrol, the real
//!   arrival detector and recorder), so replay is tested without hardware.
//!
//! # What is replayed
//! One statistics table with a row per robot, as the swarm holds it once every message was
//! delivered; the measurements of all robots enter it in `t_s` order (ties: file order). After
//! each distinct measurement time the four estimates (simple mean, visit-weighted mean, GBP with
//! the chosen schedule, exact posterior) are compared with the truth. Lost messages, late
//! merges and the robots' disagreement are not modelled: this is the best the swarm could have
//! known at each moment, which is what the paper's offline analysis of its real trials reports.
//!
//! # Figures
//! Per estimator and evaluation time, over the nodes the estimate knows (an unknown node is
//! left out; `known` says how many): MSE against the truth (dBm²), Spearman ρ, Kendall τ-b and
//! top-k precision (the truth's k best nodes over all nodes; see `swarmrank_agent::metrics`).
//! The final figures are those after the last measurement.
//!
//! **Convergence time** (`convergence_s`): the earliest evaluation time `t` such that at `t`
//! and at every later evaluation time (a) every node has a known estimate and (b) the estimate's
//! Spearman ρ against the truth is within `band` (default 0.05) of its final value. Measured
//! in seconds from the trial start (`t_s = 0`), so the patrol's time to reach every node counts.
//! Empty when the final estimate leaves a node unknown or its ρ is undefined. The mean
//! estimators need every node *visited* for (a); GBP and the exact solve know every node of a
//! connected map from the first measurement on, which is the paper's point.
//!
//! # κ and the units of RSSI
//! The smoothness factor of an edge of length `d` metres has precision `w = κ / d`, i.e. the
//! prior says neighbouring values differ with variance `d / κ` **in the signal's units
//! squared**. The paper's κ = 1 was set for severities in `[0, 1]`: a prior std of 1 over a
//! metre is very weak against values that span 1. In dBm the same κ = 1 means "neighbours 1 m
//! apart differ by about 1 dB", a much *stronger* prior relative to an RSSI field whose nodes
//! span 20-40 dB and whose shadowing varies by several dB over 2 m. Reproducing the paper's
//! relative prior strength on a span of `R` dB takes `κ ≈ 1 / R²` (≈ 0.001 for 30 dB).
//! `--smoothness-kappa` sets κ (default 1, as `swarmrank estimate`), and
//! `--smoothness-kappa variogram` estimates it from each trial's final data (the variogram
//! estimate of `swarmrank_agent::estimate::kappa`; it uses the whole trial, i.e. hindsight).
//! The measurement σ defaults to the pooled std of repeat visits of one node by one robot in
//! that trial.

pub mod estimators;
pub mod evaluate;
pub mod output;
pub mod recording;
pub mod synthetic;

pub use estimators::{ESTIMATORS, EstimatorSet, hindsight_variogram, resolve_sigma};
pub use evaluate::{
    EstimatorResult, ReplayParams, SeriesPoint, TrialReplay, convergence_time, replay_fit,
    replay_trial,
};
