//! The accuracy rule of a sweep over fusion modes (`fusion-rule.csv`): in which conditions
//! mode `gbp` is at least as accurate as the replica, for the GBP estimator (the one the mode
//! changes). A condition is a summary row's key without `fusion`; mode `gbp` holds there when
//! its median Kendall τ against the centralised ranking (mean over robots) is at least the
//! replica's − [`TAU_SLACK`] and its median summed MSE at most [`MSE_FACTOR`] × the replica's
//! (medians over the seeds, as in `summary.csv`). The rule that decides the default fusion
//! mode (docs/fusion.md, "The experiment"), computed from `summary.csv` alone so a results
//! folder can be re-checked with `swarmrank sweep --fusion-rule DIR`.

use anyhow::{Context, Result};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use super::summary::SummaryRow;

pub const FILE_NAME: &str = "fusion-rule.csv";

/// How much lower mode `gbp`'s τ may be than the replica's.
pub const TAU_SLACK: f64 = 0.02;
/// How many times the replica's summed MSE mode `gbp`'s may be.
pub const MSE_FACTOR: f64 = 1.1;

/// One condition's verdict. Empty figures (a part written before the fusion figures) fail.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RuleRow {
    pub map: String,
    pub patrol: String,
    pub agents: usize,
    pub kappa: String,
    pub robust: String,
    pub misorder: Option<f64>,
    pub sigma: f64,
    pub loss: f64,
    pub range_m: Option<f64>,
    pub pose_sigma_m: f64,
    pub attribution: String,
    pub scenario: String,
    pub kendall_replica: Option<f64>,
    pub kendall_gbp: Option<f64>,
    /// τ(gbp) − (τ(replica) − slack): ≥ 0 passes.
    pub kendall_margin: Option<f64>,
    pub mse_replica: Option<f64>,
    pub mse_gbp: Option<f64>,
    /// MSE(gbp) / MSE(replica): ≤ the factor passes.
    pub mse_ratio: Option<f64>,
    pub kendall_ok: bool,
    pub mse_ok: bool,
    pub holds: bool,
}

/// The condition of a summary row, everything but the fusion mode and the outcome.
fn condition(r: &SummaryRow) -> String {
    format!(
        "{}|{}|{}|{}|{}|{}|{}|{}|{:?}|{:?}|{}|{:?}|{}|{}|{}",
        r.map,
        r.patrol,
        r.agents,
        r.kappa,
        r.robust,
        r.gbp_iterations,
        r.precision,
        r.epsilon,
        r.misorder,
        r.sigma,
        r.loss,
        r.range_m,
        r.pose_sigma_m,
        r.attribution,
        r.scenario
    )
}

fn verdict(replica: &SummaryRow, gbp: &SummaryRow) -> RuleRow {
    let (tr, tg) = (
        replica.kendall_vs_centralised_mean_median,
        gbp.kendall_vs_centralised_mean_median,
    );
    let (mr, mg) = (replica.mse_median, gbp.mse_median);
    let kendall_margin = tr.zip(tg).map(|(r, g)| g - (r - TAU_SLACK));
    let mse_ratio = mr.zip(mg).map(|(r, g)| g / r);
    let kendall_ok = tr.zip(tg).is_some_and(|(r, g)| g >= r - TAU_SLACK);
    let mse_ok = mr.zip(mg).is_some_and(|(r, g)| g <= MSE_FACTOR * r);
    RuleRow {
        map: gbp.map.clone(),
        patrol: gbp.patrol.clone(),
        agents: gbp.agents,
        kappa: gbp.kappa.clone(),
        robust: gbp.robust.clone(),
        misorder: gbp.misorder,
        sigma: gbp.sigma,
        loss: gbp.loss,
        range_m: gbp.range_m,
        pose_sigma_m: gbp.pose_sigma_m,
        attribution: gbp.attribution.clone(),
        scenario: gbp.scenario.clone(),
        kendall_replica: tr,
        kendall_gbp: tg,
        kendall_margin,
        mse_replica: mr,
        mse_gbp: mg,
        mse_ratio,
        kendall_ok,
        mse_ok,
        holds: kendall_ok && mse_ok,
    }
}

