//! `agent_estimates.csv`: the rover agent's own view at the end of a trial (optional file).
//!
//! The trial CSVs hold what the rover *observed*; this file holds what its agent *believed*
//! — its three estimates per node and the unary factors of its replicated statistics table
//! (precision sum `P` and weighted sum `S` over every robot's measurements it knew of), taken
//! from the agent's latest telemetry. Comparing the files of several rovers shows whether
//! their agents exchanged their data (identical tables), without replaying anything.
//!
//! Columns: `node, simple_mean, weighted_mean, gbp_mean, gbp_var, unary_prec, unary_sum`; an
//! unknown estimate is an empty cell. Values are in the measurement unit (dBm).

use std::io::Write;
use std::path::Path;

use swarmrank_agent::estimate::Estimate;
use swarmrank_protocol::frames::Telemetry;

use super::error::TrialError;

/// File name inside a trial folder.
pub const AGENT_ESTIMATES: &str = "agent_estimates.csv";

/// One row of [`AGENT_ESTIMATES`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimateRow {
    pub node: usize,
    pub simple_mean: Option<f64>,
    pub weighted_mean: Option<f64>,
    pub gbp_mean: Option<f64>,
    pub gbp_var: Option<f64>,
    pub unary_prec: f64,
    pub unary_sum: f64,
}

fn cell(v: Option<f64>) -> String {
    v.map_or_else(String::new, |x| format!("{x}"))
}

fn mean(e: Option<&Estimate>) -> Option<f64> {
    match e {
        Some(Estimate::Known { mean, .. }) => Some(*mean),
        _ => None,
    }
}

/// The rows of a telemetry record, one per node of its table.
pub fn rows_of(t: &Telemetry) -> Vec<EstimateRow> {
    (0..t.unaries.len())
        .map(|node| {
            let (p, s) = t.unaries[node];
            let (gm, gv) = match t.gbp.get(node) {
                Some(Estimate::Known { mean, var }) => (Some(*mean), Some(*var)),
                _ => (None, None),
            };
            EstimateRow {
                node,
                simple_mean: mean(t.simple.get(node)),
                weighted_mean: mean(t.weighted.get(node)),
                gbp_mean: gm,
                gbp_var: gv,
                unary_prec: p,
                unary_sum: s,
            }
        })
        .collect()
}

/// Writes the file into `dir` (write then rename: never half written).
pub fn write_agent_estimates(dir: &Path, t: &Telemetry) -> Result<(), TrialError> {
    let mut text = Vec::new();
    let io = |e: std::io::Error| TrialError::Write {
        file: AGENT_ESTIMATES.into(),
        reason: e.to_string(),
    };
    writeln!(
        text,
        "node,simple_mean,weighted_mean,gbp_mean,gbp_var,unary_prec,unary_sum"
    )
    .map_err(io)?;
    for r in rows_of(t) {
        writeln!(
            text,
            "{},{},{},{},{},{},{}",
            r.node,
            cell(r.simple_mean),
            cell(r.weighted_mean),
            cell(r.gbp_mean),
            cell(r.gbp_var),
            r.unary_prec,
            r.unary_sum
        )
        .map_err(io)?;
    }
    let tmp = dir.join(".agent_estimates.csv.tmp");
    let path = dir.join(AGENT_ESTIMATES);
    std::fs::write(&tmp, text).map_err(|source| TrialError::Io {
        file: tmp.clone(),
        source,
    })?;
    std::fs::rename(&tmp, &path).map_err(|source| TrialError::Io { file: path, source })
}

/// Reads the file of a trial folder.
pub fn read_agent_estimates(dir: &Path) -> Result<Vec<EstimateRow>, TrialError> {
    let path = dir.join(AGENT_ESTIMATES);
    let text = std::fs::read_to_string(&path).map_err(|source| TrialError::Io {
        file: path.clone(),
        source,
    })?;
    let names = [
        "node",
        "simple_mean",
        "weighted_mean",
        "gbp_mean",
        "gbp_var",
        "unary_prec",
        "unary_sum",
    ];
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let line_no = i as u64 + 1;
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != names.len() {
            return Err(TrialError::Line {
                file: AGENT_ESTIMATES.into(),
                line: line_no,
                reason: format!("{} fields, expected {}", f.len(), names.len()),
            });
        }
        let num = |k: usize| -> Result<Option<f64>, TrialError> {
            if f[k].is_empty() {
                return Ok(None);
            }
            f[k].parse::<f64>()
                .map(Some)
                .map_err(|e| TrialError::Field {
                    file: AGENT_ESTIMATES.into(),
                    line: line_no,
                    field: names[k].into(),
                    reason: e.to_string(),
                })
        };
        let need = |k: usize| -> Result<f64, TrialError> {
            num(k)?.ok_or_else(|| TrialError::Field {
                file: AGENT_ESTIMATES.into(),
                line: line_no,
                field: names[k].into(),
                reason: "empty".into(),
            })
        };
        rows.push(EstimateRow {
            node: need(0)? as usize,
            simple_mean: num(1)?,
            weighted_mean: num(2)?,
            gbp_mean: num(3)?,
            gbp_var: num(4)?,
            unary_prec: need(5)?,
            unary_sum: need(6)?,
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_with_unknowns() {
        let t = Telemetry {
            simple: vec![Estimate::Known {
                mean: -60.5,
                var: 1.0,
            }],
            weighted: vec![Estimate::Unknown],
            gbp: vec![Estimate::Known {
                mean: -61.0,
                var: 0.5,
            }],
            unaries: vec![(0.5, -30.25)],
            ..Default::default()
        };
        let dir = tempfile::tempdir().unwrap();
        write_agent_estimates(dir.path(), &t).unwrap();
        let rows = read_agent_estimates(dir.path()).unwrap();
        assert_eq!(rows, rows_of(&t));
        assert_eq!(rows[0].weighted_mean, None);
        assert_eq!(rows[0].gbp_var, Some(0.5));
    }
}
