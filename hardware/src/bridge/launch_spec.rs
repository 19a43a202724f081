//! The agent's [`LaunchSpec`] for this rover, built from the bridge configuration (pure).
//!
//! On a rover there is no coordinator: every bridge builds the spec of its own agent from its
//! own TOML. Agents of one trial must agree on everything that goes into a message or a
//! decision — the run id, the team size, the map, the strategy and its edge costs — so all of
//! it derives from `[swarm]`/`[patrol]` keys that docs/rovers.md asks to keep identical on every
//! rover; only `patrol.robot` differs.
//!
//! * **Clock.** Realtime at `agent.tick_hz`: the bridge ticks the agent, and a "step" is one
//!   tick. Edge travel times in steps are `length / patrol.speed_mps · tick_hz` (ceiling, at
//!   least 1), the strategy's notion of how far a neighbour is.
//! * **Measurement unit.** The value of a visit is the mean RSSI of the dwell window **in
//!   dBm** (as recorded in `measurements.csv` and read by `swarmrank replay`), so the
//!   measurement precision is `1 / agent.measurement_sigma_db²` in dBm⁻² and κ is in
//!   m·dBm⁻² (`agent.smoothness_kappa`: `auto`, the default, learns it; a fixed 0.001 ≈ 1/R² for a
//!   30 dB span reproduces the paper's relative prior strength).
//! * **World fields** are unused by an agent; they are filled with neutral values.

use swarmrank_agent::machine::AgentParams;
use swarmrank_agent::machine::params::TeamSettings;
use swarmrank_agent::map::PatrolGraph;
use swarmrank_agent::patrol::{PatrolKind, PatrolParams};
use swarmrank_protocol::launch_spec::{ClockMode, LaunchSpec, WorldSpec};

use super::config::{BridgeConfig, ConfigError};
use super::swarm_config::run_id;

/// Travel time of every edge in ticks at the configured speed and tick rate.
pub fn edge_cost_steps(graph: &PatrolGraph, speed_mps: f64, tick_hz: f64) -> Vec<f64> {
    graph
        .edges()
        .iter()
        .map(|e| (e.length_m / speed_mps * tick_hz).ceil().max(1.0))
        .collect()
}

/// The map as the agent should resolve it: an existing path made absolute (the agent may run
/// in another directory), an embedded name as is.
pub fn map_reference(map: &str) -> String {
    let p = std::path::Path::new(map);
    if p.exists() {
        std::fs::canonicalize(p).map_or_else(|_| map.to_owned(), |a| a.display().to_string())
    } else {
        map.to_owned()
    }
}

/// The launch spec of this rover's agent (the team's params for every id, as the agent
/// indexes them by `--id`).
pub fn launch_spec(config: &BridgeConfig, graph: &PatrolGraph) -> Result<LaunchSpec, ConfigError> {
    let patrol: PatrolKind =
        config
            .patrol
            .strategy
            .parse()
            .map_err(
                |e: swarmrank_agent::patrol::PatrolError| ConfigError::Invalid {
                    field: "patrol.strategy",
                    value: format!("{:?}", config.patrol.strategy),
                    reason: e.to_string(),
                },
            )?;
    let a = &config.agent;
    let s = &config.swarm;
    let id = run_id(s);
    let sigma = a.measurement_sigma_db;
    let est = a.estimator_settings();
    let team = TeamSettings {
        team_size: s.size,
        run_id: id,
        seed: s.seed,
        patrol,
        patrol_params: PatrolParams::default(),
        measurement_precision: 1.0 / (sigma * sigma),
        // Rovers' links are never ideal (a peer not connected yet, a cut, a lease lost):
        // digests let peers resend what a rover missed. Every 2 steps (a bridge's agent
        // steps once per arrival), at most the simulation's resend cap per announcement.
        anti_entropy_every: 2,
        schedule: est.schedule(),
    };
    let params = |robot: usize| AgentParams::for_team(robot as u16, &team, &est);
    Ok(LaunchSpec {
        run_id: id,
        map: map_reference(&config.patrol.map),
        agents: s.size,
        steps: u64::MAX,
        trace_every: 0,
        clock: ClockMode::Realtime { hz: a.tick_hz },
        edge_cost_steps: edge_cost_steps(graph, config.patrol.speed_mps, a.tick_hz),
        world: WorldSpec {
            cell_size_m: None,
            seed: s.seed,
            sigma,
            field_alpha: 0.0,
            field_beta: 0.0,
            field_centre: None,
            pose_sigma_m: 0.0,
            pose_tau_steps: 1.0,
            start_nodes: Vec::new(),
            truth: Vec::new(),
        },
        agent_params: (0..s.size).map(params).collect(),
        report_window: 128,
        // One agent per computer: it builds the walk itself if it needs it.
        cgg_cycle: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarmrank_agent::estimate::FusionMode;
    use swarmrank_agent::map::embedded;

    #[test]
    fn spec_for_a_rover_of_four_round_trips_and_builds_an_agent() {
        let mut c = BridgeConfig::default();
        c.serial.port = "/dev/null".into();
        c.swarm.size = 4;
        c.swarm.name = "t".into();
        c.patrol.robot = 3;
        let g = embedded::load("lobby").unwrap().graph;
        let spec = launch_spec(&c, &g).unwrap();
        assert_eq!(spec.agent_params.len(), 4);
        assert_eq!(spec.agent_params[3].id, 3);
        assert!(spec.realtime());
        assert_eq!(spec.edge_cost_steps.len(), g.edge_count());
        assert!(spec.edge_cost_steps.iter().all(|&c| c >= 1.0));
        let back = LaunchSpec::from_bytes(&spec.to_bytes().unwrap(), "x").unwrap();
        assert_eq!(back, spec);
        // The agent accepts it.
        let ctx =
            swarmrank_agent::patrol::PatrolContext::new(&g, &spec.edge_cost_steps, 4).unwrap();
        swarmrank_agent::machine::Agent::new(&ctx, spec.agent_params[3].clone()).unwrap();
        assert_eq!(spec.agent_params[3].fusion, FusionMode::Replica);
        // A second rover of the same swarm agrees on the run id.
        c.patrol.robot = 0;
        assert_eq!(launch_spec(&c, &g).unwrap().run_id, spec.run_id);
    }

    #[test]
    fn fusion_gbp_reaches_every_agent_and_the_agent_runs_it() {
        let mut c = BridgeConfig::default();
        c.serial.port = "/dev/null".into();
        c.swarm.size = 3;
        c.agent.fusion = FusionMode::Gbp;
        c.agent.smoothness_kappa = swarmrank_agent::estimate::KappaSetting::Fixed(0.001);
        c.agent.attribution = swarmrank_agent::estimate::Attribution::Naive;
        let g = embedded::load("lobby").unwrap().graph;
        let spec = launch_spec(&c, &g).unwrap();
        assert!(
            spec.agent_params
                .iter()
                .all(|p| p.fusion == FusionMode::Gbp)
        );
        let ctx =
            swarmrank_agent::patrol::PatrolContext::new(&g, &spec.edge_cost_steps, 3).unwrap();
        let agent =
            swarmrank_agent::machine::Agent::new(&ctx, spec.agent_params[1].clone()).unwrap();
        assert_eq!(agent.fusion_mode(), FusionMode::Gbp);
        assert!(agent.distributed().is_some());
    }
}
