//! The experiment file: a base run configuration, axes to vary, and seeds per condition.
//!
//! ```toml
//! name = "paper"
//! runs = 20            # seeds per condition: seed_base, seed_base + 1, …
//! seed_base = 1
//! [base]               # any `swarmrank run` TOML key
//! map = "cumberland"
//! [axes]               # the cartesian product of these lists is the set of conditions
//! patrol = ["cgg", "sebs"]
//! misorder = [0.0, 0.05, 0.10]
//! ```
//!
//! Supported axes, in the order conditions are expanded (the first varies slowest, values in
//! file order, so output order never depends on scheduling): `scenario` (see below), `map`,
//! `patrol`, `agents`, `misorder`, `sigma`, `smoothness_kappa` (label `kappa`), `robust`,
//! `fusion` (`replica` or `gbp`),
//! `gbp_iterations` (numbers or "until-converged"), `epsilon`, `measurement_precision`
//! (numbers or "inverse-variance", label `precision`), `pose_sigma_m` (the robots'
//! localisation error, `pose.sigma_m`), `attribution` (naive or pose-aware), `loss`
//! (probability that one message to one receiver is lost, `comms.loss`) and `range` (metres or
//! "global", `comms.range_m`). The channel axes come last so a figure against loss or range
//! reads consecutive conditions.
//!
//! `scenario` names fault sets of the file's `[scenarios]` table, each a list of `[[faults]]`
//! entries added to the base's:
//!
//! ```toml
//! [scenarios]
//! none = []
//! stuck = [{ kind = "sensor", agent = 3, from = 0, until = 1000, stuck = 1.0 }]
//! [axes]
//! scenario = ["none", "stuck"]
//! ```

use anyhow::{Context, Result, bail};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;
use swarmrank_sim_world::faults::FaultSpec;

use super::range_value::RangeValue;
use crate::config::overrides::Override;
use crate::config::{
    Attribution, FusionMode, GbpIterations, KappaSetting, MeasurementPrecision, RobustName,
    RunConfig,
};

/// Largest grid of conditions an experiment may ask for (the paper's has 80).
pub const MAX_CONDITIONS: usize = 100_000;

#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Axes {
    pub scenario: Vec<String>,
    pub patrol: Vec<String>,
    pub misorder: Vec<f64>,
    pub sigma: Vec<f64>,
    pub agents: Vec<usize>,
    pub smoothness_kappa: Vec<KappaSetting>,
    pub robust: Vec<RobustName>,
    pub fusion: Vec<FusionMode>,
    pub gbp_iterations: Vec<GbpIterations>,
    pub epsilon: Vec<f64>,
    pub measurement_precision: Vec<MeasurementPrecision>,
    pub pose_sigma_m: Vec<f64>,
    pub attribution: Vec<Attribution>,
    pub map: Vec<String>,
    pub loss: Vec<f64>,
    pub range: Vec<RangeValue>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    pub name: String,
    #[serde(default = "default_runs")]
    pub runs: u64,
    #[serde(default = "default_seed_base")]
    pub seed_base: u64,
    #[serde(default)]
    pub base: RunConfig,
    #[serde(default)]
    pub axes: Axes,
    /// Named fault sets for the `scenario` axis.
    #[serde(default)]
    pub scenarios: BTreeMap<String, Vec<FaultSpec>>,
}

fn default_runs() -> u64 {
    20
}
fn default_seed_base() -> u64 {
    1
}

/// One point of the grid: its label (`patrol=sebs misorder=0.05`) and its configuration
/// (seed not yet set).
#[derive(Debug, Clone, PartialEq)]
pub struct Condition {
    pub label: Vec<(String, String)>,
    pub config: RunConfig,
}

impl Condition {
    /// A file-name-safe key of the condition and seed.
    pub fn key(&self, seed: u64) -> String {
        let mut k: String = self
            .label
            .iter()
            .map(|(a, v)| format!("{a}={v}"))
            .collect::<Vec<_>>()
            .join(",");
        if !k.is_empty() {
            k.push(',');
        }
        k.push_str(&format!("seed={seed}"));
        k.chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || "=,.-_".contains(c) {
                    c
                } else {
                    '_'
                }
            })
            .collect()
    }
}

