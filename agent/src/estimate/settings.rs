//! The estimator settings, in one place: the type every configuration reads them into (the
//! run config's `[estimators]`, the rover bridge's `[agent]`, `estimate` and `replay`), its
//! defaults, its valid ranges and the rule of fusion mode `gbp`.
//!
//! A setting has one spelling everywhere: the TOML key (`smoothness_kappa`), the flag named
//! after it (`--smoothness-kappa`), the sweep axis of the same key, and the bridge's
//! `[agent]` key. [`EstimatorSettings::validate`] names the field with the caller's table
//! (`estimators.damping`, `agent.damping`). `docs/settings.md` lists them all.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::choice::{KappaSetting, NumberOrWord, RobustName, fit_settings};
use super::fusion_mode::FusionMode;
use super::gbp::Schedule;
use super::model::GbpParams;
use super::model_fit::FitSettings;
use super::pose::Attribution;
use super::precision::MeasurementPrecision;
use super::robust::DEFAULT_THRESHOLD;

/// Damping α of GBP's messages (weight on the old message), the default everywhere.
pub const DEFAULT_DAMPING: f64 = 0.25;
/// GBP iterations after each new measurement, the default everywhere.
pub const DEFAULT_GBP_ITERATIONS: u32 = 3;
/// Tolerance of `gbp_iterations = "until-converged"` (absolute, on η and Λ).
pub const DEFAULT_GBP_TOLERANCE: f64 = 1e-10;
/// Iteration cap of `until-converged`, and the most a fixed `gbp_iterations` may ask for.
pub const DEFAULT_GBP_MAX_ITERATIONS: u32 = 1000;
/// The largest fixed κ accepted. Beyond it an edge's precision κ/d outweighs any measurement
/// (precision ≤ 1/σ_floor² = 10⁶) by more than 10³ times the doubles' resolution allows to
/// tell apart: the means of neighbouring nodes agree to rounding, the exact solve loses
/// its nodes to Unknown (κ = 10⁵⁰) and the ranking becomes noise (κ = 10¹⁰⁰).
pub const MAX_KAPPA: f64 = 1e9;

/// How many GBP iterations follow each new measurement (`gbp_iterations`): a number ≥ 1, or
/// `until-converged` (to `gbp_tolerance`, at most `gbp_max_iterations`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GbpIterations {
    Fixed(u32),
    UntilConverged,
}

impl Default for GbpIterations {
    fn default() -> Self {
        GbpIterations::Fixed(DEFAULT_GBP_ITERATIONS)
    }
}

impl GbpIterations {
    /// `until-converged` or the number, as runs.csv and sweep labels write it.
    pub fn label(self) -> String {
        match self {
            GbpIterations::Fixed(k) => k.to_string(),
            GbpIterations::UntilConverged => "until-converged".to_owned(),
        }
    }

    /// The schedule, with `until-converged` stopping at `tol` or `max_iters`.
    pub fn schedule(self, tol: f64, max_iters: u32) -> Schedule {
        match self {
            GbpIterations::Fixed(k) => Schedule::PerMeasurement(k),
            GbpIterations::UntilConverged => Schedule::UntilConverged { tol, max_iters },
        }
    }
}

impl std::fmt::Display for GbpIterations {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.label())
    }
}

impl std::str::FromStr for GbpIterations {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "until-converged" {
            return Ok(GbpIterations::UntilConverged);
        }
        s.parse::<u32>()
            .map(GbpIterations::Fixed)
            .map_err(|_| format!("expected a number of iterations or `until-converged`, got `{s}`"))
    }
}

impl Serialize for GbpIterations {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            GbpIterations::Fixed(k) => s.serialize_u32(*k),
            GbpIterations::UntilConverged => s.serialize_str("until-converged"),
        }
    }
}

