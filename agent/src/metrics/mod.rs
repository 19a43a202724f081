//! Figures of merit computed by the runner at every step: how well estimates rank the nodes
//! ([`ranking`]) and whether the swarm agrees ([`consensus`], [`swarm_consensus`]).

pub mod consensus;
mod kendall;
pub mod ranking;
pub mod swarm_consensus;

pub use consensus::{
    AgreementCheck, ConsensusParams, ConsensusTracker, SwarmError, check_agreement, swarm_error,
};
pub use ranking::{
    RankingReport, average_ranks, kendall_tau_b, mse, rank_estimates, spearman, top_k_precision,
};
pub use swarm_consensus::{Observation, SwarmConsensus};
