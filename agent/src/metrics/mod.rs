//! Figures of merit computed by the runner at every step: how well estimates rank the nodes
//! ([`ranking`]) and whether the swarm agrees ([`consensus`]).

pub mod consensus;
pub mod ranking;

pub use consensus::{
    AgreementCheck, ConsensusParams, ConsensusTracker, SwarmError, check_agreement, swarm_error,
};
pub use ranking::{
    RankingReport, average_ranks, kendall_tau_b, mse, rank_estimates, spearman, top_k_precision,
};