impl<'de> Deserialize<'de> for GbpIterations {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_any(NumberOrWord::<GbpIterations>::new(
            "`gbp_iterations`: a whole number of iterations or \"until-converged\"",
            |k| {
                (k.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&k))
                    .then_some(GbpIterations::Fixed(k as u32))
            },
            |w| (w == "until-converged").then_some(GbpIterations::UntilConverged),
        ))
    }
}

/// The estimator settings (`[estimators]` of a run config; the bridge's `[agent]` holds the
/// same keys). Field order and the skipped defaults are the serialised form a run's identity
/// is hashed from: do not reorder.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorSettings {
    /// κ in w_ij = κ / d_ij (d in metres), or `auto` (learned, the default).
    pub smoothness_kappa: KappaSetting,
    /// Robust kernel on measurement rows: none (default), huber or dcs.
    pub robust: RobustName,
    /// Its threshold on the normalised residual χ (Huber's k; DCS uses Φ = k²).
    pub robust_threshold: f64,
    /// How readings taken with pose uncertainty are attributed: `pose-aware` (the default:
    /// variance widened by the field's gradient) or `naive`. Without pose error both are the
    /// same model; left out of the serialised config at its default.
    #[serde(skip_serializing_if = "is_pose_aware")]
    pub attribution: Attribution,
    pub damping: f64,
    pub gbp_iterations: GbpIterations,
    /// Tolerance and cap of the until-converged mode.
    pub gbp_tolerance: f64,
    pub gbp_max_iterations: u32,
    pub measurement_precision: MeasurementPrecision,
    /// Forward other robots' newly learned entries on one's own messages.
    pub relay: bool,
    /// Anti-entropy: every this many steps (at an arrival) an agent sends a digest of its
    /// table and peers resend what it lacks, so a replica that missed messages catches up.
    /// 0 = off; absent = automatic (the run config's rule).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub anti_entropy_every: Option<u64>,
    /// How robots share what they measured: `replica` (default: every robot replicates the
    /// statistics table) or `gbp` (GBP messages between the robots holding the factors).
    /// Left out of the serialised config at its default, so replica runs keep their identity.
    #[serde(skip_serializing_if = "FusionMode::is_replica")]
    pub fusion: FusionMode,
}

fn is_pose_aware(a: &Attribution) -> bool {
    *a == Attribution::PoseAware
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        EstimatorSettings {
            smoothness_kappa: KappaSetting::Auto,
            robust: RobustName::None,
            robust_threshold: DEFAULT_THRESHOLD,
            attribution: Attribution::PoseAware,
            damping: DEFAULT_DAMPING,
            gbp_iterations: GbpIterations::default(),
            gbp_tolerance: DEFAULT_GBP_TOLERANCE,
            gbp_max_iterations: DEFAULT_GBP_MAX_ITERATIONS,
            measurement_precision: MeasurementPrecision::InverseVariance,
            relay: true,
            anti_entropy_every: None,
            fusion: FusionMode::Replica,
        }
    }
}

/// A setting out of its range: `field` is the full key (`estimators.damping`).
#[derive(Debug, Clone, PartialEq, Error)]
#[error("`{field}` = {value}: {reason}")]
pub struct SettingsError {
    pub field: String,
    pub value: String,
    pub reason: String,
}

/// What fusion mode `gbp` cannot do yet. A learned κ and noise scale (learned by epochs
/// from every robot's statistics) and robust kernels (applied at each node's owner) it does
/// (docs/model.md §16); pose-aware widening would need the field's gradient from every
/// robot's means, which is not built there, and the joint model of pose would need each
/// robot's offsets on that robot, which is not built either.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GbpUnsupported {
    /// `attribution = "pose-aware"` with a pose error: widened by a gradient of every
    /// robot's means.
    PoseAware,
    /// `attribution = "joint"`: pose offsets as variables (not yet on their robots in mode
    /// `gbp`).
    Joint,
}