impl Experiment {
    pub fn from_file(path: &Path) -> Result<Self> {
        Ok(Self::read(path)?.0)
    }

    /// The experiment of a file and the file's text (which names it in a shard's manifest).
    pub fn read(path: &Path) -> Result<(Self, String)> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let exp = Self::from_toml_str(&text)
            .with_context(|| format!("in experiment file {}", path.display()))?;
        Ok((exp, text))
    }

    pub fn from_toml_str(text: &str) -> Result<Self> {
        let e: Experiment = toml::from_str(text).map_err(|e| anyhow::anyhow!("{e}"))?;
        check_name(&e.name)?;
        refuse_empty_axes(text)?;
        if e.runs == 0 {
            bail!("`runs` must be at least 1");
        }
        if e.seed_base.checked_add(e.runs - 1).is_none() {
            bail!(
                "`seed_base` = {} with `runs` = {} overflows the seed range",
                e.seed_base,
                e.runs
            );
        }
        if !e.axes.misorder.is_empty() && !e.axes.sigma.is_empty() {
            bail!("`axes.misorder` and `axes.sigma` cannot both be given");
        }
        // The grid is expanded eagerly: a 600-byte file could ask for 10⁹ conditions (OOM).
        let grid = e
            .axis_values()
            .iter()
            .filter(|(_, v)| !v.is_empty())
            .fold(1usize, |p, (_, v)| p.saturating_mul(v.len()));
        if grid > MAX_CONDITIONS {
            bail!("the axes give {grid} conditions; at most {MAX_CONDITIONS} are supported");
        }
        e.validate_channel_axes()?;
        for name in &e.axes.scenario {
            if !e.scenarios.contains_key(name) {
                bail!(
                    "`axes.scenario` names `{name}`, which `[scenarios]` does not define (it has: {})",
                    e.scenarios.keys().cloned().collect::<Vec<_>>().join(", ")
                );
            }
        }
        let conditions = e.conditions();
        for c in &conditions {
            c.config
                .validate()
                .with_context(|| format!("condition {}", c.key(0)))?;
        }
        Ok(e)
    }

    /// Refuses a channel axis value the channel would refuse, naming the axis (the condition's
    /// own check would only name `comms.*`, which the file does not contain).
    fn validate_channel_axes(&self) -> Result<()> {
        let agents = self.base.agents;
        for &v in &self.axes.loss {
            let mut c = self.base.comms.clone();
            c.loss = v;
            c.validate(agents)
                .map_err(|m| anyhow::anyhow!("`axes.loss` value {v}: {m}"))?;
        }
        for v in &self.axes.range {
            let mut c = self.base.comms.clone();
            c.range_m = v.range_m();
            c.validate(agents)
                .map_err(|m| anyhow::anyhow!("`axes.range` value {v}: {m}"))?;
        }
        Ok(())
    }

    pub fn seeds(&self) -> impl Iterator<Item = u64> + '_ {
        (0..self.runs).map(|i| self.seed_base + i)
    }

    /// Every axis by its TOML key, in the documented order, with its values as
    /// [`Override`]s (empty: the axis is not varied).
    pub fn axis_values(&self) -> Vec<(&'static str, Vec<Override>)> {
        let a = &self.axes;
        fn each<T>(v: &[T], f: impl Fn(&T) -> Override) -> Vec<Override> {
            v.iter().map(f).collect()
        }
        vec![
            (
                "scenario",
                each(&a.scenario, |v| {
                    let faults = self.scenarios.get(v).cloned().unwrap_or_default();
                    Override::Scenario(v.clone(), faults)
                }),
            ),
            ("map", each(&a.map, |v| Override::Map(v.clone()))),
            ("patrol", each(&a.patrol, |v| Override::Patrol(v.clone()))),
            ("agents", each(&a.agents, |v| Override::Agents(*v))),
            ("misorder", each(&a.misorder, |v| Override::Misorder(*v))),
            ("sigma", each(&a.sigma, |v| Override::Sigma(*v))),
            (
                "smoothness_kappa",
                each(&a.smoothness_kappa, |v| Override::SmoothnessKappa(*v)),
            ),
            ("robust", each(&a.robust, |v| Override::Robust(*v))),
            ("fusion", each(&a.fusion, |v| Override::Fusion(*v))),
            (
                "gbp_iterations",
                each(&a.gbp_iterations, |v| Override::GbpIterations(*v)),
            ),
            ("epsilon", each(&a.epsilon, |v| Override::Epsilon(*v))),
            (
                "measurement_precision",
                each(&a.measurement_precision, |v| {
                    Override::MeasurementPrecision(*v)
                }),
            ),
            (
                "pose_sigma_m",
                each(&a.pose_sigma_m, |v| Override::PoseSigmaM(*v)),
            ),
            (
                "attribution",
                each(&a.attribution, |v| Override::Attribution(*v)),
            ),
            ("loss", each(&a.loss, |v| Override::Loss(*v))),
            ("range", each(&a.range, |v| Override::Range(v.range_m()))),
        ]
    }

    /// Every condition, in the documented order.
    pub fn conditions(&self) -> Vec<Condition> {
        let mut out = vec![Condition {
            label: Vec::new(),
            config: self.base.clone(),
        }];
        for (_, values) in self.axis_values() {
            expand(&mut out, &values);
        }
        out
    }
}

