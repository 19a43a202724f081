//! What `swarmrank replay` writes: `replay.csv` (final figures per trial and estimator),
//! `replay_series.csv` (the figures after every measurement time) and `replay.png` (the
//! paper's Figure 5 layout: MSE, Spearman ρ and convergence time per estimator across trials).

use std::path::Path;

use anyhow::{Context, Result};

use super::estimators::ESTIMATORS;
use super::evaluate::TrialReplay;
use crate::figures::{StripGroup, StripPanel, draw_strips};
use swarmrank_record::ValueUnit;

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x}"))
}

/// `offsets.csv` (`attribution = "joint"`): per measurement, the joint model's estimate of
/// the robot's pose offset (believed minus true position, metres) at the end of the replay:
/// trial, robot, node, t_s, window_start_s, window_end_s, ex_m, ey_m.
pub fn write_offsets_csv(path: &Path, replays: &[TrialReplay]) -> Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("creating {}", path.display()))?;
    w.write_record([
        "trial",
        "robot",
        "node",
        "t_s",
        "window_start_s",
        "window_end_s",
        "ex_m",
        "ey_m",
    ])?;
    for r in replays {
        for o in &r.offsets {
            w.write_record([
                r.trial.clone(),
                o.robot.to_string(),
                o.node.to_string(),
                format!("{}", o.t_s),
                opt(o.window_start_s),
                opt(o.window_end_s),
                format!("{}", o.ex_m),
                format!("{}", o.ey_m),
            ])?;
        }
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// `replay.csv`: trial, estimator, mse, spearman, kendall, topk, convergence_s, then k, known,
/// unknown, measurements, robots, sigma, kappa, unit (what the values, σ and the MSE are in:
/// `dBm` for a rover's RSSI, `severity` for a simulated run). Empty cells are undefined figures.
pub fn write_replay_csv(path: &Path, replays: &[TrialReplay], top_k: usize) -> Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("creating {}", path.display()))?;
    w.write_record([
        "trial",
        "estimator",
        "mse",
        "spearman",
        "kendall",
        "topk",
        "convergence_s",
        "k",
        "known",
        "unknown",
        "measurements",
        "robots",
        "sigma",
        "kappa",
        "unit",
    ])?;
    for r in replays {
        for e in &r.estimators {
            w.write_record([
                r.trial.clone(),
                e.name.to_owned(),
                opt(e.last.mse),
                opt(e.last.spearman),
                opt(e.last.kendall_tau_b),
                opt(e.last.top_k_precision),
                opt(e.convergence_s),
                top_k.to_string(),
                e.last.known.to_string(),
                e.last.unknown.to_string(),
                r.measurements.to_string(),
                r.robots.to_string(),
                format!("{}", r.sigma),
                format!("{}", r.kappa),
                r.unit.label().to_owned(),
            ])?;
        }
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// `replay_series.csv`: trial, estimator, t_s, measurements, known, mse, spearman, kendall,
/// topk — one row per estimator and evaluation time.
pub fn write_series_csv(path: &Path, replays: &[TrialReplay]) -> Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("creating {}", path.display()))?;
    w.write_record([
        "trial",
        "estimator",
        "t_s",
        "measurements",
        "known",
        "mse",
        "spearman",
        "kendall",
        "topk",
    ])?;
    for r in replays {
        for e in &r.estimators {
            for p in &e.series {
                w.write_record([
                    r.trial.clone(),
                    e.name.to_owned(),
                    format!("{}", p.t_s),
                    p.measurements.to_string(),
                    p.known.to_string(),
                    opt(p.mse),
                    opt(p.spearman),
                    opt(p.kendall),
                    opt(p.topk),
                ])?;
            }
        }
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// The Figure-5-style comparison: MSE, Spearman ρ and convergence time, estimators side by
/// side, one point per trial.
pub fn draw_replay_figure(path: &Path, replays: &[TrialReplay], footer: &str) -> Result<()> {
    let panel =
        |title: &str, y: &str, get: &dyn Fn(&TrialReplay, &str) -> Option<f64>| StripPanel {
            title: title.into(),
            y_label: y.into(),
            groups: ESTIMATORS
                .iter()
                .map(|&name| StripGroup {
                    name: name.into(),
                    values: replays.iter().map(|r| get(r, name)).collect(),
                })
                .collect(),
        };
    let last = |r: &TrialReplay, n: &str| r.estimator(n).map(|e| e.last);
    // One unit per replay (`replay` refuses a mix): RSSI against a survey, or a simulated
    // run's severity against its own truth.
    let unit = replays.first().map_or(ValueUnit::Dbm, |r| r.unit);
    let truth = match unit {
        ValueUnit::Dbm => "the survey",
        ValueUnit::Severity => "the truth",
    };
    let panels = [
        panel(&format!("MSE against {truth}"), unit.squared(), &|r, n| {
            last(r, n)?.mse
        }),
        panel(&format!("Spearman ρ against {truth}"), "ρ", &|r, n| {
            last(r, n)?.spearman
        }),
        panel("convergence time", "s from trial start", &|r, n| {
            r.estimator(n)?.convergence_s
        }),
    ];
    draw_strips(path, &panels, footer)
}
