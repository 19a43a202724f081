//! Figures of merit computed by the runner at every step: how well estimates rank the nodes
//! ([`ranking`]), whether the swarm agrees ([`consensus`], [`swarm_consensus`]) and the
//! swarm as its telemetry shows it ([`swarm_view`]).

pub mod consensus;
mod kendall;
pub mod ranking;
pub mod swarm_consensus;
pub mod swarm_view;

pub use consensus::{
    AgreementCheck, ConsensusParams, ConsensusTracker, SwarmError, check_agreement, swarm_error,
};
pub use ranking::{
    RankingReport, average_ranks, kendall_tau_b, mse, rank_estimates, spearman, top_k_precision,
};
pub use swarm_consensus::{Observation, SwarmConsensus};
pub use swarm_view::SwarmView;