/// An axis written with no value (`patrol = []`) would silently not be varied: refused.
fn refuse_empty_axes(text: &str) -> Result<()> {
    // The typed parse has already accepted `text`; an untyped table cannot hold every value
    // it takes (an integer above i64::MAX, such as `seed_base = u64::MAX`), so where it fails
    // there is nothing more to check here.
    let Ok(table) = toml::from_str::<toml::Table>(text) else {
        return Ok(());
    };
    if let Some(toml::Value::Table(axes)) = table.get("axes") {
        for (key, value) in axes {
            if matches!(value, toml::Value::Array(a) if a.is_empty()) {
                bail!(
                    "`axes.{key}` is empty: give it at least one value, or leave the axis out \
                     to keep the base's"
                );
            }
        }
    }
    Ok(())
}

/// Every condition of `out` once per value of one axis (none: unchanged).
fn expand(out: &mut Vec<Condition>, values: &[Override]) {
    if values.is_empty() {
        return;
    }
    let mut next = Vec::with_capacity(out.len() * values.len());
    for c in out.iter() {
        for v in values {
            let mut n = c.clone();
            v.apply(&mut n.config);
            let (name, shown) = v.label();
            n.label.push((name.to_string(), shown));
            next.push(n);
        }
    }
    *out = next;
}

