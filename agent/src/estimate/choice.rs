//! The user's words for the model choices, shared by every configuration that names them
//! (run and sweep TOML, the command line, the rover bridge's TOML): `smoothness_kappa` is a
//! number or `auto`, `robust` is `none`, `huber` or `dcs`, `attribution` is `naive` or
//! `pose-aware` ([`Attribution`]). They resolve to
//! [`super::model_fit::FitSettings`] and the starting κ.

use serde::{Deserialize, Serialize};

use super::model_fit::{Calibration, FitSettings};
use super::pose::Attribution;
use super::robust::RobustKernel;

/// `smoothness_kappa`: a number (κ in w_ij = κ / d_ij, d in metres, fixed) or `auto` (each
/// agent learns κ and the noise σ from its replica; the default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum KappaSetting {
    Fixed(f64),
    Named(KappaName),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KappaName {
    Auto,
}

impl Default for KappaSetting {
    fn default() -> Self {
        KappaSetting::Named(KappaName::Auto)
    }
}

/// κ an `auto` agent starts from before its first refit: the paper's, a weak prior (docs/model.md
/// §8) under which visited nodes show their own data.
pub const AUTO_KAPPA_START: f64 = 1.0;

impl KappaSetting {
    /// κ at the start of a run.
    pub fn initial(self) -> f64 {
        match self {
            KappaSetting::Fixed(k) => k,
            KappaSetting::Named(KappaName::Auto) => AUTO_KAPPA_START,
        }
    }

    pub fn calibration(self) -> Calibration {
        match self {
            KappaSetting::Fixed(_) => Calibration::Fixed,
            KappaSetting::Named(KappaName::Auto) => Calibration::Auto,
        }
    }

    /// `auto` or the number, as runs.csv and figure legends write it.
    pub fn label(self) -> String {
        match self {
            KappaSetting::Fixed(k) => format!("{k}"),
            KappaSetting::Named(KappaName::Auto) => "auto".to_owned(),
        }
    }
}

impl std::str::FromStr for KappaSetting {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        if s == "auto" {
            return Ok(KappaSetting::Named(KappaName::Auto));
        }
        match s.parse::<f64>() {
            Ok(k) if k.is_finite() && k > 0.0 => Ok(KappaSetting::Fixed(k)),
            _ => Err(format!("expected `auto` or a positive number, got `{s}`")),
        }
    }
}

/// `robust`: the kernel on measurement rows (docs/model.md §14).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RobustName {
    #[default]
    None,
    Huber,
    Dcs,
}

impl RobustName {
    pub fn kernel(self, threshold: f64) -> RobustKernel {
        match self {
            RobustName::None => RobustKernel::None,
            RobustName::Huber => RobustKernel::Huber { k: threshold },
            RobustName::Dcs => RobustKernel::Dcs { k: threshold },
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            RobustName::None => "none",
            RobustName::Huber => "huber",
            RobustName::Dcs => "dcs",
        }
    }
}

impl std::str::FromStr for RobustName {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "none" => Ok(RobustName::None),
            "huber" => Ok(RobustName::Huber),
            "dcs" => Ok(RobustName::Dcs),
            _ => Err(format!("expected none, huber or dcs, got `{s}`")),
        }
    }
}

/// The agents' fit settings for a κ choice, a robust kernel with its threshold and an
/// attribution of readings to nodes.
pub fn fit_settings(
    kappa: KappaSetting,
    robust: RobustName,
    threshold: f64,
    attribution: Attribution,
) -> FitSettings {
    FitSettings {
        calibration: kappa.calibration(),
        robust: robust.kernel(threshold),
        attribution,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_parse() {
        assert_eq!(
            "auto".parse::<KappaSetting>(),
            Ok(KappaSetting::Named(KappaName::Auto))
        );
        assert_eq!(
            "450".parse::<KappaSetting>(),
            Ok(KappaSetting::Fixed(450.0))
        );
        assert!("0".parse::<KappaSetting>().is_err());
        assert!("nan".parse::<KappaSetting>().is_err());
        assert_eq!("dcs".parse::<RobustName>(), Ok(RobustName::Dcs));
        assert!("tukey".parse::<RobustName>().is_err());
        assert_eq!(KappaSetting::default().label(), "auto");
        assert_eq!(KappaSetting::Fixed(1.0).label(), "1");
    }
}
