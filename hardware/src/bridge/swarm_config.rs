//! The run-mode sections of the bridge's TOML (`[swarm]`, `[agent]`, `[trial]`): what
//! `swarmrank-bridge run` needs beyond the radio, ROS and arrival settings of
//! [`super::config`] to launch this rover's agent and record the trial.
//!
//! ```toml
//! [swarm]
//! name = "lobby-trial-3"   # identical on every rover: the run id is derived from it
//! size = 4                 # rovers in the team (patrol.robot is 0..size)
//! seed = 1                 # identical on every rover
//! prefix = ""              # "": a per-rover iceoryx2 prefix; else a prefix SHARED by all rovers
//!
//! [agent]
//! binary = ""              # "": swarmrank-agent next to swarmrank-bridge
//! state_dir = "swarmrank-state"
//! tick_hz = 10.0           # the realtime clock the bridge ticks the agent with
//! measurement_sigma_db = 2.0
//! smoothness_kappa = "auto"  # or a number in m·dBm⁻² (the rover trial used 0.001);
//!                          # `kappa` is the old spelling (still read, with a warning)
//! robust = "none"         # or "huber" / "dcs" (robust_threshold = 1.345)
//! attribution = "pose-aware"  # or "naive": whether the pose covariance widens a reading
//! fusion = "replica"       # or "gbp": GBP messages between rovers (needs
//!                          # attribution = "naive"); same on every rover
//! peers = ""               # zenoh peers file for the gbp link (rovers on separate hosts;
//!                          # TLS by default, see PEERS_EXAMPLE)
//!
//! [trial]
//! dir = "trials"           # trial folders go to <dir>/<swarm.name>-r<robot>-<UTC time>/
//! ```
//!
//! Every value has a default; [`validate_run_sections`] names the first bad key. The
//! estimator keys are those of a run config's `[estimators]`, read into and checked by the
//! agent crate's [`EstimatorSettings`] (their one home).

use serde::{Deserialize, Serialize};

use super::config::ConfigError;
use swarmrank_agent::estimate::settings::{DEFAULT_DAMPING, DEFAULT_GBP_ITERATIONS, FieldNames};
use swarmrank_agent::estimate::{
    Attribution, EstimatorSettings, FusionMode, GbpIterations, KappaSetting, RobustName,
};

/// `[swarm]`: what must be identical on every rover of one trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SwarmSection {
    /// The trial's name; the run id every message carries is a hash of it, so rovers of
    /// another trial (or a stale agent) are ignored.
    pub name: String,
    /// Rovers in the team.
    pub size: usize,
    /// Run seed (each agent derives its own patrol RNG stream from it).
    pub seed: u64,
    /// iceoryx2 prefix shared by every rover's agent and bridge (all rovers on one host, or
    /// domains joined by a tunnel). Empty: a per-rover prefix `sr_<name>_r<robot>_`, which
    /// isolates this rover — its agent then hears no peers until a network transport carries
    /// the `gbp` link.
    pub prefix: String,
}

impl Default for SwarmSection {
    fn default() -> Self {
        SwarmSection {
            name: "swarmrank".into(),
            size: 1,
            seed: 1,
            prefix: String::new(),
        }
    }
}

/// `[agent]`: the agent process and its estimator settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentSection {
    /// Path of `swarmrank-agent`; empty: next to the running `swarmrank-bridge`.
    pub binary: String,
    /// Where the launch spec (and, with an agent that supports it, the journal) go.
    pub state_dir: String,
    /// Ticks per second of the realtime clock (the agent's step counter).
    pub tick_hz: f64,
    /// σ of one measurement (the mean RSSI of one dwell), dB: precision = 1/σ² in dBm⁻².
    pub measurement_sigma_db: f64,
    /// GBP smoothness κ in m·dBm⁻², or `auto` (the default: the agent learns κ and σ from
    /// its data; see `swarmrank replay`'s notes: a fixed ≈ 1/R² for a span of R dB
    /// reproduces the paper's relative prior strength).
    pub smoothness_kappa: KappaSetting,
    /// The old spelling of `smoothness_kappa`, still read ([`AgentSection::take_deprecated`]
    /// moves it over with a warning); never written.
    #[serde(skip_serializing)]
    pub kappa: Option<KappaSetting>,
    /// Robust kernel on measurement rows: none, huber or dcs.
    pub robust: RobustName,
    pub robust_threshold: f64,
    /// `pose-aware` (default): the pose covariance of `PoseWithCovarianceStamped` widens
    /// each reading's variance by the field's gradient; `naive`: readings are the node's.
    pub attribution: Attribution,
    pub damping: f64,
    /// GBP iterations after each new measurement (or `until-converged`).
    pub gbp_iterations: GbpIterations,
    /// Forward peers' entries (spreads data when not every rover hears every other).
    pub relay: bool,
    /// First restart delay after the agent died, s (doubles up to `restart_max_s`).
    pub restart_initial_s: f64,
    pub restart_max_s: f64,
    /// How rovers fuse what they measured: `replica` (every rover replicates every rover's
    /// statistics) or `gbp` (GBP messages between the rovers that own the nodes; see
    /// docs/fusion.md). Must be the same on every rover of a swarm.
    pub fusion: FusionMode,
    /// A zenoh peers file handed to the agent as `--peers FILE`, so its `gbp` link reaches
    /// rovers on other hosts. Empty: the gbp link stays on iceoryx2 (peers only on a shared
    /// prefix). The bridge refuses to start if the agent binary's `--capabilities` lack `zenoh`.
    pub peers: String,
}

