//! The replay of one trial (module docs of [`crate::replay`]): estimates after every
//! measurement time, scored against the truth, and the convergence time.

use anyhow::{Context, Result, bail};
use swarmrank_agent::estimate::robust::DEFAULT_THRESHOLD;
use swarmrank_agent::estimate::{
    Estimate, EstimatorSettings, FitSettings, GbpParams, KappaSetting, RobustName, fit_settings,
};
use swarmrank_agent::map::PatrolGraph;
use swarmrank_agent::metrics::{RankingReport, rank_estimates};
use swarmrank_hardware::trial::MeasurementRow;
use swarmrank_record::ValueUnit;

use super::estimators::{ESTIMATORS, EstimatorSet, hindsight_variogram, resolve_sigma};
use super::synthetic::DEFAULT_POSE_TAU_S;
use crate::measurements::{Recorded, pooled_sigma};
use crate::progress::Progress;

/// What the estimators learn, and the κ they start from, for the estimator settings of a
/// replay (κ `variogram` resolved to the hindsight estimate `variogram`, only read for it).
/// Replays use the settings' attribution and plain factors.
pub fn replay_fit(settings: &EstimatorSettings, variogram: f64) -> (f64, FitSettings) {
    let kappa = settings.smoothness_kappa.resolve(variogram);
    let fit = fit_settings(
        kappa,
        RobustName::None,
        DEFAULT_THRESHOLD,
        settings.attribution,
    );
    (kappa.initial(), fit)
}

/// Replay settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayParams {
    /// κ (a number, `auto` or `variogram`), damping, GBP iterations and the attribution of
    /// readings recorded with a pose variance, as every command takes them.
    pub estimators: EstimatorSettings,
    /// Measurement σ (dB); `None`: the trial's pooled repeat-visit std.
    pub sigma: Option<f64>,
    pub top_k: usize,
    /// Convergence band on Spearman ρ.
    pub band: f64,
    /// Correlation time (s) of the rovers' localisation error, the AR(1) that ties a robot's
    /// consecutive pose offsets in the joint model (`attribution = "joint"` only).
    pub pose_tau_s: f64,
}

impl Default for ReplayParams {
    fn default() -> Self {
        ReplayParams {
            estimators: EstimatorSettings::default(),
            sigma: None,
            top_k: 5,
            band: 0.05,
            pose_tau_s: DEFAULT_POSE_TAU_S,
        }
    }
}

/// Figures of one estimator at one evaluation time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeriesPoint {
    /// Seconds since the trial start.
    pub t_s: f64,
    /// Measurements replayed so far.
    pub measurements: usize,
    pub known: usize,
    pub mse: Option<f64>,
    pub spearman: Option<f64>,
    pub kendall: Option<f64>,
    pub topk: Option<f64>,
}

impl SeriesPoint {
    fn new(t_s: f64, measurements: usize, r: &RankingReport) -> Self {
        SeriesPoint {
            t_s,
            measurements,
            known: r.known,
            mse: r.mse,
            spearman: r.spearman,
            kendall: r.kendall_tau_b,
            topk: r.top_k_precision,
        }
    }
}

/// One estimator over one trial.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorResult {
    pub name: &'static str,
    pub series: Vec<SeriesPoint>,
    /// Figures after the last measurement.
    pub last: RankingReport,
    pub convergence_s: Option<f64>,
    pub final_estimates: Vec<Estimate>,
}

/// A replayed trial.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialReplay {
    pub trial: String,
    pub measurements: usize,
    pub robots: usize,
    /// σ and κ the model ended with (learned ones with `auto`).
    pub sigma: f64,
    pub kappa: f64,
    /// Edges the variogram used, when κ came from it.
    pub kappa_edges: Option<usize>,
    /// Measurements after which `until-converged` GBP stopped at its iteration cap.
    pub gbp_cap_hits: usize,
    /// In [`ESTIMATORS`] order.
    pub estimators: Vec<EstimatorResult>,
    /// What the values, σ and the MSE are in: RSSI (dBm) for a rover's trial, severity for a
    /// simulated run's recording.
    pub unit: ValueUnit,
    /// The joint model's pose offsets, one per measurement in replay order (empty without
    /// `attribution = "joint"`).
    pub offsets: Vec<OffsetEstimate>,
}