impl GbpUnsupported {
    /// The key to change.
    pub fn key(self) -> &'static str {
        match self {
            GbpUnsupported::PoseAware | GbpUnsupported::Joint => "attribution",
        }
    }

    /// What fusion mode `gbp` needs instead, and why.
    pub fn describe(self) -> &'static str {
        match self {
            GbpUnsupported::PoseAware => {
                "attribution = \"naive\" with a pose error (pose-aware widening needs the \
                 field's gradient from every robot's means)"
            }
            GbpUnsupported::Joint => {
                "attribution = \"naive\" (the joint model of pose offsets runs in `replay` \
                 only; its offsets do not yet live on their \
                 robots in fusion mode gbp)"
            }
        }
    }
}

/// The rule of fusion mode `gbp`, the one place it is written: the first of `fit`'s choices
/// it cannot honour, or `None`. `pose_error`: readings come with a pose variance (a
/// simulated `pose.sigma_m > 0`, or a rover's pose covariance).
pub fn gbp_unsupported(fit: &FitSettings, pose_error: bool) -> Option<GbpUnsupported> {
    if pose_error && fit.attribution == Attribution::PoseAware {
        return Some(GbpUnsupported::PoseAware);
    }
    if fit.attribution == Attribution::Joint {
        return Some(GbpUnsupported::Joint);
    }
    None
}

/// How an error names a setting: as a key of a TOML table (`estimators.damping`) or as the
/// command-line flag named after the key (`--damping`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldNames<'a> {
    Table(&'a str),
    Flags,
}

impl FieldNames<'_> {
    pub fn name(self, key: &str) -> String {
        match self {
            FieldNames::Table(t) => format!("{t}.{key}"),
            FieldNames::Flags => format!("--{}", key.replace('_', "-")),
        }
    }
}

fn positive(field: impl Fn(&str) -> String, key: &str, v: f64) -> Result<(), SettingsError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SettingsError {
            field: field(key),
            value: crate::error_text::number(v),
            reason: "must be a finite number > 0".into(),
        })
    }
}

impl EstimatorSettings {
    /// Refuses a value out of range, naming it as `names` say. `pose_error`: see
    /// [`gbp_unsupported`]. `hindsight`: every robot's readings of a finished trial are at
    /// hand, one by one (`estimate` and `replay`); only then is κ `variogram` (a hindsight
    /// estimate) or `attribution = "joint"` (offsets tied along each robot's readings in
    /// order; a running robot holds its peers' data only as per-node sums) possible. A run
    /// passes `false`.
    pub fn validate(
        &self,
        names: FieldNames<'_>,
        pose_error: bool,
        hindsight: bool,
    ) -> Result<(), SettingsError> {
        let field = |key: &str| names.name(key);
        let bad = |key: &str, value: String, reason: String| SettingsError {
            field: field(key),
            value,
            reason,
        };
        match self.smoothness_kappa {
            KappaSetting::Fixed(k) if !(k.is_finite() && k > 0.0 && k <= MAX_KAPPA) => {
                return Err(bad(
                    "smoothness_kappa",
                    crate::error_text::number(k),
                    format!(
                        "must be a number in (0, {MAX_KAPPA:e}] or \"auto\" (a larger κ leaves \
                         the data no weight a double can hold)"
                    ),
                ));
            }
            KappaSetting::Variogram if !hindsight => {
                return Err(bad(
                    "smoothness_kappa",
                    "\"variogram\"".into(),
                    "is for `estimate` and `replay` (a hindsight estimate from finished data); \
                     give a number or \"auto\""
                        .into(),
                ));
            }
            _ => {}
        }
        if self.attribution == Attribution::Joint && self.fusion != FusionMode::Gbp {
            if !hindsight {
                return Err(bad(
                    "attribution",
                    "\"joint\"".into(),
                    "is for `replay` for now (the joint model ties each robot's \
                     pose offsets along its readings in order, and a running robot holds its \
                     peers' data only as per-node sums): use \"pose-aware\" or \"naive\""
                        .into(),
                ));
            }
            if self.robust != RobustName::None {
                return Err(bad(
                    "attribution",
                    "\"joint\"".into(),
                    format!(
                        "needs `{}` = \"none\" (joint rows are not re-weighed)",
                        field("robust")
                    ),
                ));
            }
        }
        positive(field, "robust_threshold", self.robust_threshold)?;
        if !(self.damping.is_finite() && (0.0..1.0).contains(&self.damping)) {
            return Err(bad(
                "damping",
                crate::error_text::number(self.damping),
                "must be in [0, 1)".into(),
            ));
        }
        if let MeasurementPrecision::Constant(p) = self.measurement_precision {
            positive(field, "measurement_precision", p)?;
        }
        if !(self.gbp_tolerance.is_finite() && self.gbp_tolerance >= 0.0) {
            return Err(bad(
                "gbp_tolerance",
                crate::error_text::number(self.gbp_tolerance),
                "must be a finite number ≥ 0".into(),
            ));
        }
        if self.gbp_max_iterations == 0 {
            return Err(bad("gbp_max_iterations", "0".into(), "must be ≥ 1".into()));
        }
        match self.gbp_iterations {
            GbpIterations::Fixed(0) => {
                return Err(bad(
                    "gbp_iterations",
                    "0".into(),
                    "must be ≥ 1 (with 0 GBP never runs and every node stays Unknown)".into(),
                ));
            }
            GbpIterations::Fixed(n) if n > self.gbp_max_iterations => {
                return Err(bad(
                    "gbp_iterations",
                    n.to_string(),
                    format!(
                        "is more than `{}` ({}): raise the cap to run that many",
                        field("gbp_max_iterations"),
                        self.gbp_max_iterations
                    ),
                ));
            }
            _ => {}
        }
        self.check_fusion(names, pose_error)
    }