impl Default for AgentSection {
    fn default() -> Self {
        AgentSection {
            binary: String::new(),
            state_dir: "swarmrank-state".into(),
            tick_hz: 10.0,
            measurement_sigma_db: 2.0,
            smoothness_kappa: KappaSetting::default(),
            kappa: None,
            robust: RobustName::None,
            robust_threshold: swarmrank_agent::estimate::robust::DEFAULT_THRESHOLD,
            attribution: Attribution::default(),
            damping: DEFAULT_DAMPING,
            gbp_iterations: GbpIterations::Fixed(DEFAULT_GBP_ITERATIONS),
            relay: true,
            restart_initial_s: 0.5,
            restart_max_s: 30.0,
            fusion: FusionMode::Replica,
            peers: String::new(),
        }
    }
}

impl AgentSection {
    /// The estimator settings these keys give (the rest at their defaults).
    pub fn estimator_settings(&self) -> EstimatorSettings {
        EstimatorSettings {
            smoothness_kappa: self.kappa.unwrap_or(self.smoothness_kappa),
            robust: self.robust,
            robust_threshold: self.robust_threshold,
            attribution: self.attribution,
            damping: self.damping,
            gbp_iterations: self.gbp_iterations,
            relay: self.relay,
            fusion: self.fusion,
            ..EstimatorSettings::default()
        }
    }

    /// Moves the old spelling `kappa` into `smoothness_kappa`, returning the deprecation
    /// line to show; both given is refused (which one was meant?).
    pub fn take_deprecated(&mut self) -> Result<Option<String>, ConfigError> {
        let Some(k) = self.kappa.take() else {
            return Ok(None);
        };
        if self.smoothness_kappa != KappaSetting::default() {
            return Err(invalid(
                "agent.kappa",
                k.label(),
                "is the old spelling of agent.smoothness_kappa, which is given too: keep only \
                 smoothness_kappa",
            ));
        }
        self.smoothness_kappa = k;
        Ok(Some(
            "`agent.kappa` is deprecated: write `smoothness_kappa` (the key of a run config's \
             [estimators] and of --smoothness-kappa)"
                .to_owned(),
        ))
    }
}

/// A peers file for `agent.peers` (what `example-config` prints after the bridge's
/// configuration, as comments): zenoh TLS with the swarm CA and signing, the defaults
/// between rovers. Plain `tcp/` endpoints need `insecure = true` instead of `[tls]`, and
/// signing off needs `[signing] enabled = false` (each warned at start and recorded in the
/// trial).
pub const PEERS_EXAMPLE: &str = "\
# agent.peers names a zenoh peers file like this one (rover 1 of a swarm; TLS and signing by
# default; scripts/make-swarm-certs.sh DIR SIZE --host 1=192.168.1.11 ... makes the files):
#
#   key_prefix = \"swarmrank/lobby\"
#   listen = [\"tls/0.0.0.0:7447\"]
#   connect = [\"tls/192.168.1.10:7447\"]     # rovers with lower ids, by the address
#                                            # their certificate names
#   lease_ms = 5000
#   swarm_key_file = \"/etc/swarmrank/swarm.key\"  # optional; mode 0600
#
#   [tls]
#   ca = \"/etc/swarmrank/ca.pem\"
#   cert = \"/etc/swarmrank/member-1.pem\"
#   key = \"/etc/swarmrank/member-1.key\"      # mode 0600, or the rover refuses it
#
#   # Optional: the rover signs what it originates (entries, factors, beliefs, model
#   # records, its presence) and checks what others relay, with these files by default
#   # (next to tls.cert, as swarmrank-certs writes them):
#   # [signing]
#   # key = \"/etc/swarmrank/member-1.sign\"  # mode 0600
#   # public_keys = \"/etc/swarmrank/signers.toml\"
#
# Plain tcp/ endpoints instead need `insecure = true` and no [tls] table: anyone on the
# network can then read and forge the rovers' traffic; `[signing] enabled = false` lets any
# member speak for any rover. Both are warned at start and recorded in the trial's
# trial.toml.
";