/// The joint model's estimate of one measurement's pose offset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffsetEstimate {
    pub robot: u32,
    pub node: usize,
    pub t_s: f64,
    /// The dwell window the measurement averaged, when the trial recorded it.
    pub window_start_s: Option<f64>,
    pub window_end_s: Option<f64>,
    /// Believed minus true position, metres.
    pub ex_m: f64,
    pub ey_m: f64,
}

impl TrialReplay {
    pub fn estimator(&self, name: &str) -> Option<&EstimatorResult> {
        self.estimators.iter().find(|e| e.name == name)
    }
}

/// The convergence time of a series (module docs of [`crate::replay`]): the first evaluation
/// time from which on every node is known and ρ stays within `band` of its final value.
pub fn convergence_time(series: &[SeriesPoint], nodes: usize, band: f64) -> Option<f64> {
    let last = series.last()?;
    let final_rho = last.spearman?;
    if last.known < nodes {
        return None;
    }
    let mut start = None;
    for (i, p) in series.iter().enumerate().rev() {
        let ok = p.known == nodes && p.spearman.is_some_and(|r| (r - final_rho).abs() <= band);
        if !ok {
            break;
        }
        start = Some(i);
    }
    start.map(|i| series[i].t_s)
}

/// Replays `measurements` (sorted by `t_s`) of trial `name` on `graph` against `truth`
/// (one value per node).
pub fn replay_trial(
    name: &str,
    graph: &PatrolGraph,
    measurements: &[MeasurementRow],
    truth: &[f64],
    p: &ReplayParams,
) -> Result<TrialReplay> {
    let n = graph.node_count();
    if truth.len() != n {
        bail!(
            "trial {name}: the ground truth has {} nodes, the map {n}",
            truth.len()
        );
    }
    if measurements.is_empty() {
        bail!("trial {name}: no measurements to replay");
    }
    if p.top_k == 0 || p.top_k > n {
        bail!("--top-k must be 1..={n}, got {}", p.top_k);
    }
    if !(p.band.is_finite() && p.band >= 0.0) {
        bail!("the convergence band must be >= 0, got {}", p.band);
    }
    let recorded: Vec<Recorded> = measurements
        .iter()
        .map(|m| Recorded {
            robot: m.robot as usize,
            node: m.node,
            value: m.value,
            step: m.step,
            pose_var: m.pose_var.unwrap_or(0.0),
        })
        .collect();
    let sigma = resolve_sigma(p.sigma, pooled_sigma(&recorded))?;
    let robots = recorded.iter().map(|m| m.robot + 1).max().unwrap_or(1);
    let (variogram, kappa_edges) = match p.estimators.smoothness_kappa {
        KappaSetting::Fixed(_) | KappaSetting::Auto => (0.0, None),
        KappaSetting::Variogram => {
            let Some(k) = hindsight_variogram(graph, robots, &recorded, sigma)? else {
                bail!(
                    "trial {name}: κ cannot be estimated by the variogram (no edge with both ends \
                     measured, or the data vary no more than the noise σ = {sigma:.3} explains); \
                     give --smoothness-kappa a number"
                );
            };
            (k.kappa, Some(k.edges_used))
        }
    };
    let (kappa, fit) = replay_fit(&p.estimators, variogram);
    let params = GbpParams {
        kappa,
        ..p.estimators.gbp_params()
    };
    let mut set = EstimatorSet::new(
        graph,
        robots,
        params,
        fit,
        p.estimators.gbp_iterations,
        sigma,
    )
    .with_context(|| format!("trial {name}"))?
    .with_pose_tau(p.pose_tau_s);
    let mut series: Vec<Vec<SeriesPoint>> = vec![Vec::new(); ESTIMATORS.len()];
    let total = recorded.len() as u64;
    let progress = Progress::new(format!("replay {name}"), "measurements", total, true);
    let mut i = 0;
    while i < recorded.len() {
        progress.set(i as u64, &cap_note(set.cap_hits()));
        let t = measurements[i].t_s;
        while i < recorded.len() && measurements[i].t_s == t {
            let m = &recorded[i];
            set.add_at(m.robot, m.node, m.reading(), Some(t))
                .with_context(|| {
                    format!(
                        "trial {name}, measurement at t = {t} s (line {})",
                        measurements[i].line
                    )
                })?;
            i += 1;
        }
        for (s, est) in series.iter_mut().zip(set.current()?) {
            s.push(SeriesPoint::new(
                t,
                i,
                &rank_estimates(truth, &est, p.top_k),
            ));
        }
    }
    progress.finish_at(total);
    let finals = set.current()?;
    let offsets = offset_estimates(&set, measurements, &recorded, robots);
    let estimators = ESTIMATORS
        .iter()
        .zip(series)
        .zip(finals)
        .map(|((&name, series), est)| EstimatorResult {
            name,
            last: rank_estimates(truth, &est, p.top_k),
            convergence_s: convergence_time(&series, n, p.band),
            series,
            final_estimates: est,
        })
        .collect();
    Ok(TrialReplay {
        trial: name.to_owned(),
        measurements: recorded.len(),
        robots: measurements
            .iter()
            .map(|m| m.robot)
            .collect::<std::collections::BTreeSet<_>>()
            .len(),
        sigma: set.sigma(),
        kappa: set.params().kappa,
        kappa_edges,
        gbp_cap_hits: set.cap_hits(),
        estimators,
        // A trial folder holds RSSI; a recording's replay sets its own unit.
        unit: ValueUnit::Dbm,
        offsets,
    })
}

