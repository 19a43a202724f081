//! `ground_truth.csv`: the mean RSSI per node from a survey (a rover parked at each node for a
//! minute or more, or a handheld receiver), the reference a replay ranks against.
//!
//! Columns `node, rssi_dbm` and optionally `std` (dB, of the survey's readings) and `samples`
//! (readings averaged). One row per node of the map, in any order; every node must appear
//! exactly once.

use std::io::Write;
use std::path::Path;

use super::csvread::CsvTable;
use super::error::TrialError;

/// Survey means per node id.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruth {
    /// Mean RSSI at node `i`, dBm.
    pub rssi_dbm: Vec<f64>,
    pub std: Vec<Option<f64>>,
    pub samples: Vec<Option<u64>>,
}

impl GroundTruth {
    /// Means only.
    pub fn from_means(rssi_dbm: Vec<f64>) -> Self {
        let n = rssi_dbm.len();
        GroundTruth {
            rssi_dbm,
            std: vec![None; n],
            samples: vec![None; n],
        }
    }

    pub fn node_count(&self) -> usize {
        self.rssi_dbm.len()
    }

    /// Parses the text of a ground-truth file; `node_count` (the map's) is required coverage.
    pub fn parse(text: &str, file: &str, node_count: usize) -> Result<Self, TrialError> {
        let t = CsvTable::parse(text, file)?;
        let (cn, cv) = (t.require("node")?, t.require("rssi_dbm")?);
        let (cs, cc) = (t.col("std"), t.col("samples"));
        let mut rssi = vec![f64::NAN; node_count];
        let mut std = vec![None; node_count];
        let mut samples = vec![None; node_count];
        let mut seen_at: Vec<Option<u64>> = vec![None; node_count];
        for (line, rec) in &t.rows {
            let row = t.row(*line, rec);
            let node = row.node(cn, "node", Some(node_count))?;
            if let Some(first) = seen_at[node] {
                return Err(row.error(
                    "node",
                    format!("node {node} appears again (first on line {first})"),
                ));
            }
            seen_at[node] = Some(*line);
            rssi[node] = row.reading(cv, "rssi_dbm")?;
            std[node] = row.opt_f64(cs, "std")?;
            if std[node].is_some_and(|s| s < 0.0) {
                return Err(row.error("std", "a standard deviation is >= 0"));
            }
            samples[node] = row.opt_uint(cc, "samples", "a number of readings")?;
        }
        let missing: Vec<usize> = (0..node_count).filter(|&i| seen_at[i].is_none()).collect();
        if !missing.is_empty() {
            return Err(TrialError::Content {
                file: file.to_owned(),
                reason: format!(
                    "no row for node(s) {missing:?}: the ground truth must give every one of the map's {node_count} nodes"
                ),
            });
        }
        Ok(GroundTruth {
            rssi_dbm: rssi,
            std,
            samples,
        })
    }

    /// Writes the CSV (with `std` and `samples` columns, empty where unknown).
    pub fn write(&self, mut w: impl Write) -> std::io::Result<()> {
        writeln!(w, "node,rssi_dbm,std,samples")?;
        for i in 0..self.rssi_dbm.len() {
            let s = self.std[i].map_or(String::new(), |s| format!("{s}"));
            let c = self.samples[i].map_or(String::new(), |c| c.to_string());
            writeln!(w, "{i},{},{s},{c}", self.rssi_dbm[i])?;
        }
        w.flush()
    }
}

/// Reads a ground-truth file for a map of `node_count` nodes.
pub fn read_ground_truth(path: &Path, node_count: usize) -> Result<GroundTruth, TrialError> {
    let text = std::fs::read_to_string(path).map_err(|source| TrialError::Io {
        file: path.to_owned(),
        source,
    })?;
    GroundTruth::parse(&text, &path.display().to_string(), node_count)
}

/// Writes a ground-truth file.
pub fn write_ground_truth(path: &Path, truth: &GroundTruth) -> Result<(), TrialError> {
    let f = std::fs::File::create(path).map_err(|source| TrialError::Io {
        file: path.to_owned(),
        source,
    })?;
    truth
        .write(std::io::BufWriter::new(f))
        .map_err(|e| TrialError::Write {
            file: path.display().to_string(),
            reason: e.to_string(),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors() {
        let mut g = GroundTruth::from_means(vec![-50.5, -61.0, -70.25]);
        g.std[1] = Some(2.5);
        g.samples[1] = Some(1200);
        let mut buf = Vec::new();
        g.write(&mut buf).unwrap();
        let text = String::from_utf8(buf).unwrap();
        assert_eq!(GroundTruth::parse(&text, "g.csv", 3).unwrap(), g);
        // Order does not matter; std and samples are optional.
        let g2 = GroundTruth::parse("rssi_dbm,node\n-1,2\n-2,0\n-3,1\n", "g.csv", 3).unwrap();
        assert_eq!(g2.rssi_dbm, vec![-2.0, -3.0, -1.0]);
        let err = |text: &str| {
            GroundTruth::parse(text, "g.csv", 3)
                .unwrap_err()
                .to_string()
        };
        let e = err("node,rssi_dbm\n0,-50\n1,x\n2,-3\n");
        assert!(e.starts_with("g.csv line 3, field `rssi_dbm`"), "{e}");
        let e = err("node,rssi_dbm\n0,-50\n0,-51\n2,-3\n");
        assert!(
            e.starts_with("g.csv line 3, field `node`") && e.contains("line 2"),
            "{e}"
        );
        let e = err("node,rssi_dbm\n0,-50\n9,-51\n");
        assert!(e.starts_with("g.csv line 3, field `node`"), "{e}");
        let e = err("node,rssi_dbm\n0,-50\n2,-51\n");
        assert!(e.contains("[1]"), "{e}");
        let e = err("node,rssi\n0,-50\n");
        assert!(e.starts_with("g.csv line 1, field `rssi_dbm`"), "{e}");
        let e = err("node,rssi_dbm,std\n0,-50,-1\n1,-5,\n2,-4,1\n");
        assert!(e.starts_with("g.csv line 2, field `std`"), "{e}");
        let e = err("node,rssi_dbm\n0,-50,7\n");
        assert!(e.starts_with("g.csv line 2:"), "{e}");
    }
}