/// `[trial]`: where the recording goes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrialSection {
    /// Root folder; each run records into a new `<dir>/<swarm.name>-r<robot>-<UTC time>/`.
    pub dir: String,
    /// Free text copied into `trial.toml`.
    pub notes: String,
    /// How often the CSVs are flushed to disk, s (what a crash can lose).
    pub flush_s: f64,
}

impl Default for TrialSection {
    fn default() -> Self {
        TrialSection {
            dir: "trials".into(),
            notes: String::new(),
            flush_s: 5.0,
        }
    }
}

fn invalid(field: &'static str, value: impl std::fmt::Display, reason: &str) -> ConfigError {
    ConfigError::Invalid {
        field,
        value: value.to_string(),
        reason: reason.to_owned(),
    }
}

fn positive(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, v, "must be a finite number > 0"))
    }
}

/// Checks `[swarm]`, `[agent]` and `[trial]` against this rover's `patrol.robot`.
pub fn validate_run_sections(
    swarm: &SwarmSection,
    agent: &AgentSection,
    trial: &TrialSection,
    robot: u32,
) -> Result<(), ConfigError> {
    if swarm.name.trim().is_empty() {
        return Err(invalid(
            "swarm.name",
            "\"\"",
            "required: the trial's name, identical on every rover",
        ));
    }
    if swarm.size == 0 || swarm.size > 64 {
        return Err(invalid("swarm.size", swarm.size, "must be 1-64 rovers"));
    }
    if robot as usize >= swarm.size {
        return Err(invalid(
            "patrol.robot",
            robot,
            "must be below swarm.size (robot ids are 0..size)",
        ));
    }
    if !swarm.prefix.is_empty()
        && swarmrank_protocol::transport::prefix_problem(&swarm.prefix).is_some()
    {
        return Err(invalid(
            "swarm.prefix",
            format!("{:?}", swarm.prefix),
            "letters, digits, `_` and `-` only, at most 64 (or empty for a per-rover prefix)",
        ));
    }
    positive("agent.tick_hz", agent.tick_hz)?;
    if agent.tick_hz > 200.0 {
        return Err(invalid("agent.tick_hz", agent.tick_hz, "must be <= 200"));
    }
    positive("agent.measurement_sigma_db", agent.measurement_sigma_db)?;
    // A rover's readings always come with a pose covariance.
    agent
        .estimator_settings()
        .validate(FieldNames::Table("agent"), true, false)?;
    positive("agent.restart_initial_s", agent.restart_initial_s)?;
    positive("agent.restart_max_s", agent.restart_max_s)?;
    if agent.restart_max_s < agent.restart_initial_s {
        return Err(invalid(
            "agent.restart_max_s",
            agent.restart_max_s,
            &format!(
                "must be at least agent.restart_initial_s ({})",
                agent.restart_initial_s
            ),
        ));
    }
    if agent.state_dir.trim().is_empty() {
        return Err(invalid(
            "agent.state_dir",
            "\"\"",
            "must name a directory for the launch spec",
        ));
    }
    if trial.dir.trim().is_empty() {
        return Err(invalid(
            "trial.dir",
            "\"\"",
            "must name the folder trial folders go in",
        ));
    }
    positive("trial.flush_s", trial.flush_s)?;
    Ok(())
}

/// The iceoryx2 prefix this rover's bridge and agent use: `swarm.prefix` if set (shared),
/// else `sr_<name>_r<robot>_` (per rover; the name is reduced to letters, digits and `_`).
pub fn iox_prefix(swarm: &SwarmSection, robot: u32) -> String {
    if !swarm.prefix.is_empty() {
        return swarm.prefix.clone();
    }
    let name: String = swarm
        .name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .take(32)
        .collect();
    format!("sr_{name}_r{robot}_")
}