/// The problems so far for a progress line: until-converged GBP stopping at its cap.
fn cap_note(cap_hits: usize) -> String {
    match cap_hits {
        0 => String::new(),
        n => format!("GBP stopped at its iteration cap {n} time(s)"),
    }
}

/// The joint model's offsets matched to the measurements they belong to (each robot's in the
/// order they were added); empty without joint.
fn offset_estimates(
    set: &EstimatorSet<'_>,
    measurements: &[MeasurementRow],
    recorded: &[Recorded],
    robots: usize,
) -> Vec<OffsetEstimate> {
    let Some(per_robot) = (0..robots)
        .map(|r| set.offsets(r))
        .collect::<Option<Vec<_>>>()
    else {
        return Vec::new();
    };
    let mut next = vec![0usize; robots];
    let mut out = Vec::with_capacity(recorded.len());
    for (m, row) in recorded.iter().zip(measurements) {
        let k = next[m.robot];
        next[m.robot] += 1;
        if let Some(&[ex_m, ey_m]) = per_robot[m.robot].get(k) {
            out.push(OffsetEstimate {
                robot: row.robot,
                node: row.node,
                t_s: row.t_s,
                window_start_s: row.window_start_s,
                window_end_s: row.window_end_s,
                ex_m,
                ey_m,
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(t_s: f64, known: usize, rho: f64) -> SeriesPoint {
        SeriesPoint {
            t_s,
            measurements: 0,
            known,
            mse: None,
            spearman: Some(rho),
            kendall: None,
            topk: None,
        }
    }

    #[test]
    fn convergence_is_the_start_of_the_final_stretch() {
        let s = [
            pt(1.0, 2, 0.9),
            pt(2.0, 3, 0.2),
            pt(3.0, 3, 0.76),
            pt(4.0, 3, 0.78),
            pt(5.0, 3, 0.8),
        ];
        assert_eq!(convergence_time(&s, 3, 0.05), Some(3.0));
        assert_eq!(convergence_time(&s, 3, 0.03), Some(4.0));
        assert_eq!(convergence_time(&s, 3, 0.0), Some(5.0));
        assert_eq!(convergence_time(&s, 3, 1.0), Some(2.0));
        // Node unknown at t = 1 keeps it out even inside the band.
        assert_eq!(convergence_time(&s, 3, 2.0), Some(2.0));
        // Not every node known at the end: no convergence.
        assert_eq!(convergence_time(&s, 4, 1.0), None);
        assert_eq!(convergence_time(&[], 3, 1.0), None);
    }
}
