//! The user's words for the model choices, shared by every configuration that names them
//! (run and sweep TOML, the command line, the rover bridge's TOML, `estimate` and `replay`):
//! `smoothness_kappa` is a number, `auto` or `variogram`, `robust` is `none`, `huber` or
//! `dcs`, `attribution` is `naive` or `pose-aware` ([`Attribution`]). They resolve to
//! [`super::model_fit::FitSettings`] and the starting κ. Their ranges are checked in one place,
//! [`super::settings`].

use serde::{Deserialize, Serialize};

use super::model_fit::{Calibration, FitSettings};
use super::pose::Attribution;
use super::robust::RobustKernel;

/// `smoothness_kappa`: κ in w_ij = κ / d_ij (d in metres). A number (fixed), `auto` (each
/// agent learns κ and the noise σ from its replica; the default), or `variogram` (the
/// hindsight estimate from a finished data set, for `estimate` and `replay` only).
///
/// Written as the number or the word, in TOML and on the command line alike.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum KappaSetting {
    Fixed(f64),
    #[default]
    Auto,
    /// The variogram estimate of the final data; resolved by [`KappaSetting::resolve`]
    /// before anything is fitted.
    Variogram,
}

/// κ an `auto` agent starts from before its first refit: the paper's, a weak prior
/// (docs/model.md §8) under which visited nodes show their own data.
pub const AUTO_KAPPA_START: f64 = 1.0;

impl KappaSetting {
    /// κ at the start of a run (`variogram` must be [resolved](Self::resolve) first; until
    /// then it starts where `auto` does).
    pub fn initial(self) -> f64 {
        match self {
            KappaSetting::Fixed(k) => k,
            KappaSetting::Auto | KappaSetting::Variogram => AUTO_KAPPA_START,
        }
    }

    pub fn calibration(self) -> Calibration {
        match self {
            KappaSetting::Fixed(_) | KappaSetting::Variogram => Calibration::Fixed,
            KappaSetting::Auto => Calibration::Auto,
        }
    }

    /// `variogram` becomes the given hindsight estimate; the others stay.
    pub fn resolve(self, variogram: f64) -> KappaSetting {
        match self {
            KappaSetting::Variogram => KappaSetting::Fixed(variogram),
            other => other,
        }
    }

    /// `auto`, `variogram` or the number, as runs.csv and figure legends write it.
    pub fn label(self) -> String {
        match self {
            KappaSetting::Fixed(k) => format!("{k}"),
            KappaSetting::Auto => "auto".to_owned(),
            KappaSetting::Variogram => "variogram".to_owned(),
        }
    }
}

impl std::str::FromStr for KappaSetting {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "auto" => return Ok(KappaSetting::Auto),
            "variogram" => return Ok(KappaSetting::Variogram),
            _ => {}
        }
        match s.parse::<f64>() {
            Ok(k) if k.is_finite() && k > 0.0 => Ok(KappaSetting::Fixed(k)),
            _ => Err(format!(
                "expected `auto`, `variogram` or a positive number, got `{s}`"
            )),
        }
    }
}

impl Serialize for KappaSetting {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            KappaSetting::Fixed(k) => s.serialize_f64(*k),
            KappaSetting::Auto => s.serialize_str("auto"),
            KappaSetting::Variogram => s.serialize_str("variogram"),
        }
    }
}

impl<'de> Deserialize<'de> for KappaSetting {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(NumberOrWord::<KappaSetting>::new(
            "`smoothness_kappa`: a positive number, \"auto\" or \"variogram\"",
            |k| Some(KappaSetting::Fixed(k)),
            |w| match w {
                "auto" => Some(KappaSetting::Auto),
                "variogram" => Some(KappaSetting::Variogram),
                _ => None,
            },
        ))
    }
}

/// A serde visitor for settings written as a number or a word: the error says what the
/// setting takes (not "untagged enum").
pub(crate) struct NumberOrWord<T> {
    expecting: &'static str,
    number: fn(f64) -> Option<T>,
    word: fn(&str) -> Option<T>,
}

impl<T> NumberOrWord<T> {
    pub(crate) fn new(
        expecting: &'static str,
        number: fn(f64) -> Option<T>,
        word: fn(&str) -> Option<T>,
    ) -> Self {
        NumberOrWord {
            expecting,
            number,
            word,
        }
    }
}

impl<T> serde::de::Visitor<'_> for NumberOrWord<T> {
    type Value = T;
    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.expecting)
    }
    fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<T, E> {
        (self.number)(v).ok_or_else(|| E::invalid_value(serde::de::Unexpected::Float(v), &self))
    }
    fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<T, E> {
        (self.number)(v as f64)
            .ok_or_else(|| E::invalid_value(serde::de::Unexpected::Signed(v), &self))
    }
    fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<T, E> {
        (self.number)(v as f64)
            .ok_or_else(|| E::invalid_value(serde::de::Unexpected::Unsigned(v), &self))
    }
    fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<T, E> {
        (self.word)(v).ok_or_else(|| E::invalid_value(serde::de::Unexpected::Str(v), &self))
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
        assert_eq!("auto".parse::<KappaSetting>(), Ok(KappaSetting::Auto));
        assert_eq!(
            "variogram".parse::<KappaSetting>(),
            Ok(KappaSetting::Variogram)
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
        assert_eq!(
            KappaSetting::Variogram.resolve(3.0),
            KappaSetting::Fixed(3.0)
        );
        assert_eq!(KappaSetting::Auto.resolve(3.0), KappaSetting::Auto);
    }
}
