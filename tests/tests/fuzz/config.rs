//! Generators and checks for the TOML configs: `RunConfig` (+ `validate`) and `Experiment`.

use proptest::prelude::*;
use swarmrank_agent::estimate::MAX_KAPPA;
use swarmrank_coordinator::config::{GbpIterations, KappaSetting, MeasurementPrecision, RunConfig};
use swarmrank_coordinator::sweep::Experiment;
use swarmrank_coordinator::sweep::experiment::MAX_CONDITIONS;

use super::mutate::{mutated_bytes, mutated_text, random_text};

/// Every key of a run config, with valid values.
pub const FULL_RUN: &str = r#"map = "lobby"
agents = 4
patrol = "sebs"
seed = 7
steps = 500
cell_size = 0.5
start = "even"
sebs_g2 = 2.0
trace_every = 5

[noise]
misorder = 0.2

[field]
alpha = 5.0
beta = 2.0
centre = [3.0, 4.0]

[estimators]
smoothness_kappa = 1.0
damping = 0.25
gbp_iterations = 3
gbp_tolerance = 1e-10
gbp_max_iterations = 1000
measurement_precision = "inverse-variance"
relay = true

[consensus]
epsilon = 0.01
hold = 1
stop_at_consensus = true
series_every = 100
top_k = 5
evaluate_at = "end"

[comms]
range_m = 20.0
loss = 0.1
latency_steps = 1
jitter_steps = 2
duplicate = 0.05
bandwidth_bytes_per_step = 4096

[[faults]]
kind = "kill"
agent = 1
at = 100

[[faults]]
kind = "restart"
agent = 1
at = 200

[[faults]]
kind = "pause"
agent = 2
from = 50
until = 90

[[faults]]
kind = "partition"
groups = [[0, 1], [2, 3]]
from = 50
until = 150

[[faults]]
kind = "range"
at = 300
value = "global"

[[faults]]
kind = "sensor"
agent = 3
from = 10
until = 400
bias = 0.2

[[faults]]
kind = "random-kill"
count = 1
from = 10
until = 400
restart_after = 50
"#;

/// Every axis of an experiment.
pub const ALL_AXES: &str = r#"name = "all-axes"
runs = 3
seed_base = 5

[base]
map = "lobby"
agents = 4

[base.noise]
misorder = 0.1

[axes]
map = ["lobby"]
patrol = ["cgg", "sebs"]
agents = [2, 4]
misorder = [0.0, 0.1]
smoothness_kappa = [1.0]
gbp_iterations = [3, "until-converged"]
epsilon = [0.01]
measurement_precision = ["inverse-variance", 1.0]
loss = [0.0, 0.5]
range = [5.0, "global"]
pose_sigma_m = [0.0, 0.5]
attribution = ["naive", "pose-aware"]
scenario = ["none", "stuck"]

[scenarios]
none = []
stuck = [{ kind = "sensor", agent = 1, from = 0, until = 50, stuck = 1.0 }]
"#;

const PAPER: &str = include_str!("../../../experiments/paper.toml");
const PAPER_KAPPA: &str = include_str!("../../../experiments/paper-kappa.toml");
const EQUAL_TIME: &str = include_str!("../../../experiments/equal-time.toml");