/// The sweep's `name` is the default output folder's name under `out/` (and a shard's
/// `NAME-shard-K-of-N`): one plain folder name, so the default never lands outside `out/`.
pub fn check_name(name: &str) -> Result<()> {
    let plain = !name.is_empty()
        && name != "."
        && name != ".."
        && !name.contains(['/', '\\', '\0'])
        && std::path::Path::new(name).components().count() == 1;
    if !plain {
        bail!(
            "`name` = {name:?} must be a plain folder name (no `/`, `\\`, `..` or absolute \
             path): it names the default output folder under out/"
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_expands_in_axis_order() {
        let e = Experiment::from_toml_str(
            "name = \"t\"\nruns = 2\n[axes]\npatrol = [\"cgg\", \"sebs\"]\nmisorder = [0.0, 0.1]\n",
        )
        .unwrap();
        let c = e.conditions();
        assert_eq!(c.len(), 4);
        assert_eq!(c[1].key(3), "patrol=cgg,misorder=0.1,seed=3");
        assert_eq!(c[2].config.patrol, "sebs");
        assert_eq!(e.seeds().collect::<Vec<_>>(), vec![1, 2]);
    }

    #[test]
    fn scenarios_add_their_faults_and_unknown_names_are_refused() {
        let text = "name = \"t\"\nruns = 1\n\
            [scenarios]\nnone = []\n\
            stuck = [{ kind = \"sensor\", agent = 3, from = 0, until = 100, stuck = 1.0 }]\n\
            [axes]\nscenario = [\"none\", \"stuck\"]\nrobust = [\"none\", \"huber\"]\n";
        let e = Experiment::from_toml_str(text).unwrap();
        let c = e.conditions();
        assert_eq!(c.len(), 4);
        assert_eq!(c[0].key(1), "scenario=none,robust=none,seed=1");
        assert!(c[0].config.faults.is_empty());
        assert_eq!(c[3].key(1), "scenario=stuck,robust=huber,seed=1");
        assert_eq!(c[3].config.faults.len(), 1);
        let bad = text.replace("[\"none\", \"stuck\"]", "[\"none\", \"stuk\"]");
        let err = format!("{:#}", Experiment::from_toml_str(&bad).unwrap_err());
        assert!(err.contains("stuk") && err.contains("none, stuck"), "{err}");
    }

    #[test]
    fn a_name_that_leaves_out_is_refused_naming_the_field() {
        for bad in ["../../evil", "/tmp/evil", "..", ".", "", "a/b", "a\\b"] {
            let text = format!("name = {bad:?}\nruns = 1\n");
            let e = Experiment::from_toml_str(&text).expect_err(bad).to_string();
            assert!(
                e.contains("`name`") && e.contains("plain folder name"),
                "{bad}: {e}"
            );
        }
        Experiment::from_toml_str("name = \"paper-v2.1\"\nruns = 1\n").expect("a plain name");
    }

    #[test]
    fn bad_values_name_the_condition_and_field() {
        let err = format!(
            "{:#}",
            Experiment::from_toml_str("name = \"t\"\n[axes]\nmisorder = [0.7]\n").unwrap_err()
        );
        assert!(err.contains("misorder"), "{err}");
        let err = format!(
            "{:#}",
            Experiment::from_toml_str("name = \"t\"\n[axes]\nmisordr = [0.1]\n").unwrap_err()
        );
        assert!(err.contains("misordr") && err.contains("line 3"), "{err}");
    }

    #[test]
    fn channel_axes_expand_last_and_set_the_channel() {
        let e = Experiment::from_toml_str(
            "name = \"t\"\n[axes]\nrange = [5, 12.5, \"global\"]\nloss = [0.0, 0.5]\npatrol = [\"cgg\"]\n",
        )
        .unwrap();
        let c = e.conditions();
        let keys: Vec<String> = c.iter().map(|c| c.key(1)).collect();
        assert_eq!(
            keys,
            [
                "patrol=cgg,loss=0,range=5,seed=1",
                "patrol=cgg,loss=0,range=12.5,seed=1",
                "patrol=cgg,loss=0,range=global,seed=1",
                "patrol=cgg,loss=0.5,range=5,seed=1",
                "patrol=cgg,loss=0.5,range=12.5,seed=1",
                "patrol=cgg,loss=0.5,range=global,seed=1",
            ]
        );
        assert_eq!(c[1].config.comms.range_m, Some(12.5));
        assert_eq!(c[2].config.comms.range_m, None);
        assert_eq!(c[4].config.comms.loss, 0.5);
    }

    #[test]
    fn an_empty_axis_is_refused_naming_it() {
        let err = format!(
            "{:#}",
            Experiment::from_toml_str("name = \"t\"\n[axes]\npatrol = []\n").unwrap_err()
        );
        assert!(err.contains("`axes.patrol` is empty"), "{err}");
    }

    #[test]
    fn channel_axis_values_out_of_range_name_the_axis() {
        let err = |text: &str| format!("{:#}", Experiment::from_toml_str(text).unwrap_err());
        let e = err("name = \"t\"\n[axes]\nloss = [0.1, 1.5]\n");
        assert!(e.contains("axes.loss") && e.contains("1.5"), "{e}");
        let e = err("name = \"t\"\n[axes]\nrange = [10, 0]\n");
        assert!(e.contains("axes.range"), "{e}");
        let e = err("name = \"t\"\n[axes]\nrange = [\"far\"]\n");
        assert!(e.contains("global") && e.contains("far"), "{e}");
    }
}