    /// Fusion mode `gbp` solves the model exactly as configured ([`gbp_unsupported`]).
    pub fn check_fusion(
        &self,
        names: FieldNames<'_>,
        pose_error: bool,
    ) -> Result<(), SettingsError> {
        if self.fusion != FusionMode::Gbp {
            return Ok(());
        }
        match gbp_unsupported(&self.fit_settings(), pose_error) {
            None => Ok(()),
            Some(u) => Err(SettingsError {
                field: names.name("fusion"),
                value: "\"gbp\"".into(),
                reason: format!("needs {} (`{}`)", u.describe(), names.name(u.key())),
            }),
        }
    }

    /// What every agent is told to learn and how to weigh its rows.
    pub fn fit_settings(&self) -> FitSettings {
        fit_settings(
            self.smoothness_kappa,
            self.robust,
            self.robust_threshold,
            self.attribution,
        )
    }

    /// The model's parameters at the start (with `auto`, κ is only the start value).
    pub fn gbp_params(&self) -> GbpParams {
        GbpParams {
            kappa: self.smoothness_kappa.initial(),
            damping: self.damping,
            ..GbpParams::default()
        }
    }

    /// GBP's schedule with the configured tolerance and cap.
    pub fn schedule(&self) -> Schedule {
        self.gbp_iterations
            .schedule(self.gbp_tolerance, self.gbp_max_iterations)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refused(s: &EstimatorSettings) -> String {
        s.validate(FieldNames::Table("estimators"), false, false)
            .unwrap_err()
            .field
    }

    #[test]
    fn defaults_validate_and_bad_values_name_their_field() {
        EstimatorSettings::default()
            .validate(FieldNames::Table("estimators"), true, false)
            .unwrap();
        let d = EstimatorSettings::default();
        for (s, field) in [
            (
                EstimatorSettings {
                    smoothness_kappa: KappaSetting::Fixed(1e50),
                    ..d
                },
                "estimators.smoothness_kappa",
            ),
            (
                EstimatorSettings {
                    smoothness_kappa: KappaSetting::Variogram,
                    ..d
                },
                "estimators.smoothness_kappa",
            ),
            (
                EstimatorSettings {
                    gbp_iterations: GbpIterations::Fixed(0),
                    ..d
                },
                "estimators.gbp_iterations",
            ),
            (
                EstimatorSettings { damping: 1.0, ..d },
                "estimators.damping",
            ),
        ] {
            assert_eq!(refused(&s), field);
        }
        let v = EstimatorSettings {
            smoothness_kappa: KappaSetting::Variogram,
            ..d
        };
        v.validate(FieldNames::Flags, false, true).unwrap();
        let e = EstimatorSettings { damping: -1.0, ..d };
        assert_eq!(
            e.validate(FieldNames::Flags, false, true)
                .unwrap_err()
                .field,
            "--damping"
        );
    }

    #[test]
    fn the_gbp_rule_names_the_key_to_change() {
        let gbp = EstimatorSettings {
            fusion: FusionMode::Gbp,
            smoothness_kappa: KappaSetting::Fixed(1.0),
            ..EstimatorSettings::default()
        };
        gbp.validate(FieldNames::Table("agent"), false, false)
            .unwrap();
        let e = gbp
            .validate(FieldNames::Table("agent"), true, false)
            .unwrap_err();
        assert_eq!(e.field, "agent.fusion");
        assert!(e.reason.contains("`agent.attribution`"), "{e}");
        assert!(
            e.reason.contains(GbpUnsupported::PoseAware.describe()),
            "{e}"
        );
        // A learned κ and a robust kernel are mode gbp's too (docs/model.md §16).
        let learned = EstimatorSettings {
            smoothness_kappa: KappaSetting::Auto,
            robust: RobustName::Huber,
            ..gbp
        };
        learned
            .validate(FieldNames::Table("agent"), false, false)
            .unwrap();
        assert_eq!(gbp_unsupported(&learned.fit_settings(), false), None);
    }

    #[test]
    fn joint_is_for_hindsight_replicas_only() {
        let joint = EstimatorSettings {
            attribution: Attribution::Joint,
            ..EstimatorSettings::default()
        };
        joint.validate(FieldNames::Flags, true, true).unwrap();
        let run = joint
            .validate(FieldNames::Table("estimators"), true, false)
            .unwrap_err();
        assert_eq!(run.field, "estimators.attribution");
        assert!(run.reason.contains("replay"), "{run}");
        let robust = EstimatorSettings {
            robust: RobustName::Huber,
            ..joint
        };
        assert_eq!(
            robust
                .validate(FieldNames::Flags, true, true)
                .unwrap_err()
                .field,
            "--attribution"
        );
        let gbp = EstimatorSettings {
            fusion: FusionMode::Gbp,
            smoothness_kappa: KappaSetting::Fixed(1.0),
            ..joint
        };
        // Refused in mode gbp with or without a pose error, naming the key to change.
        for pose_error in [false, true] {
            let e = gbp
                .validate(FieldNames::Table("agent"), pose_error, true)
                .unwrap_err();
            assert_eq!(e.field, "agent.fusion");
            assert!(e.reason.contains("`agent.attribution`"), "{e}");
            assert!(e.reason.contains("joint"), "{e}");
        }
    }

    #[test]
    fn words_read_as_before_and_a_wrong_type_says_what_the_key_takes() {
        let err = toml_like_error();
        assert!(err.contains("smoothness_kappa"), "{err}");
        assert!(!err.contains("untagged"), "{err}");
        assert_eq!(
            "until-converged".parse::<GbpIterations>(),
            Ok(GbpIterations::UntilConverged)
        );
        assert_eq!(GbpIterations::Fixed(3).label(), "3");
    }

    /// The serde error of a string that is no κ word (no TOML parser in this crate: the
    /// visitor is driven directly).
    fn toml_like_error() -> String {
        use serde::de::IntoDeserializer;
        let d: serde::de::value::StrDeserializer<'_, serde::de::value::Error> =
            "lots".into_deserializer();
        KappaSetting::deserialize(d).unwrap_err().to_string()
    }
}