/// The run id of a swarm: FNV-1a (64 bit) of its name and seed, identical on every rover.
pub fn run_id(swarm: &SwarmSection) -> u64 {
    let bytes = swarm.name.as_bytes().iter().copied();
    swarmrank_agent::run_id::fnv1a64(bytes.chain([0u8]).chain(swarm.seed.to_le_bytes()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_bad_values_name_their_key() {
        let (s, a, t) = (
            SwarmSection::default(),
            AgentSection::default(),
            TrialSection::default(),
        );
        validate_run_sections(&s, &a, &t, 0).unwrap();
        let field = |e: ConfigError| match e {
            ConfigError::Invalid { field, .. } => field.to_owned(),
            ConfigError::Setting(s) => s.field,
            other => panic!("{other}"),
        };
        let e = validate_run_sections(&s, &a, &t, 1).unwrap_err();
        assert_eq!(field(e), "patrol.robot");
        let bad_prefix = SwarmSection {
            prefix: "../x".into(),
            ..s.clone()
        };
        assert_eq!(
            field(validate_run_sections(&bad_prefix, &a, &t, 0).unwrap_err()),
            "swarm.prefix"
        );
        let bad_hz = AgentSection {
            tick_hz: 0.0,
            ..a.clone()
        };
        assert_eq!(
            field(validate_run_sections(&s, &bad_hz, &t, 0).unwrap_err()),
            "agent.tick_hz"
        );
        for k in [f64::NAN, 1e50] {
            let bad_kappa = AgentSection {
                smoothness_kappa: KappaSetting::Fixed(k),
                ..a.clone()
            };
            assert_eq!(
                field(validate_run_sections(&s, &bad_kappa, &t, 0).unwrap_err()),
                "agent.smoothness_kappa"
            );
        }
        let zero = AgentSection {
            gbp_iterations: GbpIterations::Fixed(0),
            ..a.clone()
        };
        assert_eq!(
            field(validate_run_sections(&s, &zero, &t, 0).unwrap_err()),
            "agent.gbp_iterations"
        );
    }

    #[test]
    fn fusion_gbp_learns_kappa_and_reweighs_but_needs_naive_attribution() {
        let (s, t) = (SwarmSection::default(), TrialSection::default());
        let gbp = AgentSection {
            fusion: FusionMode::Gbp,
            smoothness_kappa: KappaSetting::Fixed(0.001),
            attribution: Attribution::Naive,
            ..AgentSection::default()
        };
        validate_run_sections(&s, &gbp, &t, 0).unwrap();
        let learned = AgentSection {
            smoothness_kappa: KappaSetting::default(),
            robust: RobustName::Huber,
            ..gbp.clone()
        };
        validate_run_sections(&s, &learned, &t, 0).unwrap();
        let refused = [AgentSection {
            attribution: Attribution::PoseAware,
            ..gbp.clone()
        }];
        for (a, needle) in refused.iter().zip(["naive"]) {
            match validate_run_sections(&s, a, &t, 0).unwrap_err() {
                ConfigError::Setting(e) => {
                    assert_eq!(e.field, "agent.fusion");
                    assert!(e.reason.contains(needle), "{e}");
                }
                other => panic!("{other}"),
            }
        }
        // The TOML spelling, and the old one (moved over with a deprecation line).
        let a: AgentSection =
            toml::from_str("fusion = \"gbp\"\nsmoothness_kappa = 0.001\nattribution = \"naive\"\n")
                .unwrap();
        assert_eq!(a, gbp);
        let mut old: AgentSection =
            toml::from_str("fusion = \"gbp\"\nkappa = 0.001\nattribution = \"naive\"\n").unwrap();
        let warning = old.take_deprecated().unwrap().unwrap();
        assert!(warning.contains("smoothness_kappa"), "{warning}");
        assert_eq!(old, gbp);
        let mut both: AgentSection =
            toml::from_str("kappa = 0.001\nsmoothness_kappa = 0.002\n").unwrap();
        assert!(both.take_deprecated().is_err());
        let a: AgentSection = toml::from_str("").unwrap();
        assert_eq!(a.fusion, FusionMode::Replica);
    }

    #[test]
    fn the_bridge_refuses_joint_attribution_naming_the_key() {
        let (s, t) = (SwarmSection::default(), TrialSection::default());
        let a: AgentSection = toml::from_str("attribution = \"joint\"\n").unwrap();
        assert_eq!(a.attribution, Attribution::Joint);
        match validate_run_sections(&s, &a, &t, 0).unwrap_err() {
            ConfigError::Setting(e) => {
                assert_eq!(e.field, "agent.attribution");
                assert!(e.reason.contains("replay"), "{e}");
            }
            other => panic!("{other}"),
        }
    }

    #[test]
    fn prefixes_and_run_ids() {
        let mut s = SwarmSection {
            name: "lobby trial/3".into(),
            ..SwarmSection::default()
        };
        assert_eq!(iox_prefix(&s, 2), "sr_lobby_trial_3_r2_");
        let id = run_id(&s);
        assert_eq!(id, run_id(&s.clone()));
        s.seed = 2;
        assert_ne!(id, run_id(&s));
        s.prefix = "shared_".into();
        assert_eq!(iox_prefix(&s, 2), "shared_");
    }
}