/// The verdict of every condition that has the GBP estimator in both modes, in the summary's
/// order.
pub fn judge(rows: &[SummaryRow]) -> Vec<RuleRow> {
    let gbp_estimator = || rows.iter().filter(|r| r.estimator == "gbp");
    let replica: BTreeMap<String, &SummaryRow> = gbp_estimator()
        .filter(|r| r.fusion == "replica")
        .map(|r| (condition(r), r))
        .collect();
    gbp_estimator()
        .filter(|r| r.fusion == "gbp")
        .filter_map(|g| replica.get(&condition(g)).map(|r| verdict(r, g)))
        .collect()
}

/// "mode gbp at least as accurate … in K of N conditions".
pub fn count_line(verdicts: &[RuleRow]) -> String {
    let held = verdicts.iter().filter(|v| v.holds).count();
    format!(
        "mode gbp at least as accurate as the replica in {held} of {} conditions (medians over \
         seeds, GBP estimator: Kendall τ against the centralised ranking ≥ the replica's − \
         {TAU_SLACK} and summed MSE ≤ {MSE_FACTOR} × the replica's)",
        verdicts.len()
    )
}

/// Writes the verdicts as CSV to `w`.
pub fn write_rule_csv(w: impl Write, verdicts: &[RuleRow]) -> Result<()> {
    let mut w = csv::Writer::from_writer(w);
    for v in verdicts {
        w.serialize(v)?;
    }
    w.flush()?;
    Ok(())
}

/// `swarmrank sweep --fusion-rule DIR`: the verdicts of DIR/summary.csv on stdout, then the
/// count.
pub fn report_folder(dir: &Path) -> Result<()> {
    let path = dir.join("summary.csv");
    let rows = super::summary::read_summary_csv(&path)?;
    let verdicts = judge(&rows);
    anyhow::ensure!(
        !verdicts.is_empty(),
        "{}: no condition with the GBP estimator in both fusion modes",
        path.display()
    );
    write_rule_csv(std::io::stdout().lock(), &verdicts).context("writing to stdout")?;
    println!("{}", count_line(&verdicts));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::facet_series::tests::row;

    fn pair(tau: (f64, f64), mse: (f64, f64), loss: f64) -> Vec<SummaryRow> {
        let mut out = Vec::new();
        for (fusion, t, m) in [("replica", tau.0, mse.0), ("gbp", tau.1, mse.1)] {
            for est in ["simple", "gbp"] {
                let mut r = row("sebs", est, "auto", 0.35);
                r.fusion = fusion.into();
                r.loss = loss;
                r.kendall_vs_centralised_mean_median = Some(t);
                r.mse_median = Some(if est == "gbp" { m } else { 100.0 });
                out.push(r);
            }
        }
        out
    }

    #[test]
    fn both_bounds_are_inclusive_and_each_can_fail_alone() {
        let mut rows = pair((0.90, 0.885), (1.0, 1.1), 0.0); // MSE on its bound
        rows.extend(pair((0.90, 0.87), (1.0, 0.5), 0.5)); // τ too low
        rows.extend(pair((0.90, 0.95), (1.0, 1.2), 0.8)); // MSE too high
        let v = judge(&rows);
        assert_eq!(v.len(), 3);
        assert_eq!(
            v.iter()
                .map(|v| (v.loss, v.kendall_ok, v.mse_ok, v.holds))
                .collect::<Vec<_>>(),
            [
                (0.0, true, true, true),
                (0.5, false, true, false),
                (0.8, true, false, false)
            ]
        );
        // The GBP estimator's MSE is judged, not the baselines'.
        assert_eq!(v[0].mse_gbp, Some(1.1));
        assert!(count_line(&v).contains(" 1 of 3 conditions"));
    }

    #[test]
    fn a_missing_figure_or_a_condition_without_both_modes_does_not_count() {
        let mut rows = pair((0.9, 0.95), (1.0, 0.9), 0.0);
        rows[2].kendall_vs_centralised_mean_median = None; // gbp mode, simple estimator
        rows[3].kendall_vs_centralised_mean_median = None; // gbp mode, GBP estimator
        let mut lonely = pair((0.9, 0.95), (1.0, 0.9), 0.5);
        lonely.retain(|r| r.fusion == "gbp");
        rows.extend(lonely);
        let v = judge(&rows);
        assert_eq!(v.len(), 1);
        assert!(!v[0].holds && !v[0].kendall_ok && v[0].mse_ok);
    }
}
