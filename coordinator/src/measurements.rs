//! Recorded measurements as CSV (`robot,node,value[,step]`): what a real trial or a run's
//! `visits.csv` provides, read with errors that name the file, line and field (by the trial
//! format's CSV reader, [`swarmrank_hardware::trial::csvread`]).

use anyhow::{Result, bail};
use std::path::Path;
use swarmrank_hardware::trial::csvread::CsvTable;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Recorded {
    pub robot: usize,
    pub node: usize,
    pub value: f64,
    pub step: Option<u64>,
    /// Per-axis pose variance of the reading's attribution, m² (0: exact).
    pub pose_var: f64,
}

impl Recorded {
    /// The reading as a robot's model takes it.
    pub fn reading(&self) -> swarmrank_agent::estimate::Reading {
        swarmrank_agent::estimate::Reading {
            value: self.value,
            pose_var: self.pose_var,
        }
    }
}

/// Reads measurements; `node_count` bounds node ids. Rows keep file order, then a stable sort
/// by step puts them in time order when steps are given.
pub fn read_measurements(path: &Path, node_count: usize) -> Result<Vec<Recorded>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
    parse_measurements(&text, &path.display().to_string(), node_count)
}

pub fn parse_measurements(text: &str, source: &str, node_count: usize) -> Result<Vec<Recorded>> {
    let table = CsvTable::parse(text, source)?;
    for name in ["robot", "node", "value", "step"] {
        if table.headers().iter().filter(|h| *h == name).count() > 1 {
            bail!("{source} line 1: the header names column `{name}` more than once");
        }
    }
    let (Some(c_robot), Some(c_node), Some(c_value)) =
        (table.col("robot"), table.col("node"), table.col("value"))
    else {
        bail!(
            "{source} line 1: header must name the columns robot, node and value (optionally step); found {:?}",
            table.headers()
        );
    };
    let c_step = table.col("step");
    let mut out = Vec::with_capacity(table.rows.len());
    for (line, rec) in &table.rows {
        let row = table.row(*line, rec);
        let robot: u16 = row.uint(c_robot, "robot", "a robot index")?;
        let node = row.node(c_node, "node", Some(node_count))?;
        let value = row.reading(c_value, "value")?;
        // A step column, once given, is given on every row.
        let step = match c_step {
            Some(c) => Some(row.uint(c, "step", "a step")?),
            None => None,
        };
        out.push(Recorded {
            robot: usize::from(robot),
            node,
            value,
            step,
            pose_var: 0.0,
        });
    }
    if out.is_empty() {
        bail!("{source}: no measurement rows after the header");
    }
    out.sort_by_key(|m| m.step.unwrap_or(0));
    Ok(out)
}

/// Pooled within-(robot, node) standard deviation: the noise a sensor showed on repeat visits.
/// `None` if no (robot, node) pair was measured twice.
pub fn pooled_sigma(ms: &[Recorded]) -> Option<f64> {
    let mut groups: std::collections::BTreeMap<(usize, usize), (f64, f64, u64)> =
        Default::default();
    for m in ms {
        let g = groups.entry((m.robot, m.node)).or_default();
        g.0 += m.value;
        g.1 += m.value * m.value;
        g.2 += 1;
    }
    let (mut ss, mut dof) = (0.0, 0u64);
    for (s, sq, n) in groups.values() {
        if *n > 1 {
            ss += sq - s * s / *n as f64;
            dof += n - 1;
        }
    }
    (dof > 0 && ss > 0.0).then(|| (ss / dof as f64).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_sorts_by_step() {
        let m = parse_measurements("robot,node,value,step\n0,1,0.5,9\n1,0,0.25,3\n", "t.csv", 2)
            .unwrap();
        assert_eq!(m.len(), 2);
        assert_eq!(
            m[0],
            Recorded {
                robot: 1,
                node: 0,
                value: 0.25,
                step: Some(3),
                pose_var: 0.0,
            }
        );
    }

    #[test]
    fn readings_too_large_to_estimate_with_are_refused_naming_the_line() {
        // ±1e200 once went through and gave GBP estimates of 1e202 (the exact solve: 0).
        let e = parse_measurements("robot,node,value\n0,0,1e200\n1,0,-1e200\n", "t.csv", 2)
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.csv line 2, field `value`"), "{e}");
        assert!(e.contains("at most 1e9") && e.contains("`1e200`"), "{e}");
        let ok = parse_measurements("robot,node,value\n0,0,-1e9\n", "t.csv", 2).unwrap();
        assert_eq!(ok[0].value, -1e9);
    }

    #[test]
    fn errors_name_line_and_field() {
        let e = parse_measurements("robot,node,value\n0,1,0.5\n0,1,abc\n", "t.csv", 2)
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.csv line 3, field `value`"), "{e}");
        let e = parse_measurements("robot,node,value\n0,7,0.5\n", "t.csv", 2)
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2, field `node`"), "{e}");
        let e = parse_measurements("robot,nod,value\n", "t.csv", 2)
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 1"), "{e}");
        let e = parse_measurements("robot,node,value\n", "t.csv", 2)
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.csv: no measurement rows"), "{e}");
        let e = parse_measurements("robot,node,value,value\n0,1,0.5,0.7\n", "t.csv", 2)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 1") && e.contains("`value` more than once"),
            "{e}"
        );
    }

    #[test]
    fn pooled_sigma_of_known_groups() {
        // Group (0,0): 1, 3 → ss 2; group (1,0): 2, 4, 6 → ss 8; dof 1 + 2 → σ² = 10/3.
        let v = [
            (0, 0, 1.0),
            (0, 0, 3.0),
            (1, 0, 2.0),
            (1, 0, 4.0),
            (1, 0, 6.0),
            (2, 1, 9.0),
        ];
        let ms: Vec<Recorded> = v
            .iter()
            .map(|&(r, n, x)| Recorded {
                robot: r,
                node: n,
                value: x,
                step: None,
                pose_var: 0.0,
            })
            .collect();
        assert!((pooled_sigma(&ms).unwrap() - (10.0f64 / 3.0).sqrt()).abs() < 1e-12);
    }
}