const TOML_LINES: &[&str] = &[
    "agents = 0",
    "agents = 70000",
    "agents = -1",
    "agents = 1.5",
    "steps = 0",
    "seed = 18446744073709551615",
    "seed = 18446744073709551616",
    "cell_size = -0.5",
    "cell_size = nan",
    "sebs_g2 = inf",
    "trace_every = 0",
    "start = \"poses\"",
    "start = \"nowhere\"",
    "map = \"\"",
    "patrol = \"zigzag\"",
    "[noise]",
    "sigma = -1.0",
    "sigma = 0.1",
    "misorder = 0.7",
    "misorder = nan",
    "[field]",
    "alpha = 0",
    "beta = inf",
    "centre = [1.0]",
    "centre = [nan, 1.0]",
    "centre = [1, 2, 3]",
    "[estimators]",
    "damping = 1.0",
    "smoothness_kappa = -1",
    "smoothness_kappa = 1e50",
    "smoothness_kappa = 1e100",
    "smoothness_kappa = \"lots\"",
    "smoothness_kappa = \"variogram\"",
    "gbp_iterations = 0",
    "cell_size = 1e-300",
    "cell_size = 1e9",
    "gbp_iterations = \"until-converged\"",
    "gbp_iterations = \"sometimes\"",
    "gbp_iterations = -3",
    "gbp_tolerance = -1",
    "gbp_tolerance = nan",
    "gbp_tolerance = -1e-9",
    "gbp_max_iterations = 0",
    "gbp_max_iterations = 3",
    "gbp_iterations = 4294967295",
    "gbp_iterations = 50",
    "measurement_precision = \"inverse-variance\"",
    "measurement_precision = 0",
    "measurement_precision = -inf",
    "relay = 1",
    "[consensus]",
    "epsilon = 0",
    "epsilon = nan",
    "epsilon = inf",
    "top_k = 0",
    "hold = 18446744073709551615",
    "evaluate_at = \"never\"",
    "[axes]",
    "[base]",
    "[base.noise]",
    "[base.estimators]",
    "[[base]]",
    "name = \"x\"",
    "name = 3",
    "runs = 0",
    "runs = 18446744073709551615",
    "seed_base = 18446744073709551615",
    "patrol = [\"cgg\", \"sebs\", \"rand\"]",
    "patrol = []",
    "smoothness_kappa = [1e50]",
    "sigma = [0.1, 0.2]",
    "misorder = [0.0, 0.6]",
    "agents = [0, 4, 70000]",
    "epsilon = [0.01, 0.02, 0.03]",
    "map = [\"lobby\", \"grid\"]",
    "gbp_iterations = [1, 2, \"until-converged\"]",
    "measurement_precision = [1.0, \"inverse-variance\", -1.0]",
    "smoothness_kappa = [1.0, 450.0, 0.0]",
    "loss = [0.0, 1.5]",
    "range = [-2.0, \"global\", \"everywhere\"]",
    "runs = 2",
    "agents = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]",
    "epsilon = [0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.1]",
    "smoothness_kappa = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]",
    "gbp_iterations = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]",
    "map = [\"lobby\", \"lobby\", \"lobby\", \"lobby\", \"lobby\", \"lobby\", \"lobby\"]",
    "a = [[[[[[[[[[[[[[[[[[[[[[[[1]]]]]]]]]]]]]]]]]]]]]]]]",
    "a = {b = {c = {d = {e = 1}}}}",
    "a.b.c.d.e.f.g.h = 1",
    "x = \"\"\"",
    "x = '''unterminated",
    "x = 1979-05-27T07:32:00Z",
    "\"quoted key\" = 1",
    "# comment",
    "=",
    "[",
    "[[",
    "[comms]",
    "loss = 1.5",
    "range_m = -3",
    "duplicate = nan",
    "bandwidth_bytes_per_step = 0",
    "[[faults]]",
    "kind = \"kill\"",
    "kind = \"explode\"",
    "agent = 9",
    "agnet = 1",
    "at = 0",
    "at = 18446744073709551615",
    "from = 400",
    "until = 5",
    "count = 99",
    "groups = [[0, 1], [1, 2]]",
    "groups = [[70000]]",
    "value = \"global\"",
    "value = -1.0",
    "stuck = nan",
    "noise_factor = 0",
    "outliers = 1.5",
    "outliers = 0.1",
    "outlier_sigmas = -4",
    "duration = 0",
    "[pose]",
    "sigma_m = -0.5",
    "sigma_m = nan",
    "sigma_m = 0.5",
    "tau_steps = 0",
    "attribution = \"soft\"",
    "attribution = \"naive\"",
    "pose_sigma_m = [0.0, -1.0]",
    "attribution = [\"naive\", \"sometimes\"]",
    "scenario = [\"none\", \"missing\"]",
    "[scenarios]",
    "none = []",
];

pub fn run_config_input() -> impl Strategy<Value = String> {
    let base = prop_oneof![
        3 => Just(FULL_RUN.to_owned()),
        1 => Just("map = \"lobby\"\n".to_owned()),
        1 => Just(String::new()),
    ];
    prop_oneof![
        1 => base.clone(),
        6 => base.clone().prop_flat_map(|t| mutated_text(t, TOML_LINES, 6)),
        2 => base.prop_flat_map(|t| mutated_bytes(t.into_bytes(), 6))
            .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
        1 => random_text(120),
    ]
}

pub fn experiment_input() -> impl Strategy<Value = String> {
    let base = prop_oneof![
        3 => Just(ALL_AXES.to_owned()),
        1 => Just(PAPER.to_owned()),
        1 => Just(PAPER_KAPPA.to_owned()),
        1 => Just(EQUAL_TIME.to_owned()),
        1 => Just(format!("name = \"wrapped\"\n[base]\n{FULL_RUN}").replace("\n[", "\n[base.")),
    ];
    prop_oneof![
        1 => base.clone(),
        6 => base.clone().prop_flat_map(|t| mutated_text(t, TOML_LINES, 6)),
        2 => base.prop_flat_map(|t| mutated_bytes(t.into_bytes(), 6))
            .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
        1 => random_text(120),
    ]
}

