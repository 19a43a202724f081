//! `fusion`: how the robots share what they measured. The user's word for it, shared by every
//! configuration that names it (run and sweep TOML, the command line, the launch spec, the
//! rover bridge).

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FusionMode {
    /// Every robot replicates every robot's per-node statistics (the CRDT table) and solves
    /// GBP over the whole graph on its own ([`super::Fusion`]). The default.
    #[default]
    Replica,
    /// Robots exchange GBP messages along the factor graph's cut edges, each holding its own
    /// patch ([`super::distributed`]).
    Gbp,
}

impl FusionMode {
    pub const ALL: [FusionMode; 2] = [FusionMode::Replica, FusionMode::Gbp];

    pub fn as_str(self) -> &'static str {
        match self {
            FusionMode::Replica => "replica",
            FusionMode::Gbp => "gbp",
        }
    }

    pub fn is_replica(&self) -> bool {
        *self == FusionMode::Replica
    }
}

impl std::fmt::Display for FusionMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for FusionMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "replica" => Ok(FusionMode::Replica),
            "gbp" => Ok(FusionMode::Gbp),
            _ => Err(format!("expected `replica` or `gbp`, got `{s}`")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_round_trip() {
        for m in FusionMode::ALL {
            assert_eq!(m.as_str().parse::<FusionMode>(), Ok(m));
        }
        assert!("Gbp".parse::<FusionMode>().is_err());
        assert_eq!(FusionMode::default(), FusionMode::Replica);
    }
}