/// The documented ranges of a config that `validate` accepted.
pub fn check_valid_run(c: &RunConfig) -> Result<(), String> {
    let e = &c.estimators;
    let noise_ok = match (c.noise.misorder, c.noise.sigma) {
        (Some(m), None) => (0.0..0.5).contains(&m),
        (None, Some(s)) => s.is_finite() && s >= 0.0,
        _ => false,
    };
    let precision_ok = match e.measurement_precision {
        MeasurementPrecision::Constant(p) => p.is_finite() && p > 0.0,
        MeasurementPrecision::InverseVariance => true,
    };
    let ok = (1..=usize::from(u16::MAX)).contains(&c.agents)
        && c.steps >= 1
        && c.cell_size.is_none_or(|s| s.is_finite() && s > 0.0)
        && noise_ok
        && c.field.alpha > 0.0
        && c.field.beta > 0.0
        && match e.smoothness_kappa {
            KappaSetting::Fixed(k) => k.is_finite() && k > 0.0 && k <= MAX_KAPPA,
            KappaSetting::Auto => true,
            KappaSetting::Variogram => false,
        }
        && e.robust_threshold.is_finite()
        && e.robust_threshold > 0.0
        && (0.0..1.0).contains(&e.damping)
        && precision_ok
        && c.consensus.epsilon.is_finite()
        && c.consensus.epsilon > 0.0
        && e.gbp_tolerance.is_finite()
        && e.gbp_tolerance >= 0.0
        && e.gbp_max_iterations >= 1
        && match e.gbp_iterations {
            GbpIterations::Fixed(n) => n >= 1 && n <= e.gbp_max_iterations,
            GbpIterations::UntilConverged => true,
        }
        && c.field
            .centre
            .is_none_or(|p| p.iter().all(|v| v.is_finite()))
        && c.consensus.top_k >= 1
        && c.trace_every >= 1
        && c.sebs_g2.is_none_or(|g| g.is_finite() && g > 0.0)
        && c.pose.sigma_m.is_finite()
        && c.pose.sigma_m >= 0.0
        && c.pose.tau_steps.is_finite()
        && c.pose.tau_steps > 0.0;
    if ok {
        Ok(())
    } else {
        Err(format!("validate accepted {c:?}"))
    }
}

/// An accepted experiment is what its file says: runs ≥ 1, one noise axis, a full grid of
/// valid conditions.
pub fn check_experiment(e: &Experiment) -> Result<(), String> {
    let a = &e.axes;
    if e.runs == 0
        || e.seed_base.checked_add(e.runs - 1).is_none()
        || (!a.misorder.is_empty() && !a.sigma.is_empty())
    {
        return Err(format!("accepted {e:?}"));
    }
    if a.scenario.iter().any(|s| !e.scenarios.contains_key(s)) {
        return Err(format!("accepted an unknown scenario in {e:?}"));
    }
    let lens = [
        a.scenario.len(),
        a.pose_sigma_m.len(),
        a.attribution.len(),
        a.patrol.len(),
        a.misorder.len(),
        a.sigma.len(),
        a.agents.len(),
        a.smoothness_kappa.len(),
        a.robust.len(),
        a.gbp_iterations.len(),
        a.epsilon.len(),
        a.measurement_precision.len(),
        a.map.len(),
        a.loss.len(),
        a.range.len(),
    ];
    let expected: usize = lens.iter().filter(|&&l| l > 0).product();
    if expected > MAX_CONDITIONS {
        return Err(format!("accepted a grid of {expected} conditions"));
    }
    let conditions = e.conditions();
    if conditions.len() != expected {
        return Err(format!(
            "{} conditions, expected {expected}",
            conditions.len()
        ));
    }
    for c in &conditions {
        c.config
            .validate()
            .map_err(|err| format!("condition {} does not validate: {err}", c.key(0)))?;
        check_valid_run(&c.config)?;
    }
    Ok(())
}

/// Whether the text writes an axis with no value (`patrol = []`), which must be refused
/// (the typed form cannot tell it from an axis left out).
pub fn has_empty_axis(text: &str) -> bool {
    let Ok(t) = text.parse::<toml::Table>() else {
        return false;
    };
    match t.get("axes") {
        Some(toml::Value::Table(axes)) => axes
            .values()
            .any(|v| matches!(v, toml::Value::Array(a) if a.is_empty())),
        _ => false,
    }
}

/// A refused config says why, naming something.
pub fn check_message(e: &(impl std::fmt::Display + std::fmt::Debug)) -> Result<(), String> {
    let msg = format!("{e:#}");
    if msg.trim().is_empty() {
        return Err(format!("empty error message: {e:?}"));
    }
    Ok(())
}
